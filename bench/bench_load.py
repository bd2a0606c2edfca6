"""Load benchmark: plan requests from several client processes over HTTP and Zenoh, for a bounded time, while
kernel-set builds run; throughput, median, p99, max and errors (targets: zero errors, p99 < 20 ms).

Run ``python bench/bench_load.py [--duration S] [--rate R] [--http-clients N] [--zenoh-clients N] [--json]``.
It fills a fresh store with ``default@1`` (kernels of the real Bandai normal and elderly raises, built in this
process) and starts ``fpca serve`` on free loopback ports (no default build, no live recording) with the tests'
harness (``tests/support/service_process.py``: its own process group, stopped at the end), then runs the same
client processes in four phases of ``--duration`` seconds:

1. quiet, back to back: every client sends its next request as soon as the last is answered. This saturates
   the service (4 clients on 2 cores): its throughput is the figure, its latency is the queue (Little's law).
2. builds, back to back: the same while builds of all 371 raises run back to back (each POST
   ``/v1/kernel-sets/load/builds`` with the report, so the build worker and the report worker both compute).
3. quiet, paced: each client sends ``--rate`` requests per second on a fixed schedule (a robot asking for a
   plan every 25 ms by default); latency counts from when a request was due, so a client that falls behind
   pays the wait (no coordinated omission). This is the latency a robot sees: the p99 target applies here.
4. builds, paced: the same while the builds run.

Each client is its own process (spawned) with its own connection: HTTP clients use one stdlib keep-alive
connection (POST ``.../plan``), Zenoh clients a client-mode session with a declared querier; every request is
the thesis task of a random real ``normal`` trial (``bench_service.thesis_requests``). An error is any non-200
answer, error reply, missing reply or exception. Absolute times move a lot on a shared 2-core machine: read
the loaded figures against the quiet ones of the same run.
"""

from __future__ import annotations

import argparse
import json
import multiprocessing as mp
import os
import sys
import tempfile
import threading
import time
from pathlib import Path
from typing import Any

import numpy as np

ROOT = Path(__file__).resolve().parent.parent
sys.path[:0] = [str(ROOT / "bench"), str(ROOT)]
from bench_service import (  # noqa: E402 - the sibling benchmark's transports, reused
    DATASET,
    PLAN_KEY,
    PLAN_PATH,
    TERMINAL,
    Http,
    ZenohQuery,
    thesis_requests,
    zenoh_session,
)

from tests.support.service_process import ServiceProcess, start_with_kernel_set  # noqa: E402 - the tests' harness

TARGET_P99_MS = 20.0
LOAD_SET = "load"


def client_main(transport: str, port: int, endpoint: str, requests: list[bytes], duration: float,
                start_at: float, rate: float, offset: float, out: Any) -> None:
    """One client process: from ``start_at`` (time.time) for ``duration`` s, send plans back to back
    (``rate`` 0) or ``rate`` per second on a fixed schedule, shifted by ``offset`` periods (clients are not in
    lockstep: a request per client at the same instant would measure the queue of that burst)."""
    from threadpoolctl import threadpool_limits

    threadpool_limits(1)
    latencies: list[float] = []
    sent_at: list[float] = []  # seconds into the window, to place the slowest requests against the builds
    errors: list[str] = []
    if transport == "http":
        http = Http(port, timeout=30)

        def send(body: bytes) -> None:
            status, data = http.call("POST", PLAN_PATH, body)
            if status != 200:
                raise RuntimeError(f"HTTP {status}: {data[:200]!r}")
    else:
        session = zenoh_session(endpoint)
        query = ZenohQuery(session, PLAN_KEY, timeout=10.0)

        def send(body: bytes) -> None:
            query.get(body)

    for body in requests[:5]:  # warm the connection and the planner
        send(body)
    while time.time() < start_at:
        time.sleep(0.001)
    end = start_at + duration
    i = 0
    while time.time() < end:
        body = requests[i % len(requests)]
        due = start_at + (i + offset) / rate if rate > 0 else time.time()
        i += 1
        while (ahead := due - time.time()) > 0:
            time.sleep(ahead)
        try:
            send(body)
        except Exception as exc:  # noqa: BLE001 - every failure counts as an error
            errors.append(f"{type(exc).__name__}: {exc}"[:200])
        # from when the request was due, not when it left: a paced client that falls behind counts the wait
        # (no coordinated omission)
        latencies.append(time.time() - due)
        sent_at.append(due - start_at)
    out.put({"transport": transport, "latencies": latencies, "sent_at": sent_at, "errors": errors})
    if transport != "http":
        query.close()
        session.close()


def run_clients(server: ServiceProcess, requests: list[bytes], n_http: int, n_zenoh: int, duration: float,
                rate: float = 0.0, during: Any = None) -> dict[str, dict[str, Any]]:
    ctx = mp.get_context("spawn")
    out = ctx.Queue()
    start_at = time.time() + 8.0  # every client connected and warm before the window opens
    kinds = ["http"] * n_http + ["zenoh"] * n_zenoh
    procs = [ctx.Process(target=client_main, args=(kind, server.port, server.zenoh_endpoint, requests, duration,
                                                   start_at, rate, k / len(kinds), out))
             for k, kind in enumerate(kinds)]
    for p in procs:
        p.start()
    if during is not None:
        during(start_at, duration)
    results = [out.get(timeout=duration + 300) for _ in procs]
    for p in procs:
        p.join(30)
    by_kind: dict[str, dict[str, Any]] = {}
    for kind in ("http", "zenoh"):
        mine = [r for r in results if r["transport"] == kind]
        if not mine:
            continue
        lat = np.concatenate([np.asarray(r["latencies"]) for r in mine]) * 1e3
        errors = [e for r in mine for e in r["errors"]]
        sent_at = np.concatenate([np.asarray(r["sent_at"]) for r in mine])
        slowest = np.argsort(lat)[::-1][:5]
        by_kind[kind] = {"clients": len(mine), "requests": int(lat.size), "throughput_per_s": lat.size / duration,
                         "median_ms": float(np.median(lat)), "p99_ms": float(np.percentile(lat, 99)),
                         "max_ms": float(lat.max()), "errors": len(errors), "first_errors": errors[:3],
                         "slowest": [(round(float(sent_at[i]), 2), round(float(lat[i]), 1)) for i in slowest]}
    return by_kind


