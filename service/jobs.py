"""Build jobs: kernel-set builds run in a worker process, never on the server's threads.

Reading a few hundred recordings and the analysis are CPU-bound (seconds): in the server they would hold the
GIL while plans are served. A :class:`JobManager` keeps one warm worker process (spawned, not forked: the
server has live threads and sockets) per kind of job and feeds it one job at a time; the worker reports stage
and progress over a pipe.

Two kinds of job, each with its own worker so that a build never waits behind a report: a ``build`` reads the
dataset and learns the kernel set, and ends when the server has stored it as the new version; it then queues a
``report`` job (the pooled analysis: variance tables, recognition, outliers, and its Rerun recording) that
attaches to that version when done. States: queued -> running -> succeeded | failed | cancelled; jobs a
stopped service left queued or running read ``interrupted`` after the restart. Cancelling a running job kills
its worker (a fresh one is started).
The worker dies with the server (``PR_SET_PDEATHSIG``), and nothing it did becomes visible unless the server
committed it: a version is one transaction after its blob is fsynced and renamed.
"""

from __future__ import annotations

import ctypes
import hashlib
import logging
import multiprocessing as mp
import os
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

# 4 progress updates a second: each is a store write and an event, and 10 a second raised plan p99 during
# builds (bench_load)
PROGRESS_INTERVAL_S = 0.25
ACTIVE = ("queued", "running")
log = logging.getLogger(__name__)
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
    os.nice(10)  # on 2 cores, plans (the server) get the CPU first
    from threadpoolctl import threadpool_limits

    import fpca.kernel_build  # noqa: F401 - warm: the first build should not pay the imports

    # after the imports: a limit set before numpy and scipy load their BLAS limits nothing (measured: builds
    # 5.9-15.5 s with 2 OpenBLAS + 2 OpenMP threads vs 1.8-2.3 s with one)
    threadpool_limits(1)

    while True:
        try:
            message = conn.recv()
        except (EOFError, OSError):
            return
        kind, job_id, spec = message
        try:
            (run_build if kind == "build" else run_report)(job_id, spec, conn.send)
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


def _progress_sender(job_id: str, send: Send) -> tuple[Callable[..., None], Callable[[str], None], dict[str, float]]:
    """(progress(stage, fraction, force=False), lap(stage), stages): throttled progress and stage times."""
    stages: dict[str, float] = {}
    clock = [time.perf_counter()]
    last = [0.0]

    def progress(stage: str, fraction: float, force: bool = False) -> None:
        now = time.perf_counter()
        if force or now - last[0] >= PROGRESS_INTERVAL_S:
            last[0] = now
            send(("progress", job_id, stage, round(fraction, 4), dict(stages)))

    def lap(stage: str) -> None:
        now = time.perf_counter()
        stages[stage] = round(now - clock[0], 4)
        clock[0] = now

    return progress, lap, stages


def _read_dataset(spec: dict[str, Any], options: BuildOptions,
                  progress: Callable[..., None], share: float) -> tuple[Any, str]:
    """(MotionSet, dataset digest) of an uploaded or server-side dataset, telling progress per file."""
    from service.datasets import load_server_side, load_uploaded
    from service.settings import Settings
    from service.store import files_digest

    def reading(items: Iterable[Any]) -> Iterable[Any]:
        items = list(items)
        for i, item in enumerate(items):
            progress("reading", share * i / max(1, len(items)))
            yield item

    progress("reading", 0.0, force=True)
    if spec.get("ingest") is not None:  # an ingest dataset: its complete trials, read by the server
        from service.ingest.recorder import ingest_motion_set

        return ingest_motion_set(spec["ingest"], options.styles), spec["ingest"]["digest"]
    if spec.get("files") is not None:
        files = spec["files"]
        paths = {f["sha256"]: Path(f["path"]) for f in files}
        ms = load_uploaded(files, lambda sha: paths[sha], options.styles, reading, _arm(options))
        return ms, files_digest((f["name"], f["sha256"]) for f in files)
    settings = Settings(data=spec.get("data_root"), host="127.0.0.1", token=None)
    ms = load_server_side(spec["dataset"], settings, options.styles, options.motion, reading, _arm(options))
    return ms, _files_digest(Path(t.source) for t in ms)


def _arm(options: BuildOptions) -> Any:
    """Which arm of BVH recordings the build reads (``ArmSelection``; None for the default right arm)."""
    from fpca.io.arm import ArmSelection

    return None if options.arm is None and options.side == "right" else ArmSelection(options.arm, options.side)


