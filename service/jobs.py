"""Build jobs: kernel-set builds run in a worker process, never on the server's threads.

Reading a few hundred recordings and the analysis are CPU-bound (seconds): in the server they would hold the
GIL while plans are served. A :class:`JobManager` keeps one warm worker process (spawned, not forked: the
server has live threads and sockets) and feeds it one build at a time; the worker reports stage and progress
over a pipe, and sends the kernel set as soon as it is learned, so the version becomes visible (plannable)
before the slower report and recording, which attach to it afterwards.

States: queued -> running -> succeeded | failed | cancelled; jobs a stopped service left queued or running
read ``interrupted`` after the restart. Cancelling a running job kills the worker (a fresh one is started).
The worker dies with the server (``PR_SET_PDEATHSIG``), and nothing it did becomes visible unless the server
committed it: a version is one transaction after its blob is fsynced and renamed.
"""

from __future__ import annotations

import ctypes
import hashlib
import multiprocessing as mp
import signal
import threading
import time
import traceback
from collections import deque
from collections.abc import Callable, Iterable
from multiprocessing.connection import Connection
from pathlib import Path
from typing import Any

from service.schemas import BuildOptions, BuildRequestIn, JobOut

PROGRESS_INTERVAL_S = 0.1
Send = Callable[[tuple[Any, ...]], None]


# ------------------------------------------------------------------------------------------ the worker process


def _die_with_parent() -> None:
    try:
        libc = ctypes.CDLL("libc.so.6", use_errno=True)
        libc.prctl(1, signal.SIGKILL)  # PR_SET_PDEATHSIG
    except OSError:  # pragma: no cover - not Linux: the broken pipe ends the worker instead
        pass


def worker_main(conn: Connection) -> None:
    """The worker's loop: one build at a time, until the pipe closes."""
    _die_with_parent()
    from threadpoolctl import threadpool_limits

    threadpool_limits(1)
    import fpca.kernel_build  # noqa: F401 - warm: the first build should not pay the imports

    while True:
        try:
            message = conn.recv()
        except (EOFError, OSError):
            return
        if message[0] == "build":
            _, job_id, spec = message
            try:
                run_build(job_id, spec, conn.send)
            except BrokenPipeError:
                return
            except Exception as exc:  # noqa: BLE001 - reported to the job, never lost
                conn.send(("failed", job_id, _error_body(exc)))


def _error_body(exc: BaseException) -> dict[str, Any]:
    from fpca.errors import FpcaError

    if isinstance(exc, FpcaError):
        return {"code": "invalid_request", "message": str(exc), "field": getattr(exc, "field", None) or "dataset"}
    from service.datasets import DatasetError

    if isinstance(exc, DatasetError):
        return {"code": exc.code, "message": str(exc), "field": exc.field}
    return {"code": "internal", "message": f"the build failed unexpectedly: {type(exc).__name__}: {exc} "
                                           f"({traceback.format_exc(limit=3).splitlines()[-2].strip()})"}


def _files_digest(paths: Iterable[Path]) -> str:
    from service.store import files_digest

    return files_digest((p.name, hashlib.sha256(p.read_bytes()).hexdigest()) for p in paths)


