"""Benchmark: sustained live ingest (N publishers of 23-DOF glove frames at 120 Hz) into a real ``fpca serve``,
with plan latency measured at the same time.

Run ``nice -n 10 python bench/bench_ingest.py [--publishers 5,10,20,30] [--seconds 10] [--json]``. It starts
``fpca serve`` on free loopback ports over a fresh store holding ``default@1`` (real Bandai raises, normal and
elderly; its live Rerun stream on, so every frame is also logged live), then for each encoding (JSON, binary)
and each N:

- N publishers (clients/replay.Replayer, one trial each, split over 2 publisher processes, one Zenoh client
  session per process, one thread per publisher) stream real CyberGlove frames (West & Hogan, 23 DOF, cycled)
  at 120 Hz, one frame per message, for ``--seconds``; then ``end``;
- this process listens to ``fpca/v1/events/ingest/{dataset}/*`` (the service says how many frames of each
  trial are stored after every write) and takes each frame's latency from its publish time to the first such
  event covering it; and plans over Zenoh (the thesis-style task on ``normal``, 20 per second) the whole time;
- afterwards, every trial's stored frame count against what was published (lost frames) and its state.

Just before each configuration, the same plan loop alone (no ingest) gives its baseline ("alone"), so the
cost of ingest on plans reads against the machine's load of that minute. A configuration *holds* when no frame is
lost, every trial is complete, and plan p99 <= 20 ms. Absolute times move a lot on a shared 2-core machine:
compare the columns of one run.
"""

from __future__ import annotations

import argparse
import json
import multiprocessing as mp
import sys
import tempfile
import threading
import time
from collections import defaultdict
from pathlib import Path
from typing import Any

import numpy as np

ROOT = Path(__file__).resolve().parent.parent
sys.path.insert(0, str(ROOT))  # the service harness of the tests: tests/support/service_process.py

RATE_HZ = 120.0
PLAN_HZ = 20.0
PLAN_P99_TARGET_MS = 20.0
PROCESSES = 2


def glove_frames(data_root: Path) -> tuple[np.ndarray, tuple[str, ...], tuple[str, ...]]:
    """Real 23-DOF CyberGlove frames (every preprocessed trial of subject 1, end to end), names, units."""
    from fpca.datasets.west import load_west

    ms = load_west(data_root / "west-cyberglove", subjects=1)
    return np.vstack([t.data for t in ms]), ms.dof_names, ms.units


def publisher_main(endpoint: str, dataset: str, names: list[str], frames: np.ndarray, dof: tuple[Any, Any],
                   seconds: float, binary: bool, start_at: float, out: Any) -> None:
    """One publisher process: a thread per trial, each paced at 120 Hz from ``start_at`` (time.time())."""
    from clients.replay import Replayer, ReplayTrial

    n = int(seconds * RATE_HZ)
    with Replayer(endpoint) as rig:
        results: dict[str, list[float]] = {}

        def one(i: int, name: str) -> None:
            rows = np.take(frames, np.arange(i * 97, i * 97 + n) % len(frames), axis=0)  # a different phase each
            trial = ReplayTrial(name, rows, dof[0], dof[1], RATE_HZ, label="glove")
            time.sleep(max(0.0, start_at - time.time()))
            results[name] = rig.replay(trial, dataset, binary=binary).sent_at

        threads = [threading.Thread(target=one, args=(k, name)) for k, name in enumerate(names)]
        for th in threads:
            th.start()
        for th in threads:
            th.join()
    out.send(results)


class StoredAcks:
    """``fpca/v1/events/ingest/{dataset}/*``: when each trial's stored count grew (time.time(), count)."""

    def __init__(self, session: Any, dataset: str) -> None:
        self.acks: dict[str, list[tuple[float, int]]] = defaultdict(list)
        self.sub = session.declare_subscriber(f"fpca/v1/events/ingest/{dataset}/*", self._on)

    def _on(self, sample: Any) -> None:
        at = time.time()
        doc = json.loads(sample.payload.to_bytes())
        self.acks[doc["trial"]].append((at, int(doc["stored"])))

    def latencies(self, trial: str, sent_at: list[float]) -> np.ndarray:
        """Per stored frame: first ack covering it minus its publish time (s)."""
        acks = sorted(self.acks.get(trial, []), key=lambda a: a[1])
        if not acks:
            return np.array([])
        counts = np.array([c for _, c in acks])
        times = np.minimum.accumulate(np.array([t for t, _ in acks])[::-1])[::-1]  # earliest ack covering it
        seqs = np.arange(min(len(sent_at), int(counts[-1])))
        first = np.searchsorted(counts, seqs + 1)  # first ack with count >= seq + 1
        latency: np.ndarray = times[first] - np.asarray(sent_at)[: len(seqs)]
        return latency


