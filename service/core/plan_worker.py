"""The costly lane: plans above the in-process cost run in a worker process, one at a time, each within the plan
deadline (``FPCA_PLAN_DEADLINE_S``).

Why a process: a plan of seconds on a thread would hold the GIL that every cheap plan, the HTTP loop and the
Zenoh callbacks need (a normal plan took 14.9 s behind one costly plan on the shared lane), and a thread cannot be
stopped at its deadline. The worker computes on the other core; the service's own lane keeps answering cheap
plans in about a millisecond; past the deadline the worker is killed (SIGKILL: a plan holds no lock and writes
nothing) and started again for the next costly plan, so the lane is free. At most ``max_waiting`` costly plans
wait for it; beyond, a 503 ``unavailable`` (retry later).

The worker keeps its own kernel sets and planners, counted against its own cache budget (half of
``FPCA_CACHE_BYTES``; the service's process holds the other half). Requests and kernel-set bytes go over a pipe;
results come back as arrays (the :class:`~fpca.planning.PlanResult` is rebuilt in the service).
"""

from __future__ import annotations

import dataclasses
import logging
import multiprocessing
import threading
from collections.abc import Callable
from concurrent.futures import Future, ThreadPoolExecutor
from multiprocessing.connection import Connection
from multiprocessing.process import BaseProcess
from typing import Any, TypeVar

from threadpoolctl import threadpool_limits

from fpca.cache import set_process_budget
from fpca.kernel_set import KernelSet
from fpca.planning import PlanRequest, PlanResult
from service.build_worker import ignore_interrupts
from service.core.errors import PLAN_FAILURES, ServiceError, plan_refusal
from service.core.models import Models

T = TypeVar("T")
log = logging.getLogger("fpca.service.plan_worker")
START_TIMEOUT_S = 120.0  # importing numpy, scipy and piqp in a fresh process: ~1 s, far more on a loaded machine
_RESULT_FIELDS = tuple(f.name for f in dataclasses.fields(PlanResult) if f.name != "derivative")


def too_slow(deadline_s: float) -> ServiceError:
    return ServiceError(422, "too_costly", f"the plan did not finish within the plan deadline of {deadline_s:g} s "
                                           "(FPCA_PLAN_DEADLINE_S): ask for fewer frames, constraints or limit "
                                           "rows", field="body", constraint="plan_deadline_s")