def run_build(job_id: str, spec: dict[str, Any], send: Send) -> None:
    """Read the dataset, learn the kernel set (sent at once), then the report and its recording."""
    import fpca
    from fpca.analysis import AnalysisConfig, analyze, preprocess
    from fpca.kernel_build import BuildConfig, build_kernel_set
    from service.datasets import load_server_side, load_uploaded
    from service.settings import Settings

    options = BuildOptions.model_validate(spec["options"])
    stages: dict[str, float] = {}
    clock = [time.perf_counter()]
    last = [0.0]

    def progress(stage: str, fraction: float, force: bool = False) -> None:
        now = time.perf_counter()
        if force or now - last[0] >= PROGRESS_INTERVAL_S:
            last[0] = now
            send(("progress", job_id, stage, round(fraction, 4), stages))

    def lap(stage: str) -> None:
        now = time.perf_counter()
        stages[stage] = round(now - clock[0], 4)
        clock[0] = now

    def reading(items: Iterable[Any]) -> Iterable[Any]:
        items = list(items)
        for i, item in enumerate(items):
            progress("reading", 0.45 * i / max(1, len(items)))
            yield item

    progress("reading", 0.0, force=True)
    if spec.get("files") is not None:
        files = spec["files"]
        ms = load_uploaded(files, lambda sha: Path(next(f["path"] for f in files if f["sha256"] == sha)),
                           options.styles, reading)
        from service.store import files_digest

        dataset_digest = files_digest((f["name"], f["sha256"]) for f in files)
    else:
        settings = Settings(data=spec.get("data_root"), host="127.0.0.1", token=None)
        ms = load_server_side(spec["dataset"], settings, options.styles, options.motion, reading)
        dataset_digest = _files_digest(Path(t.source) for t in ms)
    lap("reading")
    config = BuildConfig(n_harmonics=options.n_harmonics, n_basis=options.n_basis)
    provenance = {"dataset": spec["dataset"], "dataset_digest": dataset_digest, "options": options.model_dump(),
                  "package_version": fpca.__version__, "n_trials": len(ms), "classes": list(ms.classes),
                  "analysis": {"kernels": "per class, every principal posture, the class's median length, "
                                          "harmonics capped by the class's trial count", **config.__dict__}}
    kernel_set = build_kernel_set(ms, config, lambda stage, f: progress(stage, 0.45 + 0.3 * f))
    lap("kernels")
    provenance["built_at"] = time.strftime("%Y-%m-%dT%H:%M:%SZ", time.gmtime())
    provenance["stage_times_s"] = dict(stages)
    send(("kernels", job_id, kernel_set.to_bytes(), provenance, dict(stages)))
    if not options.report:
        send(("done", job_id, dict(stages)))
        return
    progress("report", 0.8, force=True)
    analysis_config = AnalysisConfig(n_harmonics=10, seed=options.seed)
    report = analyze(ms, analysis_config)
    lap("report")
    send(("report", job_id, report.to_dict(), dict(stages)))
    progress("recording", 0.95, force=True)
    from service.recording import analysis_recording_bytes

    recording = analysis_recording_bytes(report, preprocess(ms, analysis_config))
    lap("recording")
    send(("recording", job_id, recording, dict(stages)))
    send(("done", job_id, dict(stages)))


# ------------------------------------------------------------------------------------------ the manager