class PlanLoop:
    """Plans over Zenoh at ``PLAN_HZ`` in a thread until stopped; keeps each latency (s)."""

    def __init__(self, session: Any, body: bytes) -> None:
        import zenoh

        self.querier = session.declare_querier("fpca/v1/plan/default/latest", timeout=30)
        self.body, self.encoding = body, zenoh.Encoding.APPLICATION_JSON
        self.latencies: list[float] = []
        self.failures = 0
        self._stop = threading.Event()
        self._thread = threading.Thread(target=self._run, daemon=True)

    def _plan(self) -> None:
        t0 = time.perf_counter()
        ok = any(r.ok is not None for r in self.querier.get(payload=self.body, encoding=self.encoding))
        if ok:
            self.latencies.append(time.perf_counter() - t0)
        else:
            self.failures += 1

    def _run(self) -> None:
        next_at = time.perf_counter()
        while not self._stop.is_set():
            self._plan()
            next_at += 1.0 / PLAN_HZ
            time.sleep(max(0.0, next_at - time.perf_counter()))

    def __enter__(self) -> PlanLoop:
        self._thread.start()
        return self

    def __exit__(self, *_exc: object) -> None:
        self._stop.set()
        self._thread.join(30)


def plan_body(base_url: str) -> bytes:
    """The task: start, top and end poses of the ``normal`` mean curve at frames 0, 37, 74 of 75, at rest."""
    import urllib.request

    from fpca.kernel_set import KernelSet

    with urllib.request.urlopen(f"{base_url}/v1/kernel-sets/default/versions/latest/kernel-set.npz") as r:  # noqa: S310
        ks = KernelSet.from_bytes(r.read(), source="bench")
    pose = ks["normal"].mean_trajectory(np.linspace(0, 1, 3))
    constraints = [{"kind": "position", "frame": f, "values": p.tolist()} for f, p in zip((0, 37, 74), pose,
                                                                                             strict=True)]
    constraints += [{"kind": "velocity", "frame": f, "values": [0.0] * 4} for f in (0, 74)]
    return json.dumps({"class": "normal", "n_frames": 75, "frame_rate": 30.0, "constraints": constraints}).encode()


def in_process_cost(frames: np.ndarray, n_trials: int = 20, n_frames: int = 240) -> dict[str, float]:
    """The ingest worker's time per frame without Zenoh (µs): the protocol, the writes (one transaction per 6
    messages of every trial, as at 120 Hz with 50 ms flushes) and the live view, JSON against binary."""
    from service.core.classifications import Classifications
    from service.core.events import Events
    from service.core.ingest import Recorder
    from service.core.kernel_sets import KernelSets
    from service.core.models import Models
    from service.live import LiveRecording
    from service.schemas import encode_frames
    from service.settings import Settings
    from service.store import Store
    from service.zenoh.streams import TrialStreams
    from tests.support.service_process import free_port

    out = {}
    for encoding in ("json", "binary"):
        with tempfile.TemporaryDirectory(prefix="fpca-bench-ingest-") as tmp:
            store = Store(tmp)
            kernel_sets = KernelSets(store, Models(), Events())
            live = LiveRecording("127.0.0.1", free_port())
            recorder = Recorder(Settings(home=Path(tmp), rerun_live="none"), store, kernel_sets,
                                Classifications(kernel_sets), live)
            streams = TrialStreams(recorder, timeout_s=60, max_message_bytes=4_000_000)
            start = {"dof_names": [f"s{i}" for i in range(frames.shape[1])], "units": ["rad"] * frames.shape[1],
                     "frame_rate": RATE_HZ}
            for i in range(n_trials):
                streams.message("cost", f"t{i}", json.dumps({"start": start}).encode(), False, 0.0)
            rows = frames[:n_frames]
            msgs = ([encode_frames(k, rows[k:k + 1]) for k in range(n_frames)] if encoding == "binary" else
                    [json.dumps({"seq": k, "values": rows[k].tolist()}).encode() for k in range(n_frames)])
            t0 = time.perf_counter()
            for k in range(n_frames):
                for i in range(n_trials):
                    streams.message("cost", f"t{i}", msgs[k], encoding == "binary", 0.0)
                if k % 6 == 5:
                    streams.flush()
            streams.flush()
            out[encoding] = (time.perf_counter() - t0) / (n_trials * n_frames) * 1e6
            live.close()
            store.close()
    return out


def ms(a: list[float] | np.ndarray) -> dict[str, float]:
    x = np.asarray(a, dtype=np.float64) * 1e3
    if x.size == 0:
        return {"n": 0, "median_ms": float("nan"), "p99_ms": float("nan")}
    return {"n": int(x.size), "median_ms": float(np.median(x)), "p99_ms": float(np.percentile(x, 99))}


