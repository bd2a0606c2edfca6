"""Build jobs: queued and run one at a time per kind in a warm worker process (:mod:`service.build_worker`), their
messages turned into store writes and events.

Two kinds of job, each with its own worker so that a build never waits behind a report: a ``build`` reads the
dataset and learns the kernel set, and ends when the server has stored it as the new version; it then queues a
``report`` job (the pooled analysis: variance tables, recognition, outliers, and its Rerun recording) that
attaches to that version when done.

The states and who may move a job between them are :data:`TRANSITIONS` (docs/RELIABILITY.md, "Build jobs tell
the truth"); every change of state goes through :meth:`JobManager._transition`, which refuses (logs an error,
writes nothing) one the table does not allow. The store is the truth: a build's version and its job's
``succeeded`` are one transaction (the version's provenance names its job), and a restart reconciles the jobs a
previous process left active against the versions table before any worker starts.

Workers: each lane has at most one, and a job is sent only to a live, idle one. Every worker is started from one
thread that lives as long as the manager (a worker dies with the *thread* that started it: ``PR_SET_PDEATHSIG``),
and a cancelled job's worker is killed, reaped and replaced before the next job is sent.
Nothing a worker did becomes visible unless the server committed it: a version is one transaction after its
blob is fsynced and renamed.
"""

from __future__ import annotations

import logging
import multiprocessing as mp
import threading
from collections import deque
from collections.abc import Callable
from concurrent.futures import ThreadPoolExecutor
from multiprocessing.connection import Connection
from typing import Any, Literal, Protocol

from service.build_worker import worker_main
from service.core.errors import ServiceError, conflict, not_found
from service.core.events import Events
from service.core.kernel_sets import KernelSets, check_kernel_set_name
from service.core.wire import job_out
from service.faults import crash_point
from service.schemas import BuildRequestIn, JobOut
from service.store import JobLink, Store

log = logging.getLogger(__name__)
Message = tuple[Any, ...]
Actor = Literal["manager", "worker", "restart"]

ACTIVE = ("queued", "running")
TERMINAL = frozenset({"succeeded", "failed", "cancelled", "interrupted"})
#: (from, to) -> who may make that change. ``manager``: this process's JobManager (start, cancel, a dead worker,
#: a result it could not store, its own stop); ``worker``: a worker's message (a build's stored version, a
#: report's ``done``, ``failed``); ``restart``: the start of a service over a store a previous process left.
TRANSITIONS: dict[tuple[str, str], frozenset[Actor]] = {
    ("queued", "running"): frozenset({"manager"}),  # handed to a live, idle worker
    ("queued", "cancelled"): frozenset({"manager"}),  # DELETE while queued: it never runs
    ("queued", "interrupted"): frozenset({"manager", "restart"}),  # the service stopped before it ran
    ("running", "queued"): frozenset({"manager"}),  # the worker died before it took the job: first in line again
    ("running", "succeeded"): frozenset({"worker", "restart"}),  # build: its version committed; report: done
    ("running", "failed"): frozenset({"worker", "manager"}),  # its error; the worker died; storing failed
    ("running", "cancelled"): frozenset({"manager"}),  # DELETE while running: its worker is killed
    ("running", "interrupted"): frozenset({"manager", "restart"}),  # the service stopped while it ran
}
INTERRUPTED_RUNNING = {"code": "interrupted", "message": "the service stopped while this job ran; submit the build "
                                                         "again"}
INTERRUPTED_QUEUED = {"code": "interrupted", "message": "the service stopped before this job ran; submit it again"}
WORKER_DIED = {"code": "internal", "message": "the worker died (out of memory or killed)"}


def allowed(current: str, to: str, actor: Actor) -> bool:
    """May ``actor`` move a job from ``current`` to ``to``?"""
    return actor in TRANSITIONS.get((current, to), frozenset())


class WorkerProcess(Protocol):
    """What a lane needs of its worker (a ``multiprocessing`` process; tests use a thread)."""

    def kill(self) -> None: ...
    def join(self, timeout: float | None = None) -> None: ...
    def is_alive(self) -> bool: ...


#: Starts a worker for the lane named by its argument; returns it and the server's end of its pipe.
SpawnWorker = Callable[[str], tuple[WorkerProcess, Connection]]


def spawn_process(name: str) -> tuple[WorkerProcess, Connection]:
    """A build worker process (spawned, not forked: the server has live threads and sockets)."""
    ctx = mp.get_context("spawn")
    parent, child = ctx.Pipe(duplex=True)
    process = ctx.Process(target=worker_main, args=(child,), name=f"fpca-{name}-worker", daemon=True)
    process.start()
    child.close()
    return process, parent


