"""Benchmark: the service end to end (``fpca serve``: HTTP and Zenoh), beside the in-process planner and the floors.

Run ``python bench/bench_service.py [--requests N] [--json] [--no-build] [--profile]``. It starts ``fpca serve``
with the tests' harness (``tests/support/service_process.py``: free loopback ports, a fresh store, its own process
group, stopped at the end), waits for the ``default`` kernel set (first start: a build job of the 371 Bandai
raises) and for that job to end, then:

1. plan latency of the thesis task on the ``normal`` kernels (start / via / end poses of real ``normal``
   trials: frame 0, the frame of maximal hand height, the last frame, placed at frames 0 / n//2 / n-1 of an
   n-frame plan, n in 60 / 75 / 90 at 30 fps, zero velocity at all three; objective ``map``, 29 harmonics x 4
   postures = 116 weights), ``--requests`` requests drawn at random, over HTTP (stdlib http.client, one
   keep-alive connection, POST .../plan) and over Zenoh (a client-mode session of this process connected to
   the service's endpoint; ``declare_querier`` + ``get``; the first ok reply);
2. interleaved with them, request by request: the transport floors (HTTP ``GET /v1/health`` on the same
   connection; Zenoh ``fpca/v1/ping``), the library's plan time (``Planner(ks["normal"]).plan`` on the kernel
   set downloaded from the service), the whole handler (``Plans.plan`` over a private copy of the store) and
   the ASGI app called in-process (FastAPI + middleware, no socket); overhead = transport - floor - planner;
3. throughput (plans/s) with 1, 2, 4 concurrent client processes (spawned, each its own connection);
4. HTTP plan latency while a build job runs (``POST /v1/kernel-sets/bench/builds``), against a baseline of
   the same loop measured just before it;
5. a quiet build job of the 371 raises: time from the POST to the version being listed, the job's stage
   times, and the time to the job's end (report and recording attached).

Last, where the handler's time goes: its pieces timed one by one (``resolve``, ``PlanRequestIn``
parsing, ``wire_plan_request``, ``Planner.plan``, the derivatives the reply carries, ``plan_json``);
``--profile`` adds cProfile's top functions of ``Plans.plan`` and of the ASGI call. One BLAS thread in
this process. Absolute times move a lot on a shared machine: compare the columns measured in the same run.
"""

from __future__ import annotations

import argparse
import asyncio
import contextlib
import cProfile
import http.client
import io
import json
import multiprocessing as mp
import os
import pstats
import re
import shutil
import sys
import tempfile
import time
from collections.abc import Awaitable, Callable, Iterator, MutableMapping, Sequence
from pathlib import Path
from typing import Any

import numpy as np

ROOT = Path(__file__).resolve().parent.parent
sys.path.insert(0, str(ROOT))
from tests.support.service_process import ServiceProcess, start, wait_until  # noqa: E402 - the harness the tests use

LABEL = "normal"
FRAME_RATE = 30.0
DEFAULT_SET = "default"
BENCH_SET = "bench"
DATASET = "bandai-namco-2/raise-up-right-hand"
PLAN_PATH = f"/v1/kernel-sets/{DEFAULT_SET}/versions/latest/plan"
PLAN_KEY = f"fpca/v1/plan/{DEFAULT_SET}/latest"
PING_KEY = "fpca/v1/ping"
TARGETS = {"http_median_ms": 2.0, "zenoh_median_ms": 0.8, "build_p99_ms": 20.0, "visible_s": 5.0}
TERMINAL = {"succeeded", "failed", "cancelled", "interrupted"}
WARMUP = 5  # untimed requests per client before any timing
FLOOR_RATIO = 1.3  # target: a plan's median at most this x (its transport's floor + the in-process planner)


# ---------------------------------------------------------------------------------------- statistics
def ms_stats(seconds: Sequence[float]) -> dict[str, float]:
    a = np.asarray(seconds, dtype=np.float64) * 1e3
    if a.size == 0:
        return {"n": 0, "median_ms": float("nan"), "p99_ms": float("nan"), "max_ms": float("nan")}
    return {"n": int(a.size), "median_ms": float(np.median(a)), "p99_ms": float(np.percentile(a, 99)),
            "max_ms": float(a.max())}


def verdict(value: float, target: float) -> str:
    return f"<= {target:g}: {'met' if value <= target else 'MISSED'}"


# ---------------------------------------------------------------------------------------- the server
@contextlib.contextmanager
def running_server(home: Path, data: str) -> Iterator[ServiceProcess]:
    """``fpca serve`` over the store ``home`` in its own process group on free loopback ports (the tests' harness:
    returns once ``/v1/ready`` answers; SIGTERM, then SIGKILL of the group, at the end)."""
    server = start(home, data)
    try:
        yield server
    finally:
        server.stop()


