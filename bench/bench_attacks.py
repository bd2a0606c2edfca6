"""Benchmark: what one client without the token can cost a real ``fpca serve`` (issue 19), on loopback.

1. Memory after 200 plans of distinct lengths up to the wire maximum (10,000 frames): the resident memory of the
   service and its costly-plan worker, against the cache budget (``FPCA_CACHE_BYTES``) + 100 MB.
2. Latency of normal plans (the thesis task, 75 frames) over HTTP and Zenoh while, at the same time, a maximal
   allowed plan (10,000 frames, joint limits on every frame) and a maximal allowed upload (a real Bandai BVH
   stretched to the frame limit per file) run again and again: p99 against 50 ms, errors against 0.
3. A 300 MB chunked body sent to the plan route (and to the upload route): how much the service grows (target: at
   most 1 MB beyond the limit) and how long it takes to refuse it.

Not a test: figures, printed with their targets. ``python bench/bench_attacks.py [--plans 200] [--normal 400]``.
"""

from __future__ import annotations

import argparse
import contextlib
import gzip
import http.client
import io
import json
import socket
import sys
import tempfile
import threading
import time
from collections.abc import Callable, Iterator
from pathlib import Path
from typing import Any

import numpy as np

ROOT = Path(__file__).resolve().parents[1]
sys.path[:0] = [str(ROOT / "bench"), str(ROOT)]
from bench_service import Http, ZenohQuery, ms_stats, verdict, zenoh_session  # noqa: E402 - the sibling's transports

from tests.support.requests import thesis_task  # noqa: E402
from tests.support.service_process import ServiceProcess, start_with_kernel_set  # noqa: E402

MB = 1024 * 1024
N_MAX = 10_000
CACHE_BYTES = 512 * MB


# ---------------------------------------------------------------------------------------- measuring
def tree_kib(svc: ServiceProcess, field: str = "VmRSS") -> int:
    """``field`` of the service process and its children (the costly-plan worker, upload checks), KiB."""
    total = 0
    for pid in [svc.process.pid, *children(svc.process.pid)]:
        with contextlib.suppress(OSError):
            for line in Path(f"/proc/{pid}/status").read_text().splitlines():
                if line.startswith(f"{field}:"):
                    total += int(line.split()[1])
    return total


def children(pid: int) -> list[int]:
    """Every descendant of ``pid`` (the children of each of its threads: the plan worker is started by one)."""
    found = []
    with contextlib.suppress(OSError):
        for task in Path(f"/proc/{pid}/task").iterdir():
            with contextlib.suppress(OSError):
                for child in (task / "children").read_text().split():
                    found += [int(child), *children(int(child))]
    return found


def reset_peaks(svc: ServiceProcess) -> None:
    for pid in [svc.process.pid, *children(svc.process.pid)]:
        with contextlib.suppress(OSError):
            Path(f"/proc/{pid}/clear_refs").write_text("5")