class _Lane:
    """One kind's queue and its worker. ``running`` is the job the worker has (None: the worker is idle);
    ``process`` and ``conn`` are None while no live worker can take a job."""

    def __init__(self, name: str) -> None:
        self.name = name
        self.queue: deque[str] = deque()
        self.running: str | None = None
        self.process: WorkerProcess | None = None
        self.conn: Connection | None = None
        self.closed = False

    def can_take(self) -> bool:
        return (not self.closed and self.running is None and self.conn is not None
                and (self.process is None or self.process.is_alive()))


class JobManager:
    """Queues builds and reports, runs them in their workers, and turns the workers' messages into store
    writes and events. A build job ends once its version is stored; its report is a job of its own."""

    def __init__(self, store: Store, kernel_sets: KernelSets, events: Events,
                 spawn: SpawnWorker = spawn_process) -> None:
        self.store = store
        self.kernel_sets = kernel_sets
        self.events = events
        self._spawn = spawn
        self._lock = threading.RLock()
        self._lanes = {kind: _Lane(kind) for kind in ("build", "report")}
        self._specs: dict[str, dict[str, Any]] = {}
        # every worker starts from this one long-lived thread (a worker dies with the thread that started it)
        self._starter = ThreadPoolExecutor(1, thread_name_prefix="fpca-worker-starter")

    # ------------------------------------------------------------------ lifecycle
    def start(self) -> int:
        """Reconcile what a previous process left active with the store (:meth:`reconcile`), then start the
        workers. Returns how many jobs read ``interrupted``."""
        interrupted = self.reconcile()
        with self._lock:
            for lane in self._lanes.values():
                self._replace_worker(lane)
        return interrupted

    def reconcile(self) -> int:
        """At start, before any worker: a job left queued or running whose version is in the store reads
        ``succeeded`` with it; the others read ``interrupted``. Returns how many were interrupted."""
        made = self.store.job_versions()
        interrupted = 0
        for job in self.store.active_jobs():
            ref = made.get(job["id"])
            if ref is not None:
                self._transition(job["id"], "succeeded", "restart", stage="stored", progress=1.0, result=ref)
            elif self._transition(job["id"], "interrupted", "restart",
                                  error=INTERRUPTED_RUNNING if job["state"] == "running" else INTERRUPTED_QUEUED):
                interrupted += 1
        return interrupted

    def close(self) -> None:
        """Stop: queued and running jobs read ``interrupted``, the workers are killed."""
        with self._lock:
            for lane in self._lanes.values():
                lane.closed = True
                for job_id in [*([lane.running] if lane.running else []), *lane.queue]:
                    job = self.store.job(job_id)
                    if job is not None and job["state"] in ACTIVE:
                        try:
                            self._transition(job_id, "interrupted", "manager", error=INTERRUPTED_RUNNING
                                             if job["state"] == "running" else INTERRUPTED_QUEUED)
                        except Exception:  # noqa: BLE001 - the next start reconciles it
                            log.exception("job %s: could not record its interruption", job_id)
                lane.queue.clear()
                lane.running = None
                process, conn, lane.process, lane.conn = lane.process, lane.conn, None, None
                if conn is not None:
                    conn.close()
                if process is not None:
                    process.kill()
                    process.join(5)
        self._starter.shutdown(wait=False)

    # ------------------------------------------------------------------ workers
    def _replace_worker(self, lane: _Lane) -> None:
        """Start a fresh worker for ``lane`` (on the starter thread; waits for it) and its reader thread."""
        if lane.closed:
            return
        try:
            process, conn = self._starter.submit(self._spawn, lane.name).result(120)
        except Exception:  # noqa: BLE001 - the lane waits; the next submit tries again
            log.exception("the %s worker could not be started", lane.name)
            return
        lane.process, lane.conn = process, conn
        threading.Thread(target=self._pump, args=(lane, process, conn), name=f"fpca-{lane.name}",
                         daemon=True).start()

    def _pump(self, lane: _Lane, process: WorkerProcess, conn: Connection) -> None:
        """The reader thread of one worker: its messages, then (its pipe closed) its end."""
        while True:
            try:
                message = conn.recv()
            except (EOFError, OSError):
                break
            self._on_message(lane, process, message)
        self._on_exit(lane, process)

    def _on_exit(self, lane: _Lane, process: WorkerProcess) -> None:
        """A worker's pipe closed. If it is still the lane's worker it died on its own: its job fails, a fresh
        worker replaces it and takes the next job. (A worker killed by a cancel was replaced already.)"""
        with self._lock:
            if lane.closed or lane.process is not process:
                return
            lost, lane.running = lane.running, None
            conn, lane.process, lane.conn = lane.conn, None, None
            if conn is not None:
                conn.close()
            process.join(5)
            if lost is not None:
                job = self.store.job(lost)
                if job is not None and job["state"] == "running":
                    try:
                        self._transition(lost, "failed", "manager", error=WORKER_DIED)
                    except Exception:  # noqa: BLE001 - a restart reads it interrupted
                        log.exception("job %s: its worker died and the store could not record it", lost)
                self._specs.pop(lost, None)
            self._replace_worker(lane)
            self._next(lane.name)

    # ------------------------------------------------------------------ submit / cancel
    def submit(self, name: str, request: BuildRequestIn, spec: dict[str, Any]) -> JobOut:
        """Queue a build of ``name`` from the dataset ``spec`` describes."""
        return self._submit("build", name, request.model_dump(),
                            {**spec, "name": name, "options": request.options.model_dump(), "dataset": request.dataset})

    def _submit(self, kind: str, name: str, request: dict[str, Any], spec: dict[str, Any],
                result: dict[str, Any] | None = None) -> JobOut:
        job = self.store.create_job(kind, name, request)
        crash_point(f"job.{kind}.queued")
        if result is not None:
            job = self.store.update_job(job["id"], result=result) or job
        with self._lock:
            self._specs[job["id"]] = spec
            self._lanes[kind].queue.append(job["id"])
            self._publish(job["id"])
            self._next(kind)
        return job_out(job)

    def cancel(self, job_id: str) -> JobOut:
        """Cancel a queued job (it never runs) or a running one (its worker is killed and replaced before the
        next job is sent); 409 when the job has ended."""
        with self._lock:
            job = self.store.job(job_id)
            if job is None:
                raise not_found(f"no job {job_id!r}", field="job")
            if job["state"] not in ACTIVE:
                raise conflict(f"job {job_id} already ended ({job['state']})", field="job")
            lane = self._lanes[job["kind"]]
            error = {"code": "cancelled", "message": "cancelled on request"}
            if not self._transition(job_id, "cancelled", "manager", error=error):  # pragma: no cover - the table
                raise conflict(f"job {job_id} cannot be cancelled now", field="job")
            if job_id in lane.queue:
                lane.queue.remove(job_id)
            elif lane.running == job_id:
                lane.running = None
                process, conn, lane.process, lane.conn = lane.process, lane.conn, None, None
                if process is not None:  # its late messages and its end are ignored: no longer the lane's worker
                    process.kill()
                    process.join(10)
                if conn is not None:
                    conn.close()
                self._replace_worker(lane)
                self._next(lane.name)
            found = self.store.job(job_id)
        if found is None:  # pragma: no cover - jobs are never deleted
            raise ServiceError(500, "internal", f"job {job_id} vanished")
        return job_out(found)

    def _next(self, kind: str) -> None:
        """Hand the first queued job to the lane's worker, if it is alive and idle."""
        lane = self._lanes[kind]
        with self._lock:
            while lane.queue and lane.can_take():
                job_id = lane.queue[0]
                try:
                    moved = self._transition(job_id, "running", "manager", stage="starting", progress=0.0)
                except Exception:  # noqa: BLE001 - not started: first in the queue, tried at the next submit/end
                    log.exception("job %s could not be started: the store refused the write", job_id)
                    return
                lane.queue.popleft()
                if not moved:  # (logged) it is no longer queued: never run it
                    self._specs.pop(job_id, None)
                    continue
                assert lane.conn is not None
                crash_point(f"job.{kind}.running")
                lane.running = job_id
                try:
                    lane.conn.send((kind, job_id, self._specs[job_id]))
                except (OSError, ValueError):  # the worker died since: its reader replaces it and calls _next
                    lane.running = None
                    lane.queue.appendleft(job_id)
                    try:
                        self._transition(job_id, "queued", "manager", stage="queued", progress=0.0)
                    except Exception:  # noqa: BLE001 - a restart reconciles it
                        log.exception("job %s: could not put it back in the queue", job_id)
                return

    # ------------------------------------------------------------------ worker messages
    def _on_message(self, lane: _Lane, process: WorkerProcess | None, message: Message) -> None:
        with self._lock:
            job_id = message[1]
            if lane.process is not process or lane.running != job_id:
                return  # a killed worker's, or a cancelled job's, late messages
            try:
                self._handle(lane, message)
            except Exception as exc:  # noqa: BLE001 - a failed write fails the job, not the reader
                log.exception("job %s: its %s message could not be stored", job_id, message[0])
                self._fail(lane, job_id, {"code": "internal", "message": f"storing the result failed: {exc}"})

    def _handle(self, lane: _Lane, message: Message) -> None:
        kind, job_id = message[0], message[1]
        if kind == "progress":
            _, _, stage, fraction, stages = message
            if self.store.update_job(job_id, expect="running", stage=stage, progress=fraction, stages=stages):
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
            self.store.update_job(job_id, expect="running", stages=message[3])
        elif kind == "done":
            job = self.store.job(job_id)
            if lane.name == "report" and job is not None and job["state"] == "running":
                self._transition(job_id, "succeeded", "worker", stage="done", progress=1.0, stages=message[2])
            elif job is not None and job["state"] == "running":  # a build that sent no kernels
                self._transition(job_id, "failed", "worker", error={
                    "code": "internal", "message": "the build ended without storing kernels"})
            self._release(lane)
        elif kind == "failed":
            self._fail(lane, job_id, message[2])

    def _store_version(self, job_id: str, data: bytes, digest: str, summary: dict[str, Any],
                       provenance: dict[str, Any], stages: dict[str, float]) -> None:
        """The build's version and its job's ``succeeded``, in one transaction (the worker still sends
        ``done``, which frees the lane)."""
        spec = self._specs[job_id]
        check_kernel_set_name(spec["name"])
        blob = self.store.put_blob(data, "kernel-set")
        made: list[Any] = []

        def commit(current: str, fields: dict[str, Any]) -> dict[str, Any] | None:
            made.append(self.store.create_version(spec["name"], digest, blob, provenance, summary,
                                                  job=JobLink(job_id, current, fields)))
            return self.store.job(job_id)

        if not self._transition(job_id, "succeeded", "worker", apply=commit, stage="stored", progress=1.0,
                                stages=stages):
            return
        row = made[0]
        self.kernel_sets.announce(row)
        if spec["options"].get("report", True):
            ref = {"name": row.name, "version": row.version, "digest": row.digest}
            self._submit("report", row.name, {"kernel_set": f"{row.name}@{row.version}"},
                         {**spec, "version": row.version}, result=ref)

    def _release(self, lane: _Lane) -> None:
        lane.running = None
        self._next(lane.name)

    def _fail(self, lane: _Lane, job_id: str, error: dict[str, Any]) -> None:
        """Record the failure and free the lane; a store that cannot take the write (a full disk) must not stall
        the lane: the next job still runs, and a restart reads this one ``interrupted``."""
        try:
            self._transition(job_id, "failed", "worker", error=error)
        except Exception:  # noqa: BLE001 - logged; the lane goes on
            log.exception("job %s failed and the store could not record it", job_id)
            self._specs.pop(job_id, None)
        finally:
            self._release(lane)

    # ------------------------------------------------------------------ the one place states change
    def _transition(self, job_id: str, to: str, actor: Actor,
                    apply: Callable[[str, dict[str, Any]], dict[str, Any] | None] | None = None,
                    **fields: Any) -> bool:
        """Move the job to state ``to`` with ``fields`` if :data:`TRANSITIONS` lets ``actor`` do it from its
        current state; a change it does not allow is logged as an error and writes nothing (False). The write
        is conditional on the state read (``apply``, e.g. a version's commit, gets that state and the fields).
        Store errors propagate."""
        with self._lock:
            job = self.store.job(job_id)
            current = None if job is None else str(job["state"])
            if current is None or not allowed(current, to, actor):
                log.error("job %s: the %s may not move it from %s to %s; refused", job_id, actor, current, to)
                return False
            if "error" in fields and fields["error"] is not None:
                fields["error"] = {k: v for k, v in fields["error"].items() if v is not None}
            change = {"state": to, **fields}
            written = (self.store.update_job(job_id, expect=current, **change) if apply is None
                       else apply(current, change))
            if written is None:  # pragma: no cover - another process changed it between the read and the write
                log.error("job %s changed while the %s moved it to %s; refused", job_id, actor, to)
                return False
            if to in TERMINAL:
                self._specs.pop(job_id, None)
            self._publish(job_id)
            return True

    def _publish(self, job_id: str) -> None:
        job = self.store.job(job_id)
        if job is not None:
            self.events.publish("job", job_out(job).model_dump(mode="json"))