class PlanWorker:
    """Plans in a worker process (started on first use), one at a time, each within ``deadline_s``."""

    def __init__(self, cache_bytes: int, deadline_s: float, max_waiting: int = 4) -> None:
        self.cache_bytes = cache_bytes
        self.deadline_s = deadline_s
        self.max_waiting = max_waiting
        self._context = multiprocessing.get_context("spawn")  # no fork of a process with Zenoh and uvicorn threads
        self._process: BaseProcess | None = None
        self._conn: Connection | None = None
        self._sent: set[str] = set()  # digests the running worker holds
        self._lane = ThreadPoolExecutor(max_workers=1, thread_name_prefix="fpca-costly")
        self._waiting = 0
        self._lock = threading.Lock()
        self.killed = 0  # plans stopped at the deadline (metrics, tests)

    def submit(self, kernel_set: KernelSet, label: str, request: PlanRequest, then: Callable[[PlanResult], T]
               ) -> Future[T]:
        """The future of ``then(plan)`` for the plan of ``request`` on the worker (``then`` runs on the costly
        lane's thread in this process); ServiceError 503 now when too many wait already."""
        with self._lock:
            if self._waiting >= self.max_waiting:
                raise ServiceError(503, "unavailable", f"{self._waiting} costly plans are waiting for the costly "
                                                       "lane; retry later, or ask for a smaller plan")
            self._waiting += 1
        try:
            return self._lane.submit(lambda: then(self._plan(kernel_set, label, request)))
        except BaseException:
            with self._lock:
                self._waiting -= 1
            raise

    def _plan(self, kernel_set: KernelSet, label: str, request: PlanRequest) -> PlanResult:
        try:
            conn = self._ready()
            reply = self._exchange(conn, kernel_set, label, request, kernel_set.digest not in self._sent)
            self._sent.add(kernel_set.digest)
            if reply[0] == "need":  # the worker evicted that kernel set: send it again (its time counts too)
                reply = self._exchange(conn, kernel_set, label, request, True)
            return _result_of(reply)
        except (EOFError, OSError, BrokenPipeError):
            self._kill()
            raise ServiceError(503, "unavailable", "the costly-plan worker stopped; retry the plan") from None
        finally:
            with self._lock:
                self._waiting -= 1

    def _exchange(self, conn: Connection, kernel_set: KernelSet, label: str, request: PlanRequest,
                  with_blob: bool) -> tuple[Any, ...]:
        """Send one request (with the kernel set's bytes when the worker lacks them); its reply within the
        deadline, else the worker is killed and ServiceError 422 ``too_costly``."""
        conn.send(("plan", kernel_set.digest, kernel_set.to_bytes() if with_blob else None, label, request))
        if not conn.poll(self.deadline_s):
            self._kill()
            raise too_slow(self.deadline_s)
        reply: tuple[Any, ...] = conn.recv()
        return reply

    def _ready(self) -> Connection:
        if self._process is not None and self._process.is_alive() and self._conn is not None:
            return self._conn
        self._kill()
        parent, child = self._context.Pipe()
        process = self._context.Process(target=serve, args=(child, self.cache_bytes), name="fpca-plan-worker",
                                        daemon=True)
        process.start()
        child.close()
        if not parent.poll(START_TIMEOUT_S) or parent.recv() != "ready":
            process.kill()
            raise ServiceError(503, "unavailable", "the costly-plan worker did not start; retry the plan")
        self._process, self._conn = process, parent
        return parent

    def _kill(self) -> None:
        if self._process is not None:
            if self._process.is_alive():
                self._process.kill()
                self.killed += 1
                log.warning("a costly plan passed the plan deadline (%.3g s): its worker was stopped",
                            self.deadline_s)
            self._process.join(timeout=10)
        if self._conn is not None:
            self._conn.close()
        self._process, self._conn = None, None
        self._sent.clear()

    def close(self) -> None:
        self._lane.shutdown(wait=True, cancel_futures=True)
        self._kill()


def _result_of(reply: tuple[Any, ...]) -> PlanResult:
    """The worker's reply as a plan, or its refusal raised as the ServiceError it was."""
    if reply[0] == "error":
        status, code, message, field, constraint = reply[1]
        raise ServiceError(status, code, message, field=field, constraint=constraint)
    values, derivatives = reply[1], (reply[1]["trajectory"], *reply[2])
    return PlanResult(**values, derivative=lambda r: derivatives[r])


# ------------------------------------------------------------------------------------------ the worker process
def serve(conn: Connection, cache_bytes: int) -> None:
    """The worker's loop: plan each request it is sent, reply with the arrays or the error body."""
    ignore_interrupts()  # Ctrl-C is the server's to handle (service.build_worker.ignore_interrupts)
    threadpool_limits(1)  # one BLAS thread: the service's process computes on the other core
    set_process_budget(cache_bytes)
    models = Models()
    conn.send("ready")
    while True:
        try:
            message = conn.recv()
        except (EOFError, OSError):
            return
        _, digest, blob, label, request = message
        if blob is None and not models.has_kernel_set(digest):
            conn.send(("need",))
            continue
        conn.send(_answer(models, digest, blob, label, request))


def _answer(models: Models, digest: str, blob: bytes | None, label: str, request: PlanRequest) -> tuple[Any, ...]:
    try:
        kernel_set = models.kernel_set(digest, lambda: KernelSet.from_bytes(blob or b"", source="the service"))
        result = models.planner(kernel_set, label).plan(request)
        derivatives = (result.velocities, result.accelerations)
    except PLAN_FAILURES as exc:
        return ("error", _body(plan_refusal(exc)))
    except MemoryError:
        return ("error", _body(ServiceError(422, "too_costly", "the plan needs more memory than the worker has",
                                            field="body", constraint="cache_bytes")))
    values = {name: getattr(result, name) for name in _RESULT_FIELDS}
    return ("plan", values, derivatives)


def _body(error: ServiceError) -> tuple[int, str, str, str | None, str | None]:
    b = error.body
    return error.status, b.code, b.message, b.field, b.constraint