def keep_building(server: ServiceProcess, start_at: float, duration: float,
                  log: list[dict[str, Any]]) -> threading.Thread:
    """A thread that keeps one build of the 371 raises (with its report) running through the window."""

    def loop() -> None:
        http = Http(server.port, timeout=60)
        while time.time() < start_at - 3.0:
            time.sleep(0.05)
        while time.time() < start_at + duration:
            t0 = time.time()
            status, body = http.json("POST", f"/v1/kernel-sets/{LOAD_SET}/builds", {"dataset": DATASET})
            if status != 202:
                log.append({"error": f"build POST {status}: {body}"})
                return
            job_url = body["job"]["url"]
            while True:
                status, job = http.json("GET", job_url)
                if job["state"] in TERMINAL:
                    break
                time.sleep(0.2)
            log.append({"state": job["state"], "started": t0 - start_at, "seconds": time.time() - t0})
        http.close()

    thread = threading.Thread(target=loop, daemon=True)
    thread.start()
    return thread


def main(argv: list[str] | None = None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--duration", type=float, default=20.0, help="seconds per phase (default 20)")
    ap.add_argument("--http-clients", type=int, default=2)
    ap.add_argument("--zenoh-clients", type=int, default=2)
    ap.add_argument("--rate", type=float, default=40.0,
                    help="requests/s per client in the paced phases (default 40: one plan every 25 ms)")
    ap.add_argument("--data", default=os.environ.get("FPCA_DATA"))
    ap.add_argument("--json", action="store_true")
    args = ap.parse_args(argv)
    from threadpoolctl import threadpool_limits

    threadpool_limits(1)
    from fpca.datasets.location import data_root

    data = str(data_root(args.data))
    requests = [json.dumps(r).encode() for r in thesis_requests(data, 200, (60, 75, 90), seed=7)]
    with tempfile.TemporaryDirectory(prefix="fpca-bench-load-") as tmp:
        # default@1 built in this process, then the service over it (returns once /v1/ready answers)
        server = start_with_kernel_set(Path(tmp) / "home", Path(data), {"FPCA_RERUN_LIVE": "none"},
                                       ready_timeout=180.0)
        try:
            phases: dict[str, dict[str, Any]] = {}
            builds: list[dict[str, Any]] = []
            for rate in (0.0, args.rate):
                paced = f"{rate:g}/s per client" if rate else "back to back"
                phases[f"quiet, {paced}"] = run_clients(server, requests, args.http_clients, args.zenoh_clients,
                                                        args.duration, rate)
                threads: list[threading.Thread] = []
                phases[f"builds, {paced}"] = run_clients(
                    server, requests, args.http_clients, args.zenoh_clients, args.duration, rate,
                    during=lambda s, d, started=threads: started.append(keep_building(server, s, d, builds)))
                for t in threads:
                    t.join(900)
        finally:
            server.stop()
    report = {"duration_s": args.duration, "rate_per_client": args.rate, "phases": phases, "builds": builds,
              "target_p99_ms": TARGET_P99_MS}
    if args.json:
        print(json.dumps(report, indent=2))
        return 0
    ran = ", ".join(f"{b.get('state')} in {b.get('seconds', 0):.1f} s" for b in builds) or "none"
    print(f"load: {args.http_clients} HTTP + {args.zenoh_clients} Zenoh client processes, {args.duration:g} s per "
          f"phase, back to back (saturation: the throughput) and paced at {args.rate:g} requests/s per client "
          f"(a robot's request rate: the latency); builds of the 371 raises during the 'builds' phases: {ran}")
    print(f"{'phase':<30}{'transport':<10}{'requests':>9}{'req/s':>9}{'median ms':>11}{'p99 ms':>9}{'max ms':>9}"
          f"{'errors':>8}  p99 target {TARGET_P99_MS:g} ms")
    for phase, results in phases.items():
        for kind, r in results.items():
            verdict = "met" if r["p99_ms"] < TARGET_P99_MS and r["errors"] == 0 else "MISSED"
            print(f"{phase:<30}{kind:<10}{r['requests']:>9}{r['throughput_per_s']:>9.0f}{r['median_ms']:>11.2f}"
                  f"{r['p99_ms']:>9.2f}{r['max_ms']:>9.1f}{r['errors']:>8}  {verdict}")
            print("    slowest (s into the window: ms) " + ", ".join(f"{t:.2f}: {ms:.0f}" for t, ms in r["slowest"]))
            for e in r["first_errors"]:
                print(f"    error: {e}")
    names = list(phases)
    for quiet, loaded in zip(names[::2], names[1::2], strict=True):
        for kind in phases[loaded]:
            q, ld = phases[quiet][kind], phases[loaded][kind]
            print(f"{loaded} / {quiet}, {kind}: p99 {ld['p99_ms'] / q['p99_ms']:.2f}, "
                  f"throughput {ld['throughput_per_s'] / q['throughput_per_s']:.2f}")
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