def run_build(job_id: str, spec: dict[str, Any], send: Send) -> None:
    """Read the dataset and learn the kernel set; the server stores it as the new version."""
    import fpca
    from fpca.kernel_build import BuildConfig, build_kernel_set

    options = BuildOptions.model_validate(spec["options"])
    progress, lap, stages = _progress_sender(job_id, send)
    ms, dataset_digest = _read_dataset(spec, options, progress, 0.6)
    lap("reading")
    config = BuildConfig(n_harmonics=options.n_harmonics, n_basis=options.n_basis, phase=options.phase)
    kernel_set = build_kernel_set(ms, config, lambda stage, f: progress(stage, 0.6 + 0.35 * f))
    lap("kernels")
    provenance = {"dataset": spec["dataset"], "dataset_digest": dataset_digest, "options": options.model_dump(),
                  "package_version": fpca.__version__, "n_trials": len(ms), "classes": list(ms.classes),
                  "analysis": {"kernels": "per class, every principal posture, the class's median length, "
                                          "harmonics capped by the class's trial count", **config.__dict__},
                  "built_at": time.strftime("%Y-%m-%dT%H:%M:%SZ", time.gmtime()), "stage_times_s": dict(stages)}
    send(("kernels", job_id, kernel_set.to_bytes(), kernel_set.digest, kernel_set.summary(), provenance,
          dict(stages)))
    send(("done", job_id, dict(stages)))


def run_report(job_id: str, spec: dict[str, Any], send: Send) -> None:
    """The analysis report (variance tables, recognition, outliers) and its Rerun recording of a version."""
    from fpca.analysis import AnalysisConfig, analyze, preprocess
    from service.recording import analysis_recording_bytes

    options = BuildOptions.model_validate(spec["options"])
    progress, lap, stages = _progress_sender(job_id, send)
    ms, _ = _read_dataset(spec, options, progress, 0.1)
    lap("reading")
    progress("analysis", 0.1, force=True)
    config = AnalysisConfig(n_harmonics=10, seed=options.seed)
    report = analyze(ms, config)
    lap("analysis")
    send(("report", job_id, report.to_dict(), dict(stages)))
    progress("recording", 0.9, force=True)
    recording = analysis_recording_bytes(report, preprocess(ms, config), raw=ms)
    lap("recording")
    send(("recording", job_id, recording, dict(stages)))
    send(("done", job_id, dict(stages)))


# ------------------------------------------------------------------------------------------ the manager


class _Lane:
    """One worker process and its queue: builds and reports each have one, so a build never waits for a
    report. The reader thread turns the worker's messages into ``handle(message)`` calls."""

    def __init__(self, name: str, ctx: Any, handle: Callable[[tuple[Any, ...]], None],
                 lost: Callable[[str], None]) -> None:
        self.name, self._ctx, self._handle, self._lost = name, ctx, handle, lost
        self.queue: deque[str] = deque()
        self.running: str | None = None
        self.process: Any = None
        self.conn: Connection | None = None
        self.closed = False

    def spawn(self) -> None:
        parent, child = self._ctx.Pipe(duplex=True)
        process = self._ctx.Process(target=worker_main, args=(child,), name=f"fpca-{self.name}-worker", daemon=True)
        process.start()
        child.close()
        self.process, self.conn = process, parent
        threading.Thread(target=self._pump, args=(parent, process), name=f"fpca-{self.name}", daemon=True).start()

    def _pump(self, conn: Connection, process: Any) -> None:
        while True:
            try:
                message = conn.recv()
            except (EOFError, OSError):
                break
            self._handle(message)
        if self.closed or self.process is not process:
            return
        lost, self.running = self.running, None
        if lost is not None:
            self._lost(lost)
        self.spawn()

    def kill(self) -> None:
        """Stop the worker (a cancelled job); the reader thread starts a fresh one."""
        if self.process is not None:
            self.process.kill()

    def close(self) -> None:
        self.closed = True
        if self.conn is not None:
            self.conn.close()
        if self.process is not None:
            self.process.kill()
            self.process.join(5)