class Http:
    """One keep-alive connection (stdlib http.client)."""

    def __init__(self, port: int, timeout: float = 120.0) -> None:
        self.port = port
        self.reconnects = 0
        self.conn = http.client.HTTPConnection("127.0.0.1", port, timeout=timeout)

    def call(self, method: str, path: str, body: bytes | None = None) -> tuple[int, bytes]:
        headers = {"Content-Type": "application/json"} if body is not None else {}
        try:
            self.conn.request(method, path, body=body, headers=headers)
            r = self.conn.getresponse()
        except (BrokenPipeError, ConnectionResetError, http.client.RemoteDisconnected):
            # uvicorn closes a connection idle for 5 s (timeout_keep_alive): reconnect once; never inside a
            # timed loop (those send back to back)
            self.reconnects += 1
            self.conn.close()
            self.conn.request(method, path, body=body, headers=headers)
            r = self.conn.getresponse()
        return r.status, r.read()

    def json(self, method: str, path: str, body: Any = None) -> tuple[int, Any]:
        status, data = self.call(method, path, None if body is None else json.dumps(body).encode())
        return status, json.loads(data) if data else None

    def close(self) -> None:
        self.conn.close()


def wait_for(check: Callable[[], bool], timeout: float, what: str, server: ServiceProcess,
             interval: float = 0.2) -> None:
    """Until ``check()`` is true (exceptions count as not yet); RuntimeError with the service's log tail when it
    times out or the service exits."""
    try:
        wait_until(check, timeout, interval=interval, message=f"waiting for {what}", process=server.process)
    except AssertionError as exc:
        raise RuntimeError(f"{exc}:\n{server.log_tail()}") from None


def http_ok(port: int, path: str) -> bool:
    h = Http(port, timeout=10)
    try:
        return h.call("GET", path)[0] == 200
    finally:
        h.close()


def active_jobs(port: int) -> int:
    """Queued + running jobs, from the service's Prometheus gauge (there is no job list route)."""
    h = Http(port, timeout=30)
    try:
        status, text = h.call("GET", "/metrics")
    finally:
        h.close()
    if status != 200:
        return -1
    found = re.findall(rb'^fpca_jobs\{state="(queued|running)"\} ([0-9.]+)$', text, re.M)
    return int(sum(float(v) for _, v in found))


# ---------------------------------------------------------------------------------------- zenoh client
def zenoh_session(endpoint: str) -> Any:
    import zenoh

    from service.zenoh_config import zenoh_config

    return zenoh.open(zenoh_config(mode="client", connect=[endpoint]))


class ZenohQuery:
    """A declared querier on one key; ``get`` returns the first ok reply's payload (errors raise)."""

    def __init__(self, session: Any, key: str, timeout: float = 30.0) -> None:
        import zenoh

        self.key = key
        self.querier = session.declare_querier(key, consolidation=zenoh.ConsolidationMode.NONE, timeout=timeout)
        self._json = zenoh.Encoding.APPLICATION_JSON

    def get(self, payload: bytes | None = None) -> bytes:
        replies = self.querier.get(payload=payload, encoding=self._json if payload is not None else None)
        error = None
        for reply in replies:
            if reply.ok is not None:
                return bytes(reply.ok.payload.to_bytes())
            if error is None and reply.err is not None:
                error = reply.err.payload.to_bytes()
        raise RuntimeError(f"zenoh {self.key}: {error!r}" if error else f"zenoh {self.key}: no reply")

    def close(self) -> None:
        with contextlib.suppress(Exception):
            self.querier.undeclare()