class JobManager:
    """Queues builds, runs them in the worker, and turns its messages into store writes and events."""

    def __init__(self, service: Any) -> None:
        self.service = service
        self.store = service.store
        self._ctx = mp.get_context("spawn")
        self._lock = threading.RLock()
        self._queue: deque[str] = deque()
        self._specs: dict[str, dict[str, Any]] = {}
        self._running: str | None = None
        self._process: Any = None
        self._conn: Connection | None = None
        self._reader: threading.Thread | None = None
        self._closed = False
        service.jobs = self

    # ------------------------------------------------------------------ lifecycle
    def start(self) -> int:
        """Mark what a previous process left running as interrupted; start the worker. Returns that count."""
        interrupted = int(self.store.interrupt_active_jobs())
        self._spawn()
        return interrupted

    def _spawn(self) -> None:
        parent, child = self._ctx.Pipe(duplex=True)
        process = self._ctx.Process(target=worker_main, args=(child,), name="fpca-build-worker", daemon=True)
        process.start()
        child.close()
        self._process, self._conn = process, parent
        self._reader = threading.Thread(target=self._pump, args=(parent, process), name="fpca-jobs", daemon=True)
        self._reader.start()

    def close(self) -> None:
        with self._lock:
            self._closed = True
            for job_id in list(self._queue):
                self._finish(job_id, "interrupted", error={"code": "interrupted",
                                                          "message": "the service stopped before this job ran"})
            self._queue.clear()
            process, conn = self._process, self._conn
            self._process = self._conn = None
        if conn is not None:
            conn.close()
        if process is not None:
            process.kill()
            process.join(5)

    # ------------------------------------------------------------------ submit / cancel
    def submit(self, name: str, request: BuildRequestIn, spec: dict[str, Any]) -> JobOut:
        from service.handlers import job_out

        job = self.store.create_job("build", name, request.model_dump())
        with self._lock:
            self._specs[job["id"]] = {**spec, "name": name, "options": request.options.model_dump(),
                                      "dataset": request.dataset}
            self._queue.append(job["id"])
        self._publish(job["id"])
        self._next()
        return job_out(job)

    def cancel(self, job_id: str) -> JobOut:
        from service.handlers import ServiceError, job_out

        with self._lock:
            job = self.store.job(job_id)
            if job is None:
                raise ServiceError(404, "not_found", f"no job {job_id!r}", field="job")
            if job["state"] not in ("queued", "running"):
                raise ServiceError(409, "conflict", f"job {job_id} already ended ({job['state']})", field="job")
            if job_id in self._queue:
                self._queue.remove(job_id)
            elif self._running == job_id:
                self._running = None
                if self._process is not None:
                    self._process.kill()  # the reader thread sees the pipe close and starts a new worker
            self._finish(job_id, "cancelled", error={"code": "cancelled", "message": "cancelled on request"})
            found = self.store.job(job_id)
        self._next()
        return job_out(found)

    def _next(self) -> None:
        with self._lock:
            if self._closed or self._running is not None or not self._queue or self._conn is None:
                return
            job_id = self._queue.popleft()
            self._running = job_id
            self.store.update_job(job_id, state="running", stage="starting", progress=0.0)
            spec = self._specs[job_id]
            conn = self._conn
        self._publish(job_id)
        conn.send(("build", job_id, spec))

    # ------------------------------------------------------------------ worker messages
    def _pump(self, conn: Connection, process: Any) -> None:
        while True:
            try:
                message = conn.recv()
            except (EOFError, OSError):
                break
            try:
                self._handle(message)
            except Exception as exc:  # noqa: BLE001 - a failed write fails the job, not the reader
                self._fail(message[1], {"code": "internal", "message": f"storing the build failed: {exc}"})
        with self._lock:
            if self._closed or self._process is not process:
                return
            lost = self._running
            self._running = None
        if lost is not None:
            self._fail(lost, {"code": "internal", "message": "the build worker died (out of memory or killed)"})
        with self._lock:
            if not self._closed:
                self._spawn()
        self._next()

    def _handle(self, message: tuple[Any, ...]) -> None:
        kind, job_id = message[0], message[1]
        if self._running != job_id:
            return  # a cancelled job's late messages
        if kind == "progress":
            _, _, stage, fraction, stages = message
            self.store.update_job(job_id, stage=stage, progress=fraction, stages=stages)
            self._publish(job_id)
        elif kind == "kernels":
            _, _, data, provenance, stages = message
            from fpca.kernel_set import KernelSet

            kernel_set = KernelSet.from_bytes(data, source=f"job {job_id}")
            name = self._specs[job_id]["name"]
            row = self.service.create_version(name, kernel_set, provenance)
            self.store.update_job(job_id, stage="stored", progress=0.8, stages=stages,
                                  result={"name": row.name, "version": row.version, "digest": row.digest})
            self._publish(job_id)
        elif kind in ("report", "recording"):
            job = self.store.job(job_id)
            result = job["result"] if job else None
            if result:
                if kind == "report":
                    self.store.attach(result["name"], result["version"], "report", content=message[2])
                else:
                    sha = self.store.put_blob(message[2], "recording")
                    self.store.attach(result["name"], result["version"], "analysis.rrd", blob=sha)
            self.store.update_job(job_id, stages=message[3])
        elif kind == "done":
            self.store.update_job(job_id, stages=message[2])
            self._finish(job_id, "succeeded")
            with self._lock:
                self._running = None
            self._next()
        elif kind == "failed":
            self._fail(job_id, message[2])

    def _fail(self, job_id: str, error: dict[str, Any]) -> None:
        self._finish(job_id, "failed", error=error)
        with self._lock:
            if self._running == job_id:
                self._running = None
        self._next()

    def _finish(self, job_id: str, state: str, error: dict[str, Any] | None = None) -> None:
        fields: dict[str, Any] = {"state": state}
        if state == "succeeded":
            fields.update(stage="done", progress=1.0)
        if error is not None:
            fields["error"] = {k: v for k, v in error.items() if v is not None}
        self.store.update_job(job_id, **fields)
        self._specs.pop(job_id, None)
        self._publish(job_id)

    def _publish(self, job_id: str) -> None:
        from service.handlers import job_out

        job = self.store.job(job_id)
        if job is not None:
            self.service.publish("job", job_out(job).model_dump(mode="json"))
