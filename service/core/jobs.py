"""Build jobs: queued and run one at a time per kind in a warm worker process (:mod:`service.build_worker`), their
messages turned into store writes and events.

Two kinds of job, each with its own worker so that a build never waits behind a report: a ``build`` reads the
dataset and learns the kernel set, and ends when the server has stored it as the new version; it then queues a
``report`` job (the pooled analysis: variance tables, recognition, outliers, and its Rerun recording) that
attaches to that version when done. States: queued -> running -> succeeded | failed | cancelled; jobs a
stopped service left queued or running read ``interrupted`` after the restart. Cancelling a running job kills
its worker; the next queued job goes to the fresh worker that replaces it.
Nothing a worker did becomes visible unless the server committed it: a version is one transaction after its
blob is fsynced and renamed.
"""

from __future__ import annotations

import logging
import multiprocessing as mp
import threading
from collections import deque
from collections.abc import Callable
from multiprocessing.connection import Connection
from multiprocessing.context import SpawnContext, SpawnProcess
from typing import Any

from service.build_worker import worker_main
from service.core.errors import ServiceError, conflict, not_found
from service.core.events import Events
from service.core.kernel_sets import KernelSets
from service.core.wire import job_out
from service.schemas import BuildRequestIn, JobOut
from service.store import Store

ACTIVE = ("queued", "running")
log = logging.getLogger(__name__)
Message = tuple[Any, ...]


class _Lane:
    """One worker process and its queue: builds and reports each have one, so a build never waits for a
    report. The reader thread turns the worker's messages into ``handle(message)`` calls."""

    def __init__(self, name: str, ctx: SpawnContext, handle: Callable[[Message], None],
                 lost: Callable[[str], None], ready: Callable[[str], None]) -> None:
        self.name, self._ctx, self._handle, self._lost, self._ready = name, ctx, handle, lost, ready
        self.queue: deque[str] = deque()
        self.running: str | None = None
        self.process: SpawnProcess | None = None
        self.conn: Connection | None = None  # None while no live worker can take a job
        self.closed = False

    def spawn(self) -> None:
        parent, child = self._ctx.Pipe(duplex=True)
        process = self._ctx.Process(target=worker_main, args=(child,), name=f"fpca-{self.name}-worker", daemon=True)
        process.start()
        child.close()
        self.process, self.conn = process, parent
        threading.Thread(target=self._pump, args=(parent, process), name=f"fpca-{self.name}", daemon=True).start()

    def _pump(self, conn: Connection, process: SpawnProcess) -> None:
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
        self._ready(self.name)  # the fresh worker takes the next queued job

    def kill(self) -> None:
        """Stop the worker (a cancelled job); the reader thread starts a fresh one and then hands it the next job
        (never the dying worker: its pipe is forgotten here)."""
        self.conn = None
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

    def __init__(self, store: Store, kernel_sets: KernelSets, events: Events) -> None:
        self.store = store
        self.kernel_sets = kernel_sets
        self.events = events
        ctx = mp.get_context("spawn")
        self._lock = threading.RLock()
        self._lanes = {kind: _Lane(kind, ctx, self._on_message, self._on_lost, self._next)
                       for kind in ("build", "report")}
        self._specs: dict[str, dict[str, Any]] = {}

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
        job = self.store.create_job(kind, name, request)
        with self._lock:
            self._specs[job["id"]] = spec
            self._lanes[kind].queue.append(job["id"])
        self._publish(job["id"])
        self._next(kind)
        return job_out(job)

    def cancel(self, job_id: str) -> JobOut:
        with self._lock:
            job = self.store.job(job_id)
            if job is None:
                raise not_found(f"no job {job_id!r}", field="job")
            if job["state"] not in ACTIVE:
                raise conflict(f"job {job_id} already ended ({job['state']})", field="job")
            lane = self._lanes[job["kind"]]
            if job_id in lane.queue:
                lane.queue.remove(job_id)
            elif lane.running == job_id:
                lane.running = None
                lane.kill()  # its reader thread starts a fresh worker and gives it the next job
            self._finish(job_id, "cancelled", error={"code": "cancelled", "message": "cancelled on request"})
            found = self.store.job(job_id)
        if found is None:  # pragma: no cover - jobs are never deleted
            raise ServiceError(500, "internal", f"job {job_id} vanished")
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

    def _on_message(self, message: Message) -> None:
        job_id = message[1]
        if self._lane_of(job_id) is None:
            return  # a cancelled job's late messages
        try:
            self._handle(message)
        except Exception as exc:  # noqa: BLE001 - a failed write fails the job, not the reader
            self._fail(job_id, {"code": "internal", "message": f"storing the result failed: {exc}"})

    def _on_lost(self, job_id: str) -> None:
        self._fail(job_id, {"code": "internal", "message": "the worker died (out of memory or killed)"})

    def _handle(self, message: Message) -> None:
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
        row = self.kernel_sets.store_version(spec["name"], data, digest, summary, provenance)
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
        job = self.store.job(job_id)
        if job is not None:
            self.events.publish("job", job_out(job).model_dump(mode="json"))
