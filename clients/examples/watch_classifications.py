"""Watch a service classify trials as they are performed: print one line per trial that ends (its class, the
distance to each class centroid, whether it is an outlier) and per stream problem.

    python -m clients.examples.watch_classifications --connect tcp/127.0.0.1:7447 [--dataset NAME]

Subscribes to ``fpca/v1/events/trials/{dataset}/*`` and ``fpca/v1/events/errors/{dataset}/*`` (every dataset
when none is named). Stop with Ctrl-C; ``--count N`` exits after N trials.
"""

from __future__ import annotations

import argparse
import json
import queue
from collections.abc import Callable
from typing import Any

import zenoh

from clients.zenoh_client import _endpoints
from service.schemas import TrialEventOut
from service.zenoh_config import zenoh_config


def describe(event: TrialEventOut) -> str:
    head = f"{event.dataset}/{event.trial}: {event.state}, {event.n_frames} frames"
    c = event.classification
    if c is None:
        return f"{head} ({event.reason})"
    if c.error is not None:
        return f"{head}, not classified: {c.error.message}"
    nearest = ", ".join(f"{k} {v:.2f}" for k, v in sorted((c.distances or {}).items(), key=lambda kv: kv[1]))
    ref = f"{c.kernel_set.name}@{c.kernel_set.version}" if c.kernel_set else "?"
    return f"{head}: class {c.label}{' (OUTLIER)' if c.outlier else ''} by {ref}; distances {nearest}"


def _queue_as(kind: str, events: queue.Queue[tuple[str, dict[str, Any]]]) -> Callable[[zenoh.Sample], None]:
    def on_sample(sample: zenoh.Sample) -> None:
        events.put((kind, json.loads(sample.payload.to_bytes())))

    return on_sample


def main(argv: list[str] | None = None) -> int:
    p = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    p.add_argument("--connect", default="tcp/127.0.0.1:7447", help="the service's Zenoh endpoint")
    p.add_argument("--dataset", default="*", help="one ingest dataset (default: all)")
    p.add_argument("--count", type=int, default=0, help="exit after this many trials (0: run until Ctrl-C)")
    args = p.parse_args(argv)
    events: queue.Queue[tuple[str, dict[str, Any]]] = queue.Queue()
    with zenoh.open(zenoh_config(mode="client", connect=_endpoints(args.connect))) as session:
        for kind in ("trials", "errors"):
            session.declare_subscriber(f"fpca/v1/events/{kind}/{args.dataset}/*", _queue_as(kind, events))
        print(f"watching fpca/v1/events/trials/{args.dataset}/* on {args.connect}", flush=True)
        seen = 0
        try:
            while not args.count or seen < args.count:
                kind, doc = events.get()
                if kind == "errors":
                    print(f"{doc['dataset']}/{doc['trial']}: problem {doc['code']}: {doc['message']}", flush=True)
                    continue
                print(describe(TrialEventOut.model_validate(doc)), flush=True)
                seen += 1
        except KeyboardInterrupt:
            pass
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
