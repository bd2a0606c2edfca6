"""``fpca replay FILE... --dataset NAME [--rate 1.0]``: stream recordings to a service over Zenoh as a live rig
would (:mod:`clients.replay`), and print each trial's classification when the service announces it."""

from __future__ import annotations

import argparse
import json
import os
import queue
from dataclasses import dataclass
from typing import Any

from fpca.errors import InputError

DEFAULT_CONNECT = "tcp/127.0.0.1:7447"


@dataclass(frozen=True)
class ReplayOptions:
    files: tuple[str, ...]
    dataset: str
    rate: float
    connect: str
    binary: bool
    frames_per_message: int
    parallel: bool
    classify_with: str | None
    wait: float

    @classmethod
    def from_args(cls, ns: argparse.Namespace) -> ReplayOptions:
        if not ns.rate > 0:
            raise InputError(f"must be positive, got {ns.rate}", field="rate")
        if ns.frames_per_message < 1:
            raise InputError(f"must be at least 1, got {ns.frames_per_message}", field="frames_per_message")
        return cls(tuple(ns.files), ns.dataset, ns.rate, ns.connect or os.environ.get("FPCA_ZENOH_CONNECT")
                   or DEFAULT_CONNECT, ns.binary, ns.frames_per_message, ns.parallel, ns.classify_with, ns.wait)


def register(sub: argparse._SubParsersAction[argparse.ArgumentParser]) -> None:
    rp = sub.add_parser("replay", help="stream recordings to a service over Zenoh at their frame rate (live ingest)")
    rp.add_argument("files", nargs="+", metavar="FILE", help=".bvh, .bvh.gz, glove .csv or CyberGlove .mat")
    rp.add_argument("--dataset", required=True, help="the ingest dataset the trials join")
    rp.add_argument("--rate", type=float, default=1.0, help="playback speed: 1.0 is the recorded frame rate")
    rp.add_argument("--connect", metavar="ENDPOINT", help=f"the service's Zenoh endpoint (default "
                                                          f"FPCA_ZENOH_CONNECT or {DEFAULT_CONNECT})")
    rp.add_argument("--binary", action="store_true", help="send frames in the binary encoding (fpca-frames-v1)")
    rp.add_argument("--frames-per-message", type=int, default=1, help="frames per message (default 1)")
    rp.add_argument("--parallel", action="store_true", help="stream every trial at once (default: in turn)")
    rp.add_argument("--classify-with", metavar="NAME@VERSION", help="kernel set to classify with (default: the "
                                                                    "service's default)")
    rp.add_argument("--wait", type=float, default=10.0, help="seconds to wait for the last classification")
    rp.set_defaults(run=lambda ns: run(ReplayOptions.from_args(ns)))


def run(opts: ReplayOptions) -> int:
    from clients.replay import Replayer, read_trials

    trials = read_trials(opts.files)
    events: queue.Queue[dict[str, Any]] = queue.Queue()
    try:
        rig = Replayer(opts.connect)
    except Exception as exc:  # noqa: BLE001 - zenoh raises its own ZError: no service (or router) there
        raise InputError(f"cannot reach a service at {opts.connect}: {exc}".split(" at /")[0],
                         field="connect") from None
    with rig:
        sub = rig.session.declare_subscriber(f"fpca/v1/events/trials/{opts.dataset}/*",
                                             lambda s: events.put(json.loads(s.payload.to_bytes())))
        errors = rig.session.declare_subscriber(f"fpca/v1/events/errors/{opts.dataset}/*",
                                                lambda s: events.put(json.loads(s.payload.to_bytes())))
        try:
            rig.replay_all(trials, opts.dataset, parallel=opts.parallel, rate=opts.rate, binary=opts.binary,
                           frames_per_message=opts.frames_per_message, token=os.environ.get("FPCA_TOKEN") or None,
                           classify_with=opts.classify_with)
            return follow(events, [t.name for t in trials], opts.wait)
        finally:
            sub.undeclare()
            errors.undeclare()


#: Errors after which the service keeps nothing of the trial, so no trial event will come: a start on a key used
#: before, a refused token, frames without a start.
REFUSALS = frozenset({"conflict", "unauthorized", "forbidden", "no_start"})


def follow(events: queue.Queue[dict[str, Any]], names: list[str], wait: float) -> int:
    """Print what the service says about each trial until every one has ended or was refused: each error once
    (a refused trial's later messages repeat it), no waiting for a trial the service refused. Exit status 1
    when a trial was refused or the service said nothing for ``wait`` seconds."""
    pending, printed, refused = set(names), set(), False
    while pending:
        try:
            event = events.get(timeout=wait)
        except queue.Empty:
            print(f"no word from the service about {len(pending)} trial(s) within {wait:g} s")
            return 1
        key = (event.get("trial"), event.get("code"), event.get("message"), event.get("state"))
        if key not in printed:
            printed.add(key)
            print(_line(event))
        if "state" in event or event.get("code") in REFUSALS:
            pending.discard(str(event.get("trial")))
            refused |= "state" not in event
    return 1 if refused else 0


def _line(event: dict[str, Any]) -> str:
    """One line per event: a trial's state and class, or an error."""
    if "state" not in event:
        return f"error {event['dataset']}/{event['trial']}: {event['code']}: {event['message']}"
    c = event.get("classification") or {}
    what = (f"class {c['class']}{' (outlier)' if c.get('outlier') else ''}" if c.get("class")
            else f"not classified: {c['error']['message']}" if c.get("error") else event.get("reason", ""))
    return f"{event['dataset']}/{event['trial']}: {event['state']}, {event['n_frames']} frames, {what}"