class JobManager:
    """Queues builds and reports, runs them in their workers, and turns the workers' messages into store
    writes and events. A build job ends once its version is stored; its report is a job of its own."""

    def __init__(self, service: Any) -> None:
        self.service = service
        self.store = service.store
        ctx = mp.get_context("spawn")
        self._lock = threading.RLock()
        self._lanes = {kind: _Lane(kind, ctx, self._on_message, self._on_lost) for kind in ("build", "report")}
        self._specs: dict[str, dict[str, Any]] = {}
        service.jobs = self

    # ------------------------------------------------------------------ lifecycle
    def start(self) -> int:
        """Mark what a previous process left running as interrupted; start the workers. Returns that count."""
        interrupted = int(self.store.interrupt_active_jobs())
        for lane in self._lanes.values():
            lane.spawn()
        return interrupted

    def close(self) -> None:
        with self._lock:
            for lane in self._lanes.values():
                lane.closed = True
                for job_id in list(lane.queue):
                    self._finish(job_id, "interrupted", error={"code": "interrupted",
                                                              "message": "the service stopped before this job ran"})
                lane.queue.clear()
        for lane in self._lanes.values():
            lane.close()

    # ------------------------------------------------------------------ submit / cancel
    def submit(self, name: str, request: BuildRequestIn, spec: dict[str, Any]) -> JobOut:
        """Queue a build of ``name`` from the dataset ``spec`` describes."""
        return self._submit("build", name, request.model_dump(),
                            {**spec, "name": name, "options": request.options.model_dump(), "dataset": request.dataset})

    def _submit(self, kind: str, name: str, request: dict[str, Any], spec: dict[str, Any]) -> JobOut:
        from service.handlers import job_out

        job = self.store.create_job(kind, name, request)
        with self._lock:
            self._specs[job["id"]] = spec
            self._lanes[kind].queue.append(job["id"])
        self._publish(job["id"])
        self._next(kind)
        return job_out(job)

    def cancel(self, job_id: str) -> JobOut:
        from service.handlers import ServiceError, job_out

        with self._lock:
            job = self.store.job(job_id)
            if job is None:
                raise ServiceError(404, "not_found", f"no job {job_id!r}", field="job")
            if job["state"] not in ACTIVE:
                raise ServiceError(409, "conflict", f"job {job_id} already ended ({job['state']})", field="job")
            lane = self._lanes[job["kind"]]
            if job_id in lane.queue:
                lane.queue.remove(job_id)
            elif lane.running == job_id:
                lane.running = None
                lane.kill()
            self._finish(job_id, "cancelled", error={"code": "cancelled", "message": "cancelled on request"})
            found = self.store.job(job_id)
        self._next(job["kind"])
        return job_out(found)

    def _next(self, kind: str) -> None:
        lane = self._lanes[kind]
        with self._lock:
            if lane.closed or lane.running is not None or not lane.queue or lane.conn is None:
                return
            job_id = lane.queue.popleft()
            try:
                self.store.update_job(job_id, state="running", stage="starting", progress=0.0)
            except Exception:  # noqa: BLE001 - not started: first in the queue again, tried at the next submit/end
                log.exception("job %s could not be started: the store refused the write", job_id)
                lane.queue.appendleft(job_id)
                return
            lane.running = job_id
            spec, conn = self._specs[job_id], lane.conn
        self._publish(job_id)
        conn.send((kind, job_id, spec))

    # ------------------------------------------------------------------ worker messages
    def _lane_of(self, job_id: str) -> _Lane | None:
        return next((lane for lane in self._lanes.values() if lane.running == job_id), None)

    def _on_message(self, message: tuple[Any, ...]) -> None:
        job_id = message[1]
        if self._lane_of(job_id) is None:
            return  # a cancelled job's late messages
        try:
            self._handle(message)
        except Exception as exc:  # noqa: BLE001 - a failed write fails the job, not the reader
            self._fail(job_id, {"code": "internal", "message": f"storing the result failed: {exc}"})

    def _on_lost(self, job_id: str) -> None:
        self._fail(job_id, {"code": "internal", "message": "the worker died (out of memory or killed)"})

    def _handle(self, message: tuple[Any, ...]) -> None:
        kind, job_id = message[0], message[1]
        if kind == "progress":
            _, _, stage, fraction, stages = message
            self.store.update_job(job_id, stage=stage, progress=fraction, stages=stages)
            self._publish(job_id)
        elif kind == "kernels":
            self._store_version(job_id, *message[2:])
        elif kind in ("report", "recording"):
            spec = self._specs[job_id]
            if kind == "report":
                self.store.attach(spec["name"], spec["version"], "report", content=message[2])
            else:
                sha = self.store.put_blob(message[2], "recording")
                self.store.attach(spec["name"], spec["version"], "analysis.rrd", blob=sha)
            self.store.update_job(job_id, stages=message[3])
        elif kind == "done":
            self.store.update_job(job_id, stages=message[2])
            self._finish(job_id, "succeeded")
            self._release(job_id)
        elif kind == "failed":
            self._fail(job_id, message[2])

    def _store_version(self, job_id: str, data: bytes, digest: str, summary: dict[str, Any],
                       provenance: dict[str, Any], stages: dict[str, float]) -> None:
        spec = self._specs[job_id]
        row = self.service.store_version(spec["name"], data, digest, summary, provenance)
        ref = {"name": row.name, "version": row.version, "digest": row.digest}
        self.store.update_job(job_id, stage="stored", progress=0.99, stages=stages, result=ref)
        self._publish(job_id)
        if spec["options"].get("report", True):
            report = self._submit("report", row.name, {"kernel_set": f"{row.name}@{row.version}"},
                                  {**spec, "version": row.version})
            self.store.update_job(report.id, result=ref)

    def _release(self, job_id: str) -> None:
        lane = self._lane_of(job_id)
        if lane is not None:
            with self._lock:
                lane.running = None
            self._next(lane.name)

    def _fail(self, job_id: str, error: dict[str, Any]) -> None:
        """Record the failure and free the lane; a store that cannot take the write (a full disk) must not stall
        the lane: the next job still runs, and a restart reads this one ``interrupted``."""
        try:
            self._finish(job_id, "failed", error=error)
        except Exception:  # noqa: BLE001 - logged; the lane goes on
            log.exception("job %s failed and the store could not record it", job_id)
            self._specs.pop(job_id, None)
        finally:
            self._release(job_id)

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