# ---------------------------------------------------------------------------------------- requests
def thesis_requests(data: str | None, n_requests: int, n_frames: Sequence[int], seed: int) -> list[dict[str, Any]]:
    """The thesis task of random real ``normal`` trials (poses of fpca.planning.evaluation.reach_task) at
    frames 0 / n//2 / n-1 of an n-frame plan, zero velocities, 30 fps, the default objective (map)."""
    from fpca.datasets.bandai import load_bandai
    from fpca.planning.evaluation import reach_task

    ms = load_bandai(data, "raise-up-right-hand", styles=[LABEL])
    poses = [reach_task(t).poses for t in ms.trials]
    rng = np.random.default_rng(seed)
    docs = []
    for _ in range(n_requests):
        p = poses[int(rng.integers(len(poses)))]
        n = int(rng.choice(n_frames))
        frames = (0, n // 2, n - 1)
        zero = [0.0] * p.shape[1]
        cons = [{"kind": "position", "frame": f, "values": p[k].tolist(), "name": name}
                for k, (f, name) in enumerate(zip(frames, ("start", "via", "end"), strict=True))]
        cons += [{"kind": "velocity", "frame": f, "values": zero, "name": f"{name} velocity"}
                 for f, name in zip(frames, ("start", "via", "end"), strict=True)]
        docs.append({"class": LABEL, "n_frames": n, "frame_rate": FRAME_RATE, "constraints": cons})
    return docs


# ---------------------------------------------------------------------------------------- in-process peers
class InProcess:
    """The same kernel set in this process: the library planner, the whole handler over a private store, and
    the ASGI app (FastAPI + middleware) called without a socket."""

    def __init__(self, ks_bytes: bytes, provenance: dict[str, Any], home: Path) -> None:
        from fpca.kernel_set import KernelSet
        from fpca.planning import Planner
        from service.app import create_app
        from service.core.service import build_service
        from service.settings import Settings

        self.ks = KernelSet.from_bytes(ks_bytes, source="downloaded")
        self.planner = Planner(self.ks[LABEL])
        self.settings = Settings(home=home, data=None, host="127.0.0.1", token=None, zenoh_listen="none",
                                 build_default=False, rerun_live="none")
        self.service = build_service(self.settings, jobs_enabled=False, live_enabled=False)
        self.service.kernel_sets.store_version(DEFAULT_SET, ks_bytes, self.ks.digest, self.ks.summary(), provenance)
        self.store = self.service.store
        self.app = create_app(self.settings, jobs_enabled=False, zenoh_enabled=False, build_default=False)

    def library_request(self, doc: dict[str, Any]) -> Any:
        from service.core.wire import wire_plan_request
        from service.schemas import PlanRequestIn

        return wire_plan_request(PlanRequestIn.model_validate(doc), self.ks)

    # ASGI, in-process: one call of the app per request, no socket, no HTTP parsing
    @staticmethod
    def _scope(method: str, path: str, body: bytes) -> dict[str, Any]:
        headers = [(b"host", b"bench")]
        if body:
            headers += [(b"content-type", b"application/json"), (b"content-length", str(len(body)).encode())]
        return {"type": "http", "asgi": {"version": "3.0", "spec_version": "2.3"}, "http_version": "1.1",
                "method": method, "scheme": "http", "path": path, "raw_path": path.encode(), "query_string": b"",
                "root_path": "", "headers": headers, "client": ("127.0.0.1", 50000), "server": ("127.0.0.1", 80),
                "state": {}}

    async def asgi(self, method: str, path: str, body: bytes = b"") -> tuple[int, bytes]:
        out: dict[str, Any] = {"status": 0, "body": []}

        async def receive() -> dict[str, Any]:
            return {"type": "http.request", "body": body, "more_body": False}

        async def send(message: MutableMapping[str, Any]) -> None:
            if message["type"] == "http.response.start":
                out["status"] = message["status"]
            elif message["type"] == "http.response.body":
                out["body"].append(message.get("body", b""))

        await self.app(self._scope(method, path, body), receive, send)
        return out["status"], b"".join(out["body"])


def run_async(coro_factory: Callable[[], Any]) -> Any:
    """Run a coroutine on uvloop (what ``fpca serve`` runs) when available."""
    try:
        import uvloop

        factory = uvloop.new_event_loop
    except ImportError:  # pragma: no cover
        factory = None
    with asyncio.Runner(loop_factory=factory) as runner:
        return runner.run(coro_factory())


# ---------------------------------------------------------------------------------------- case 1 + 2: latency
LATENCY_COLUMNS = ("http_plan", "http_health", "zenoh_plan", "zenoh_ping", "planner", "service_plan",
                   "asgi_plan", "asgi_health")


async def latency_case(http: Http, zplan: ZenohQuery, zping: ZenohQuery, local: InProcess,
                       bodies: list[bytes], requests: list[Any]) -> tuple[dict[str, list[float]], float]:
    """Every column per request, interleaved (rotating the order) so all see the same machine load.
    Returns the per-column seconds and the largest |trajectory difference| HTTP vs in-process (sampled)."""
    async with local.app.router.lifespan_context(local.app):
        svc = local.app.state.service
        clock = time.perf_counter

        def http_plan(i: int) -> bytes:
            status, data = http.call("POST", PLAN_PATH, bodies[i])
            if status != 200:
                raise RuntimeError(f"HTTP plan {status}: {data[:300]!r}")
            return data

        async def asgi_plan(i: int) -> None:
            status, data = await local.asgi("POST", PLAN_PATH, bodies[i])
            if status != 200:
                raise RuntimeError(f"ASGI plan {status}: {data[:300]!r}")

        steps: dict[str, Callable[[int], Any]] = {
            "http_plan": http_plan,
            "http_health": lambda i: http.call("GET", "/v1/health"),
            "zenoh_plan": lambda i: zplan.get(bodies[i]),
            "zenoh_ping": lambda i: zping.get(),
            "planner": lambda i: local.planner.plan(requests[i]),
            "service_plan": lambda i: svc.plans.plan(DEFAULT_SET, "latest", bodies[i]),
        }
        async_steps: dict[str, Callable[[int], Awaitable[Any]]] = {
            "asgi_plan": asgi_plan, "asgi_health": lambda i: local.asgi("GET", "/v1/health")}
        # warm: every structure (n_frames) once on every path
        seen: set[int] = set()
        for i, r in enumerate(requests):
            if r.n_frames not in seen:
                seen.add(r.n_frames)
                for f in steps.values():
                    f(i)
                for g in async_steps.values():
                    await g(i)
        out: dict[str, list[float]] = {c: [] for c in LATENCY_COLUMNS}
        worst = 0.0
        for i in range(len(bodies)):
            k = i % len(LATENCY_COLUMNS)
            for name in LATENCY_COLUMNS[k:] + LATENCY_COLUMNS[:k]:
                if name in steps:
                    start = clock()
                    steps[name](i)
                    out[name].append(clock() - start)
                else:
                    start = clock()
                    await async_steps[name](i)
                    out[name].append(clock() - start)
            if i % 50 == 0:  # the service plans what the library plans
                got = np.asarray(json.loads(http_plan(i))["trajectory"])
                want = local.planner.plan(requests[i]).trajectory
                worst = max(worst, float(np.max(np.abs(got - want))))
        return out, worst


# ---------------------------------------------------------------------------------------- case 3: throughput
def _client_main(transport: str, address: str, bodies: list[bytes], barrier: Any, results: Any) -> None:
    """One concurrent client (a spawned process): warm, wait for the others, run its requests, report."""
    http: Http | None = None
    session = query = None
    try:
        if transport == "http":
            http = Http(int(address))

            def call(body: bytes) -> None:
                assert http is not None
                status, data = http.call("POST", PLAN_PATH, body)
                if status != 200:
                    raise RuntimeError(f"HTTP {status}: {data[:200]!r}")
        else:
            session = zenoh_session(address)
            query = ZenohQuery(session, PLAN_KEY)

            def call(body: bytes) -> None:
                assert query is not None
                query.get(body)

        for body in bodies[:WARMUP]:
            call(body)
        barrier.wait(120)
        lat = []
        start = time.perf_counter()
        for body in bodies:
            t0 = time.perf_counter()
            call(body)
            lat.append(time.perf_counter() - t0)
        end = time.perf_counter()
        results.put(("ok", start, end, lat))
    except Exception as exc:  # noqa: BLE001 - reported to the parent
        results.put(("error", repr(exc)))
        with contextlib.suppress(Exception):
            barrier.abort()
    finally:
        if http is not None:
            http.close()
        if query is not None:
            query.close()
        if session is not None:
            session.close()


def throughput_case(transport: str, address: str, bodies: list[bytes], n_clients: int) -> dict[str, Any]:
    """Plans/s of ``n_clients`` processes sharing ``len(bodies)`` requests, from the common start to the last
    client's end (CLOCK_MONOTONIC is one clock for every process)."""
    ctx = mp.get_context("spawn")
    barrier = ctx.Barrier(n_clients)
    results = ctx.Queue()
    share = max(1, len(bodies) // n_clients)
    procs = [ctx.Process(target=_client_main, args=(transport, address, bodies[i * share:(i + 1) * share],
                                                      barrier, results), daemon=True) for i in range(n_clients)]
    for p in procs:
        p.start()
    got = [results.get(timeout=600) for _ in procs]
    for p in procs:
        p.join(30)
        if p.is_alive():
            p.kill()
    errors = [g[1] for g in got if g[0] != "ok"]
    if errors:
        raise RuntimeError(f"{transport} client failed: {errors[0]}")
    start = min(g[1] for g in got)
    end = max(g[2] for g in got)
    lat = [x for g in got for x in g[3]]
    return {"transport": transport, "clients": n_clients, "plans": len(lat), "seconds": end - start,
            "plans_per_s": len(lat) / (end - start), **ms_stats(lat)}


# ---------------------------------------------------------------------------------------- case 4 + 5: builds
def submit_build(http: Http, name: str) -> str:
    status, body = http.json("POST", f"/v1/kernel-sets/{name}/builds", {"dataset": DATASET})
    if status != 202:
        raise RuntimeError(f"build POST answered {status}: {body}")
    return str(body["job"]["id"])


def latest_version(http: Http, name: str) -> int:
    status, body = http.json("GET", f"/v1/kernel-sets/{name}/versions/latest")
    return int(body["version"]) if status == 200 else 0


def job_ids(http: Http) -> set[str]:
    status, body = http.json("GET", "/v1/jobs?limit=1000")
    if status != 200:
        raise RuntimeError(f"GET /v1/jobs answered {status}: {body}")
    return {j["id"] for j in body["jobs"]}


class JobWatch:
    """The jobs a build POST started: the build job and whatever it queued (the service queues the report and
    recording as a job of its own once the version is stored). Each poll records when each job was first seen
    ended; ``done`` once the build job and every job that appeared after the POST have ended."""

    def __init__(self, http: Http, build_id: str, before: set[str], start: float) -> None:
        self.http, self.build_id, self.before, self.start = http, build_id, before, start
        self.jobs: dict[str, dict[str, Any]] = {}
        self.ended_s: dict[str, float] = {}

    def poll(self) -> None:
        _, body = self.http.json("GET", "/v1/jobs?limit=100")
        now = time.perf_counter() - self.start
        for j in body["jobs"]:
            if j["id"] not in self.before:
                self.jobs[j["id"]] = j
                if j["state"] in TERMINAL:
                    self.ended_s.setdefault(j["id"], now)

    @property
    def done(self) -> bool:
        return self.build_id in self.ended_s and all(i in self.ended_s for i in self.jobs)

    @property
    def stage(self) -> str:
        """``kind stage`` of the job that runs now (``queued`` before any runs)."""
        running = [j for j in self.jobs.values() if j["state"] == "running"]
        if not running:
            return "queued" if not self.ended_s else "between jobs"
        j = running[0]
        return f"{j['kind']} {str(j['stage']).split(':')[0]}"

    def summary(self) -> dict[str, Any]:
        out = {}
        for i, j in sorted(self.jobs.items(), key=lambda kv: kv[1]["created_at"]):
            role = "build" if i == self.build_id else j["kind"]
            out[role] = {"id": i, "state": j["state"], "ended_s": self.ended_s.get(i), "stages": j.get("stages", {})}
        return out


def quiet_build(port: int, timeout: float) -> dict[str, Any]:
    """POST a build; poll the latest version (every 20 ms) until the new one is listed, then the jobs (every
    0.1 s) until they end. Nothing else runs against the service meanwhile."""
    http = Http(port)
    try:
        before_version, before_jobs = latest_version(http, BENCH_SET), job_ids(http)
        start = time.perf_counter()
        build_id = submit_build(http, BENCH_SET)
        posted = time.perf_counter() - start
        watch = JobWatch(http, build_id, before_jobs, start)
        visible = None
        last_poll = time.perf_counter()
        while visible is None:
            if latest_version(http, BENCH_SET) > before_version:
                visible = time.perf_counter() - start
                break
            if time.perf_counter() - last_poll >= 0.5:
                last_poll = time.perf_counter()
                watch.poll()
                if build_id in watch.ended_s:
                    raise RuntimeError(f"the build job ended before a version was listed: {watch.jobs[build_id]}")
                if last_poll - start > timeout:
                    raise RuntimeError(f"no version after {timeout:.0f} s: {watch.jobs.get(build_id)}")
            time.sleep(0.02)
        while True:
            watch.poll()
            if watch.done:
                break
            if time.perf_counter() - start > timeout:
                raise RuntimeError(f"the jobs did not end within {timeout:.0f} s: {watch.jobs}")
            time.sleep(0.1)
        version = latest_version(http, BENCH_SET)
        _, shown = http.json("GET", f"/v1/kernel-sets/{BENCH_SET}/versions/{version}")
    finally:
        http.close()
    return {"post_s": posted, "visible_s": visible, "ended_s": max(watch.ended_s.values()), "jobs": watch.summary(),
            "report_attached": shown.get("report") is not None, "artifacts": shown.get("artifacts", [])}


def plans_during_build(port: int, bodies: list[bytes], timeout: float) -> dict[str, Any]:
    """A baseline of ``len(bodies)`` HTTP plans, then a build POST and HTTP plans on one connection until every
    job it started has ended (polled on a second connection every 0.25 s); latencies grouped by what ran."""
    http, poll = Http(port), Http(port)
    try:
        for body in bodies[:WARMUP]:
            http.call("POST", PLAN_PATH, body)
        base = []
        for body in bodies:
            t0 = time.perf_counter()
            http.call("POST", PLAN_PATH, body)
            base.append(time.perf_counter() - t0)
        before = job_ids(poll)
        start = last_poll = time.perf_counter()
        watch = JobWatch(poll, submit_build(poll, BENCH_SET), before, start)
        stage = "queued"
        during: list[float] = []
        by_stage: dict[str, list[float]] = {}
        i = 0
        while True:
            body = bodies[i % len(bodies)]
            i += 1
            t0 = time.perf_counter()
            status, data = http.call("POST", PLAN_PATH, body)
            dt = time.perf_counter() - t0
            if status != 200:
                raise RuntimeError(f"HTTP plan during the build: {status} {data[:200]!r}")
            during.append(dt)
            by_stage.setdefault(stage, []).append(dt)
            if t0 - last_poll >= 0.25:
                last_poll = t0
                watch.poll()
                stage = watch.stage
                if watch.done:
                    break
                if t0 - start > timeout:
                    raise RuntimeError(f"the jobs did not end within {timeout:.0f} s: {watch.jobs}")
        seconds = time.perf_counter() - start
    finally:
        http.close()
        poll.close()
    return {"build_s": seconds, "baseline": ms_stats(base), "during": ms_stats(during),
            "by_stage": {k: ms_stats(v) for k, v in by_stage.items()}, "jobs": watch.summary()}


# ---------------------------------------------------------------------------------------- where the time goes
def handler_pieces(local: InProcess, bodies: list[bytes]) -> dict[str, dict[str, float]]:
    """``Plans.plan``'s steps, each timed on its own (the use case's own functions, called in its order)."""
    from service.core.errors import parse
    from service.core.wire import class_label, plan_document, ref_of, wire_plan_request
    from service.schemas import PlanRequestIn

    svc = local.service
    cols: dict[str, list[float]] = {k: [] for k in ("resolve (version row)", "parse (PlanRequestIn JSON)",
                                                    "kernel set + planner lookup", "wire_plan_request",
                                                    "Planner.plan", "velocities + accelerations",
                                                    "plan_document (orjson)", "Plans.plan (whole)")}
    names = list(cols)
    clock = time.perf_counter
    for body in bodies[:WARMUP]:
        svc.plans.plan(DEFAULT_SET, "latest", body)
    for body in bodies:
        t = [clock()]
        row = svc.kernel_sets.resolve(DEFAULT_SET, "latest")
        t.append(clock())
        req = parse(PlanRequestIn, body)
        t.append(clock())
        ks = svc.kernel_sets.kernel_set_of(row)
        label = class_label(ks, req.label)
        planner = svc.kernel_sets.models.planner(ks, label)
        t.append(clock())
        preq = wire_plan_request(req, ks)
        t.append(clock())
        result = planner.plan(preq)
        t.append(clock())
        _ = result.velocities, result.accelerations
        t.append(clock())
        plan_document(result, label, ref_of(row))
        t.append(clock())
        for k in range(len(t) - 1):
            cols[names[k]].append(t[k + 1] - t[k])
        start = clock()
        svc.plans.plan(DEFAULT_SET, "latest", body)
        cols[names[-1]].append(clock() - start)
    return {k: {**ms_stats(v), "mean_ms": float(np.mean(v) * 1e3)} for k, v in cols.items()}


def profile_calls(local: InProcess, bodies: list[bytes], top: int = 18) -> dict[str, str]:
    """cProfile's top functions (internal time) of Plans.plan and of the ASGI call over the same requests."""
    out = {}
    svc = local.service
    prof = cProfile.Profile()
    prof.enable()
    for body in bodies:
        svc.plans.plan(DEFAULT_SET, "latest", body)
    prof.disable()
    out["Plans.plan"] = _stats_text(prof, top)

    async def asgi_loop() -> cProfile.Profile:
        async with local.app.router.lifespan_context(local.app):
            for body in bodies[:WARMUP]:
                await local.asgi("POST", PLAN_PATH, body)
            p = cProfile.Profile()
            p.enable()
            for body in bodies:
                await local.asgi("POST", PLAN_PATH, body)
            p.disable()
            return p

    out["ASGI plan"] = _stats_text(run_async(asgi_loop), top)
    return out


def _stats_text(prof: cProfile.Profile, top: int) -> str:
    s = io.StringIO()
    pstats.Stats(prof, stream=s).strip_dirs().sort_stats("tottime").print_stats(top)
    lines = s.getvalue().splitlines()
    start = next((i for i, line in enumerate(lines) if "ncalls" in line), 0)
    return "\n".join(lines[start:]).rstrip()


# ---------------------------------------------------------------------------------------- report
def print_report(r: dict[str, Any]) -> None:
    lat = r["latency"]
    n = lat["http_plan"]["n"]
    print(f"fpca serve on 127.0.0.1 (HTTP :{r['port']}, Zenoh {r['endpoint']}); kernel set "
          f"{r['kernel_set']}; class {LABEL!r}: {r['weights']} weights; {n} thesis-task requests "
          f"(n_frames {r['n_frames']}, via at n//2, zero velocities, 30 fps, objective map)")
    first = "; ".join(f"{kind} " + ", ".join(f"{k} {v:.2f} s" for k, v in stages.items())
                      for kind, stages in r["startup"]["jobs"].items())
    print(f"first start (fresh store, cold workers): default kernel set listed {r['startup']['default_visible_s']:.1f}"
          f" s after start, its jobs ended {r['startup']['default_ended_s']:.1f} s after start"
          + (f" (stages: {first})" if first else ""))
    print(f"HTTP and in-process trajectories differ by at most {r['max_trajectory_difference']:.1e} rad "
          f"(every 50th request compared)")
    print("\n1-2. Plan latency, interleaved request by request (ms)")
    print(f"  {'path':52s} {'median':>8s} {'p99':>8s} {'max':>8s}  target")
    rows = [("HTTP POST .../plan (http.client keep-alive)", "http_plan", "http_median_ms"),
            ("HTTP floor: GET /v1/health, same connection", "http_health", None),
            ("Zenoh get fpca/v1/plan/... (client session, querier)", "zenoh_plan", "zenoh_median_ms"),
            ("Zenoh floor: get fpca/v1/ping", "zenoh_ping", None),
            ("in-process Planner(ks['normal']).plan", "planner", None),
            ("in-process Plans.plan (whole handler)", "service_plan", None),
            ("in-process ASGI app, POST .../plan (no socket)", "asgi_plan", None),
            ("in-process ASGI app, GET /v1/health (no socket)", "asgi_health", None)]
    for title, key, target in rows:
        s = lat[key]
        t = verdict(s["median_ms"], TARGETS[target]) if target else ""
        print(f"  {title:52s} {s['median_ms']:8.3f} {s['p99_ms']:8.3f} {s['max_ms']:8.2f}  {t}")
    o = r["overhead"]
    print(f"  overhead = transport median - floor median - planner median: HTTP {o['http_ms']:.3f} ms, "
          f"Zenoh {o['zenoh_ms']:.3f} ms; transport / planner: HTTP {o['http_ratio']:.1f}x, "
          f"Zenoh {o['zenoh_ratio']:.1f}x")
    print(f"  plan / (floor + planner): HTTP {o['http_vs_floor']:.2f}x ({verdict(o['http_vs_floor'], FLOOR_RATIO)}), "
          f"Zenoh {o['zenoh_vs_floor']:.2f}x ({verdict(o['zenoh_vs_floor'], FLOOR_RATIO)})")
    print("\n3. Throughput, concurrent client processes (each its own connection), requests shared among them")
    print(f"  {'transport':9s} {'clients':>7s} {'plans/s':>9s} {'vs 1 client':>11s} {'median ms':>10s} "
          f"{'p99 ms':>8s}")
    for t in r["throughput"]:
        one = next(x for x in r["throughput"] if x["transport"] == t["transport"] and x["clients"] == 1)
        print(f"  {t['transport']:9s} {t['clients']:7d} {t['plans_per_s']:9.0f} "
              f"{t['plans_per_s'] / one['plans_per_s']:10.2f}x {t['median_ms']:10.3f} {t['p99_ms']:8.2f}")
    if "during_build" in r:
        b = r["build"]
        print(f"\n4. + 5. Build POST /v1/kernel-sets/{BENCH_SET}/builds of the 371 raises ({DATASET})")
        print(f"  quiet (nothing else sent): POST answered in {b['post_s'] * 1e3:.0f} ms; version listed "
              f"{b['visible_s']:.2f} s after the POST ({verdict(b['visible_s'], TARGETS['visible_s'])} s); every job "
              f"it started ended {b['ended_s']:.2f} s after the POST (report attached: {b['report_attached']}, "
              f"artifacts: {', '.join(b['artifacts']) or '-'})")
        for role, j in b["jobs"].items():
            stages = ", ".join(f"{k} {v:.2f} s" for k, v in j["stages"].items()) or "-"
            ended = f"{j['ended_s']:.2f} s" if j["ended_s"] is not None else "?"
            print(f"    {role} job {j['id']}: {j['state']}, ended {ended} after the POST; stages: {stages}")
        build = b["jobs"].get("build", {}).get("stages", {})
        known = build.get("reading", 0.0) + build.get("kernels", 0.0)
        print(f"    version listed - (reading + kernels) = {b['visible_s'] - known:.2f} s (queue, worker hand-off, "
              f"storing the version)")
        d = r["during_build"]
        print(f"  HTTP plans while a build runs ({d['during']['n']} plans over {d['build_s']:.1f} s, until every job "
              f"it started ended) vs the same loop just before it (ms)")
        print(f"    {'':34s} {'median':>8s} {'p99':>8s} {'max':>8s}")
        print(f"    {'without a build':34s} {d['baseline']['median_ms']:8.3f} {d['baseline']['p99_ms']:8.3f} "
              f"{d['baseline']['max_ms']:8.2f}")
        print(f"    {'during the build':34s} {d['during']['median_ms']:8.3f} {d['during']['p99_ms']:8.3f} "
              f"{d['during']['max_ms']:8.2f}  p99 {verdict(d['during']['p99_ms'], TARGETS['build_p99_ms'])} ms; "
              f"p99 during / without {d['during']['p99_ms'] / d['baseline']['p99_ms']:.1f}x")
        for stage, s in d["by_stage"].items():
            print(f"      {stage:32s} {s['median_ms']:8.3f} {s['p99_ms']:8.3f} {s['max_ms']:8.2f}  ({s['n']} plans)")
    print("\nWhere Plans.plan's time goes (each step timed on its own, same requests; ms)")
    print(f"  {'step':36s} {'median':>8s} {'mean':>8s} {'p99':>8s}")
    for k, s in r["handler_pieces"].items():
        print(f"  {k:36s} {s['median_ms']:8.3f} {s['mean_ms']:8.3f} {s['p99_ms']:8.3f}")
    h = r["breakdown"]
    print("\nPlan latency decomposed (medians of per-request differences of the interleaved columns; ms)")
    for k, v in h.items():
        print(f"  {k:60s} {v:8.3f}")
    if r.get("profile"):
        for name, text in r["profile"].items():
            print(f"\ncProfile of {name} over {n} requests (top internal time)\n{text}")


def breakdown(columns: dict[str, list[float]]) -> dict[str, float]:
    """Medians of per-request differences (the columns were measured interleaved, request by request), ms."""
    c = {k: np.asarray(v) * 1e3 for k, v in columns.items()}

    def med(x: np.ndarray) -> float:
        return float(np.median(x))

    return {
        "HTTP plan (measured)": med(c["http_plan"]),
        "  Planner.plan": med(c["planner"]),
        "  rest of Plans.plan (store row, parse, wire, JSON)": med(c["service_plan"] - c["planner"]),
        "  FastAPI + middleware (ASGI plan - Plans.plan)": med(c["asgi_plan"] - c["service_plan"]),
        "  socket + uvicorn/httptools + http.client (HTTP - ASGI plan)": med(c["http_plan"] - c["asgi_plan"]),
        "  the same for health (HTTP health - ASGI health)": med(c["http_health"] - c["asgi_health"]),
        "Zenoh plan (measured)": med(c["zenoh_plan"]),
        "  Plans.plan": med(c["service_plan"]),
        "  transport (Zenoh plan - Plans.plan)": med(c["zenoh_plan"] - c["service_plan"]),
        "  the empty round trip (ping)": med(c["zenoh_ping"]),
    }


# ---------------------------------------------------------------------------------------- main
def main(argv: list[str] | None = None) -> int:
    p = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    p.add_argument("--requests", type=int, default=1000, help="requests per case (default 1000)")
    p.add_argument("--n-frames", type=int, nargs="+", default=[60, 75, 90])
    p.add_argument("--clients", type=int, nargs="+", default=[1, 2, 4])
    p.add_argument("--seed", type=int, default=0)
    p.add_argument("--data", default=os.environ.get("FPCA_DATA"), help="recordings root (default $FPCA_DATA)")
    p.add_argument("--home", help="use (and keep) this store instead of a fresh temporary one")
    p.add_argument("--no-build", action="store_true", help="skip cases 4 and 5 (the build jobs)")
    p.add_argument("--timeout", type=float, default=1800.0, help="seconds to wait for a build (default 1800)")
    p.add_argument("--profile", action="store_true", help="also cProfile Plans.plan and the ASGI call")
    p.add_argument("--json", action="store_true", help="print the results as JSON")
    args = p.parse_args(argv)
    if not args.data:
        p.error("give --data or set FPCA_DATA (the recordings root with bandai-namco-2)")
    from threadpoolctl import threadpool_limits

    import fpca.datasets.bandai  # noqa: F401 - load numpy, scipy and numba's BLAS/OpenMP before limiting them
    import fpca.planning  # noqa: F401
    import service.api  # noqa: F401

    threadpool_limits(1)  # limits only the libraries already loaded
    tmp = Path(tempfile.mkdtemp(prefix="fpca-bench-service-"))
    home = Path(args.home) if args.home else tmp / "home"
    home.mkdir(parents=True, exist_ok=True)

    def say(*a: object) -> None:
        print(*a, file=sys.stderr, flush=True)

    result: dict[str, Any] = {"requests": args.requests, "n_frames": sorted(args.n_frames), "targets": TARGETS}
    try:
        docs = thesis_requests(args.data, args.requests, args.n_frames, args.seed)
        bodies = [json.dumps(d).encode() for d in docs]
        with running_server(home, args.data) as server:
            started = server.started_at  # when the process started (it is ready now)
            result["port"], result["endpoint"] = server.port, server.zenoh_endpoint
            say(f"service up on :{server.port}; waiting for the default kernel set (a build on first start)")
            wait_for(lambda: http_ok(server.port, f"/v1/kernel-sets/{DEFAULT_SET}/versions/latest"), args.timeout,
                     "the default kernel set", server, interval=0.1)
            visible = time.perf_counter() - started
            wait_for(lambda: active_jobs(server.port) == 0, args.timeout, "the default build job to end", server, 0.5)
            result["startup"] = {"default_visible_s": visible, "default_ended_s": time.perf_counter() - started,
                                 "jobs": {}}
            say(f"default kernel set visible after {visible:.1f} s; its jobs ended after "
                f"{result['startup']['default_ended_s']:.1f} s")
            http = Http(server.port)
            status, listed = http.json("GET", "/v1/jobs?limit=100")
            if status == 200:
                result["startup"]["jobs"] = {j["kind"]: j["stages"] for j in reversed(listed["jobs"])
                                             if j["name"] == DEFAULT_SET}
            status, ks_bytes = http.call("GET", f"/v1/kernel-sets/{DEFAULT_SET}/versions/latest/kernel-set.npz")
            _, meta = http.json("GET", f"/v1/kernel-sets/{DEFAULT_SET}/versions/latest")
            local = InProcess(ks_bytes, meta["provenance"], tmp / "local-home")
            ck = local.ks[LABEL]
            result["kernel_set"] = f"{meta['name']}@{meta['version']} ({meta['digest'][:12]})"
            result["weights"] = int(ck.n_postures * ck.n_harmonics)
            requests = [local.library_request(d) for d in docs]
            session = zenoh_session(server.zenoh_endpoint)
            zplan, zping = ZenohQuery(session, PLAN_KEY), ZenohQuery(session, PING_KEY)
            try:
                say(f"1-2. latency: {len(bodies)} requests x {len(LATENCY_COLUMNS)} paths")
                columns, worst = run_async(lambda: latency_case(http, zplan, zping, local, bodies, requests))
            finally:
                zplan.close()
                zping.close()
                session.close()
                http.close()
            lat = {k: ms_stats(v) for k, v in columns.items()}
            result["latency"] = lat
            result["max_trajectory_difference"] = worst
            med = {k: v["median_ms"] for k, v in lat.items()}
            result["overhead"] = {
                "http_ms": med["http_plan"] - med["http_health"] - med["planner"],
                "zenoh_ms": med["zenoh_plan"] - med["zenoh_ping"] - med["planner"],
                "http_ratio": med["http_plan"] / med["planner"], "zenoh_ratio": med["zenoh_plan"] / med["planner"],
                # the targets: a plan costs at most 1.3 x (the transport's floor + the planner)
                "http_vs_floor": med["http_plan"] / (med["http_health"] + med["planner"]),
                "zenoh_vs_floor": med["zenoh_plan"] / (med["zenoh_ping"] + med["planner"])}
            result["breakdown"] = breakdown(columns)
            say("3. throughput")
            result["throughput"] = [throughput_case(t, str(server.port) if t == "http" else server.zenoh_endpoint,
                                                    bodies, k)
                                    for t in ("http", "zenoh") for k in sorted(set(args.clients) | {1})]
            if not args.no_build:
                idle = lambda: active_jobs(server.port) == 0  # noqa: E731
                wait_for(idle, args.timeout, "no job running", server, 0.5)
                say("5. a quiet build job")
                result["build"] = quiet_build(server.port, args.timeout)
                say(f"   version visible after {result['build']['visible_s']:.2f} s, its jobs ended after "
                    f"{result['build']['ended_s']:.1f} s")
                wait_for(idle, args.timeout, "no job running", server, 0.5)
                say("4. plans during a build job")
                result["during_build"] = plans_during_build(server.port, bodies, args.timeout)
        say("where the handler's time goes")
        result["handler_pieces"] = handler_pieces(local, bodies)
        if args.profile:
            result["profile"] = profile_calls(local, bodies)
        local.store.close()
    finally:
        shutil.rmtree(tmp, ignore_errors=True)
    if args.json:
        print(json.dumps(result, indent=1))
    else:
        print_report(result)
    return 0


if __name__ == "__main__":
    sys.exit(main())