def run_case(svc: Any, session: Any, body: bytes, glove: Any, n: int, seconds: float, binary: bool) -> dict[str, Any]:
    from tests.support.service_process import http_json, wait_until

    with PlanLoop(session, body) as alone:  # the baseline of this case, just before it
        time.sleep(max(2.0, seconds / 2))
    frames, names_, units = glove
    dataset = f"bench-{'bin' if binary else 'json'}-{n}-{int(time.time())}"
    names = [f"glove-{i:02d}" for i in range(n)]
    acks = StoredAcks(session, dataset)
    ctx = mp.get_context("spawn")
    start_at = time.time() + 3.0  # the processes import and connect first
    procs, pipes = [], []
    for k in range(PROCESSES):
        mine = names[k::PROCESSES]
        if not mine:
            continue
        parent, child = ctx.Pipe(duplex=False)
        p = ctx.Process(target=publisher_main, args=(svc.zenoh_endpoint, dataset, mine, frames, (names_, units),
                                                     seconds, binary, start_at, child))
        p.start()
        procs.append(p)
        pipes.append(parent)
    with PlanLoop(session, body) as plans:
        sent: dict[str, list[float]] = {}
        for pipe in pipes:
            sent.update(pipe.recv())
        for p in procs:
            p.join(60)

        def ended() -> bool:
            status, doc = http_json(f"{svc.base_url}/v1/datasets/{dataset}", timeout=30)
            return status == 200 and doc["n_trials"] == n and all(t["state"] != "receiving" for t in doc["trials"])

        wait_until(ended, 120, interval=0.5, message=f"the {n} trials of {dataset} ending")
    acks.sub.undeclare()
    status, doc = http_json(f"{svc.base_url}/v1/datasets/{dataset}", timeout=30)
    stored = {t["trial"]: t for t in doc["trials"]}
    published = sum(len(v) for v in sent.values())
    n_stored = sum(t["n_frames"] for t in stored.values())
    latency = np.concatenate([acks.latencies(name, sent[name]) for name in names if name in sent] or [np.array([])])
    last_ack = max((a[-1][0] for a in acks.acks.values() if a), default=start_at)
    plan = ms(plans.latencies)
    lost = published - n_stored
    complete = sum(t["state"] == "complete" for t in stored.values())
    return {"encoding": "binary" if binary else "json", "publishers": n, "seconds": seconds,
            "published": published, "stored": n_stored, "lost": lost, "complete": complete,
            "stored_per_s": n_stored / max(1e-9, last_ack - start_at), "latency": ms(latency), "plan": plan,
            "plan_alone": ms(alone.latencies),
            "plan_failures": plans.failures,
            "holds": lost == 0 and complete == n and plan["p99_ms"] <= PLAN_P99_TARGET_MS}


def main() -> int:
    p = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    p.add_argument("--publishers", default="5,10,20,30", help="comma-separated N")
    p.add_argument("--seconds", type=float, default=10.0, help="streaming time per configuration")
    p.add_argument("--encodings", default="json,binary")
    p.add_argument("--json", action="store_true", help="print the results as JSON too")
    args = p.parse_args()

    import zenoh

    from fpca.datasets.location import data_root
    from service.zenoh_config import zenoh_config
    from tests.support.service_process import start_with_kernel_set

    root = data_root(None)
    glove = glove_frames(root)
    cost = in_process_cost(glove[0])
    print(f"ingest worker per frame, in process (no Zenoh; writes and live view included): json "
          f"{cost['json']:.0f} us, binary {cost['binary']:.0f} us (binary/json {cost['binary'] / cost['json']:.2f})")
    with tempfile.TemporaryDirectory(prefix="fpca-bench-ingest-") as tmp:
        svc = start_with_kernel_set(Path(tmp) / "home", root)
        session = zenoh.open(zenoh_config(mode="client", connect=[svc.zenoh_endpoint]))
        results: list[dict[str, Any]] = []
        try:
            body = plan_body(svc.base_url)
            with PlanLoop(session, body) as baseline:
                time.sleep(args.seconds)
            base = ms(baseline.latencies)
            print(f"plan over Zenoh, no ingest: median {base['median_ms']:.2f} ms, p99 {base['p99_ms']:.2f} ms "
                  f"({base['n']} plans)")
            print(f"{'enc':>6} {'N':>3} {'frames/s':>9} {'published':>9} {'lost':>5} {'complete':>8} "
                  f"{'lat med':>8} {'lat p99':>8} {'plan med':>8} {'plan p99':>8} {'alone p99':>9}  holds")
            for encoding in args.encodings.split(","):
                for n in (int(x) for x in args.publishers.split(",")):
                    r = run_case(svc, session, body, glove, n, args.seconds, encoding == "binary")
                    results.append(r)
                    print(f"{r['encoding']:>6} {n:>3} {r['stored_per_s']:>9.0f} {r['published']:>9} {r['lost']:>5} "
                          f"{r['complete']:>5}/{n:<2} {r['latency']['median_ms']:>6.1f}ms "
                          f"{r['latency']['p99_ms']:>6.1f}ms {r['plan']['median_ms']:>6.2f}ms "
                          f"{r['plan']['p99_ms']:>6.2f}ms {r['plan_alone']['p99_ms']:>7.2f}ms  "
                          f"{'yes' if r['holds'] else 'NO'}", flush=True)
        finally:
            session.close()
            svc.stop()
    for encoding in args.encodings.split(","):
        held = [r["publishers"] for r in results if r["encoding"] == encoding and r["holds"]]
        print(f"{encoding}: highest N that holds (0 lost, all complete, plan p99 <= {PLAN_P99_TARGET_MS:g} ms): "
              f"{max(held) if held else 'none'}")
    if args.json:
        print(json.dumps({"worker_us_per_frame": cost, "baseline_plan": base, "results": results}, indent=1))
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