def stretched(task: dict[str, Any], n: int, **extra: Any) -> dict[str, Any]:
    cons = [dict(c, frame=min(c["frame"] * n // 75, n - 1)) for c in task["constraints"]]
    return {**task, "n_frames": n, "constraints": cons, **extra}


def plan_path(version: str = "latest") -> str:
    return f"/v1/kernel-sets/default/versions/{version}/plan"


# ---------------------------------------------------------------------------------------- 1. memory
def memory_case(svc: ServiceProcess, task: dict[str, Any], n_plans: int) -> dict[str, Any]:
    http = Http(int(svc.base_url.rsplit(":", 1)[1]), timeout=300)
    http.call("POST", plan_path(), json.dumps(task).encode())
    http.call("POST", plan_path(), json.dumps(stretched(task, 2000)).encode())  # the worker up: its imports are no
    before = tree_kib(svc)  # growth
    lengths = np.unique(np.linspace(2, N_MAX, n_plans).astype(int))
    statuses: dict[int, int] = {}
    t0 = time.perf_counter()
    for i, n in enumerate(lengths):
        status, _ = http.call("POST", plan_path(), json.dumps(stretched(task, int(n))).encode())
        statuses[status] = statuses.get(status, 0) + 1
        if (i + 1) % 50 == 0:
            print(f"  {i + 1}/{len(lengths)} plans, {tree_kib(svc) / 1024:.0f} MiB", file=sys.stderr, flush=True)
    after = tree_kib(svc)
    peak = tree_kib(svc, "VmHWM")
    http.close()
    return {"plans": len(lengths), "statuses": statuses, "seconds": time.perf_counter() - t0,
            "before_mib": before / 1024, "after_mib": after / 1024, "growth_mib": (after - before) / 1024,
            "peak_mib": peak / 1024, "target_mib": CACHE_BYTES / MB + 100}


# ---------------------------------------------------------------------------------------- 2. latency under load
def big_bvh(data: Path, n_frames: int) -> bytes:
    """A real Bandai BVH with its motion repeated to ``n_frames`` frames, gzipped (a valid, maximal recording)."""
    source = sorted((data / "bandai-namco-2" / "raise-up-right-hand").glob("*_normal_*.bvh.gz"))[0]
    text = gzip.decompress(source.read_bytes()).decode()
    head, _, motion = text.partition("MOTION")
    lines = [ln for ln in motion.strip().splitlines() if ln.strip()]
    frames = [ln for ln in lines if not ln.startswith(("Frames", "Frame Time"))]
    rate = next(ln for ln in lines if ln.startswith("Frame Time"))
    body = [frames[i % len(frames)] for i in range(n_frames)]
    out = f"{head}MOTION\nFrames: {n_frames}\n{rate}\n" + "\n".join(body) + "\n"
    return gzip.compress(out.encode(), compresslevel=6)


def multipart(files: list[tuple[str, bytes]]) -> tuple[bytes, str]:
    boundary = "fpcabenchboundary"
    buf = io.BytesIO()
    for name, data in files:
        buf.write(f"--{boundary}\r\nContent-Disposition: form-data; name=\"files\"; filename=\"{name}\"\r\n"
                  "Content-Type: application/octet-stream\r\n\r\n".encode())
        buf.write(data + b"\r\n")
    buf.write(f"--{boundary}--\r\n".encode())
    return buf.getvalue(), f"multipart/form-data; boundary={boundary}"


class Background(threading.Thread):
    """Repeats one request until stopped; counts answers by status."""

    def __init__(self, port: int, path: str, body: bytes | Callable[[int], bytes], content_type: str) -> None:
        super().__init__(daemon=True)
        self.port, self.path, self.content_type = port, path, content_type
        self.body = body if callable(body) else (lambda _i, b=body: b)
        self.stop = threading.Event()
        self.statuses: dict[int, int] = {}
        self.seconds: list[float] = []

    def run(self) -> None:
        i = 0
        while not self.stop.is_set():
            conn = http.client.HTTPConnection("127.0.0.1", self.port, timeout=600)
            body = self.body(i)
            i += 1
            t = time.perf_counter()
            try:
                conn.request("POST", self.path, body=body, headers={"Content-Type": self.content_type})
                r = conn.getresponse()
                r.read()
                self.statuses[r.status] = self.statuses.get(r.status, 0) + 1
            except OSError as exc:
                key = -1 if not isinstance(exc, TimeoutError) else -2
                self.statuses[key] = self.statuses.get(key, 0) + 1
            finally:
                conn.close()
            self.seconds.append(time.perf_counter() - t)


def latency_case(svc: ServiceProcess, task: dict[str, Any], data: Path, n_normal: int, upload_frames: int
                 ) -> dict[str, Any]:
    port = int(svc.base_url.rsplit(":", 1)[1])
    normal = json.dumps(task).encode()
    def maximal_of(i: int) -> bytes:  # a new length each time (9,951-10,000 frames): a cold grid, about a second
        return json.dumps(stretched(task, N_MAX - i % 50, joint_limits=[[-3.0, 3.0]] * 4, limit_stride=1)).encode()

    maximal = maximal_of(0)
    upload, content_type = multipart([("big.bvh.gz", big_bvh(data, upload_frames))])
    http = Http(port, timeout=120)
    session = zenoh_session(svc.zenoh_endpoint)
    query = ZenohQuery(session, "fpca/v1/plan/default/latest", timeout=60)
    for _ in range(20):  # warm: the planner and the grid of 75 frames
        http.call("POST", plan_path(), normal)
        query.get(normal)
    http.call("POST", plan_path(), maximal)  # and the costly-plan worker (started on first use)
    load = [Background(port, plan_path(), lambda i: maximal_of(i + 1), "application/json"),
            Background(port, "/v1/datasets", upload, content_type)]
    for b in load:
        b.start()
    time.sleep(1.0)  # both under way
    times: dict[str, list[float]] = {"http": [], "zenoh": []}
    errors = {"http": 0, "zenoh": 0}
    for i in range(n_normal):
        transport = "http" if i % 2 == 0 else "zenoh"
        t = time.perf_counter()
        try:
            if transport == "http":
                status, _ = http.call("POST", plan_path(), normal)
                ok = status == 200
            else:
                query.get(normal)
                ok = True
        except Exception:  # noqa: BLE001 - an error is a figure here
            ok = False
        times[transport].append(time.perf_counter() - t)
        errors[transport] += not ok
        time.sleep(0.005)
    for b in load:
        b.stop.set()
    for b in load:
        b.join(timeout=600)
    query.close()
    session.close()
    http.close()
    return {"http": ms_stats(times["http"]), "zenoh": ms_stats(times["zenoh"]), "errors": errors,
            "maximal_plan": {"statuses": load[0].statuses, "median_s": float(np.median(load[0].seconds or [0]))},
            "upload": {"statuses": load[1].statuses, "bytes": len(upload), "frames": upload_frames,
                       "median_s": float(np.median(load[1].seconds or [0]))}}


# ---------------------------------------------------------------------------------------- 3. a huge chunked body
def chunked_case(svc: ServiceProcess, path: str, content_type: str, total: int, limit: int) -> dict[str, Any]:
    """Send ``total`` bytes as chunks of 64 KiB until the service answers or closes; memory before and at peak."""
    port = int(svc.base_url.rsplit(":", 1)[1])
    time.sleep(0.5)
    reset_peaks(svc)
    before = tree_kib(svc)
    sock = socket.create_connection(("127.0.0.1", port), timeout=120)
    sock.sendall(f"POST {path} HTTP/1.1\r\nHost: 127.0.0.1\r\nContent-Type: {content_type}\r\n"
                 "Transfer-Encoding: chunked\r\n\r\n".encode())
    chunk = b"[" + b"1," * (32 * 1024 - 1) + b"1"  # 64 KiB of JSON-ish bytes
    frame = f"{len(chunk):x}\r\n".encode() + chunk + b"\r\n"
    sent, t0, answer = 0, time.perf_counter(), b""
    sock.setblocking(False)
    try:
        while sent < total:
            with contextlib.suppress(BlockingIOError):
                answer += sock.recv(65536)
            if answer:
                break
            try:
                sock.setblocking(True)
                sock.settimeout(30)
                sock.sendall(frame)
                sock.setblocking(False)
            except (BrokenPipeError, ConnectionResetError):
                break
            sent += len(chunk)
        refused_after = time.perf_counter() - t0
        sock.setblocking(True)
        sock.settimeout(30)
        with contextlib.suppress(OSError):
            while b"\r\n\r\n" not in answer:
                more = sock.recv(65536)
                if not more:
                    break
                answer += more
    finally:
        sock.close()
    peak = tree_kib(svc, "VmHWM")
    status = answer.split(b" ", 2)[1].decode() if answer.startswith(b"HTTP/") else "closed"
    return {"path": path, "status": status, "sent_mib": sent / MB, "seconds": refused_after,
            "limit_mib": limit / MB, "growth_mib": (peak - before) / 1024,
            "beyond_limit_mib": max(0.0, (peak - before) / 1024 - limit / MB), "target_beyond_mib": 1.0}


# ---------------------------------------------------------------------------------------- report
def print_report(r: dict[str, Any]) -> None:
    if "memory" in r:
        print_memory(r["memory"])
    if "latency" in r:
        print_latency(r["latency"])
    if "chunked" in r:
        print_chunked(r["chunked"])


def print_memory(m: dict[str, Any]) -> None:
    print("\n1. Memory after plans of distinct lengths (service + costly-plan worker, resident)")
    print(f"  {m['plans']} plans of 2..{N_MAX} frames in {m['seconds']:.0f} s, answers {m['statuses']}")
    print(f"  before {m['before_mib']:.0f} MiB, after {m['after_mib']:.0f} MiB, peak {m['peak_mib']:.0f} MiB: growth "
          f"{m['growth_mib']:.0f} MiB ({verdict(m['growth_mib'], m['target_mib'])}: the cache budget + 100 MB)")


def print_latency(lat: dict[str, Any]) -> None:
    print("\n2. Normal plans (thesis task, 75 frames) while a maximal plan and a maximal upload repeat (ms)")
    print("  transport   median      p99      max  errors  target p99")
    for t in ("http", "zenoh"):
        s = lat[t]
        print(f"  {t:9s} {s['median_ms']:8.2f} {s['p99_ms']:8.2f} {s['max_ms']:8.1f} {lat['errors'][t]:7d}  "
              f"{verdict(s['p99_ms'], 50)}")
    big, up = lat["maximal_plan"], lat["upload"]
    print(f"  beside them: maximal plans {big['statuses']} (median {big['median_s']:.2f} s each), uploads of "
          f"{up['frames']:,} frames ({up['bytes'] / MB:.1f} MB gzipped) {up['statuses']} (median "
          f"{up['median_s']:.2f} s each)")


def print_chunked(cases: list[dict[str, Any]]) -> None:
    print("\n3. A 300 MB chunked body")
    for c in cases:
        print(f"  {c['path']}: {c['status']} after {c['sent_mib']:.1f} MiB sent in {c['seconds'] * 1000:.0f} ms; "
              f"the service grew {c['growth_mib']:.1f} MiB (limit {c['limit_mib']:.0f} MiB; beyond it "
              f"{c['beyond_limit_mib']:.1f} MiB, {verdict(c['beyond_limit_mib'], c['target_beyond_mib'])})")


@contextlib.contextmanager
def served(data: Path, home: Path | None) -> Iterator[ServiceProcess]:
    with contextlib.ExitStack() as stack:
        where = home or Path(stack.enter_context(tempfile.TemporaryDirectory(prefix="fpca-attacks-")))
        svc = start_with_kernel_set(where / "home", data, {"FPCA_RERUN_LIVE": "none"})
        try:
            yield svc
        finally:
            svc.stop()


def main(argv: list[str] | None = None) -> int:
    from fpca.datasets.location import data_root as data_root_of

    p = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    p.add_argument("--plans", type=int, default=200, help="plans of distinct lengths (default 200)")
    p.add_argument("--normal", type=int, default=400, help="normal plans timed under load (default 400)")
    p.add_argument("--upload-frames", type=int, default=100_000, help="frames of the maximal upload's file")
    p.add_argument("--chunked-mb", type=int, default=300)
    p.add_argument("--data", type=Path, default=None, help="recordings root (default $FPCA_DATA)")
    p.add_argument("--parts", default="1,2,3", help="which cases to run (default 1,2,3)")
    p.add_argument("--json", action="store_true")
    args = p.parse_args(argv)
    data = args.data or data_root_of()
    task = thesis_task(data)
    report: dict[str, Any] = {}
    parts = set(args.parts.split(","))
    if "1" in parts:
        with served(data, None) as svc:
            print("1. memory ...", file=sys.stderr, flush=True)
            report["memory"] = memory_case(svc, task, args.plans)
    if "2" in parts:
        with served(data, None) as svc:
            print("2. latency under load ...", file=sys.stderr, flush=True)
            report["latency"] = latency_case(svc, task, data, args.normal, args.upload_frames)
    if "3" in parts:
        with served(data, None) as svc:
            print("3. chunked bodies ...", file=sys.stderr, flush=True)
            report["chunked"] = [
                chunked_case(svc, plan_path(), "application/json", args.chunked_mb * MB, 4 * MB),
                chunked_case(svc, "/v1/datasets", "multipart/form-data; boundary=x", args.chunked_mb * MB, 200 * MB)]
    print(json.dumps(report, indent=1) if args.json else "", end="")
    print_report(report)
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
