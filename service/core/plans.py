"""Plans: one path for every caller. :func:`checked_request` turns a wire request into the library's, checked
against a kernel set; :func:`plan_checked` plans it with the class's planner (:func:`solve` does both);
:func:`~service.core.wire.plan_document` writes the one plan document. :class:`Plans` does all three for a stored
version (HTTP and Zenoh, :meth:`Plans.answer`); the local CLI calls the same functions on a kernel-set file."""

from __future__ import annotations

from collections.abc import Callable
from concurrent.futures import Future
from dataclasses import dataclass
from typing import Protocol

import orjson

from fpca.cache import DEFAULT_CACHE_BYTES
from fpca.kernel_set import KernelSet
from fpca.motion_kernels import ClassKernels
from fpca.planning import ClassPlanner, PlanRequest, PlanResult
from fpca.planning.cost import PlanCost, plan_cost
from fpca.planning.sampling import SampleSet, sample_cost, sample_plan
from service.core.errors import PLAN_FAILURES, Document, ServiceError, parse, plan_refusal
from service.core.kernel_sets import KernelSets
from service.core.lane import BUSY, ComputeLane
from service.core.plan_worker import PlanWorker
from service.core.wire import class_label, plan_document, ref_of, wire_plan_request
from service.schemas import PlanRequestIn, SamplesIn
from service.store import VersionRow

PlannerOf = Callable[[KernelSet, str], ClassPlanner]


class RecordPlan(Protocol):
    def __call__(self, result: PlanResult, plan_id: str, kernels: ClassKernels | None = None,
                 samples: SampleSet | None = None) -> str:
        """Record a plan beside its class's baselines (and its samples' fan) under its id; returns the URL of its
        stored recording."""


ObservePlan = Callable[[float], None]  # told each plan's solve time (seconds; metrics)
# Where a plan runs, by its cost (:func:`fpca.planning.cost.plan_cost`, multiply-adds): at most INLINE_MAX_COST
# (the thesis task costs 7.4e6, 1.7e7 with joint limits; ~10 ms cold, ~0.2 ms warm) on the caller's thread when
# the lane is free and the request is small (no thread hand-off, the hot path); at most IN_PROCESS_MAX_COST
# (~1,000 frames, tens of milliseconds) on the service's lane; above, on the costly lane's worker process, within
# the plan deadline. A request body bigger than INLINE_MAX_BODY_BYTES is parsed on the lane, not the caller's.
INLINE_MAX_BODY_BYTES = 64 * 1024
INLINE_MAX_COST = 20_000_000
IN_PROCESS_MAX_COST = 60_000_000
# The budget's default: the thesis task at the wire's 10,000 frames with joint limits on every frame costs 1.8e9
# (about a second); with joint and velocity limits on every frame 3.0e9 (refused).
DEFAULT_MAX_PLAN_COST = 2_000_000_000


@dataclass(frozen=True)
class PlanBudget:
    """What one plan may cost: ``multiply_adds`` (``FPCA_MAX_PLAN_COST``) and ``nbytes`` (``FPCA_CACHE_BYTES``:
    a plan's working set may be as big as all caches together, never more)."""

    multiply_adds: int = DEFAULT_MAX_PLAN_COST
    nbytes: int = DEFAULT_CACHE_BYTES

    def check(self, cost: PlanCost) -> None:
        """ServiceError 422 ``too_costly`` naming the budget the cost is over."""
        if cost.multiply_adds > self.multiply_adds:
            raise ServiceError(422, "too_costly", f"this plan would cost {cost.multiply_adds:.3g} multiply-adds; "
                                                  f"the budget is {self.multiply_adds:.3g} (FPCA_MAX_PLAN_COST): ask "
                                                  "for fewer frames, constraints or limit rows",
                               field="body", constraint="max_plan_cost")
        if cost.nbytes > self.nbytes:
            raise ServiceError(422, "too_costly", f"this plan would need {cost.nbytes / 2**20:.0f} MiB; a plan may "
                                                  f"use at most {self.nbytes / 2**20:.0f} MiB (FPCA_CACHE_BYTES): "
                                                  "ask for fewer frames, constraints or limit rows",
                               field="body", constraint="cache_bytes")


def checked_request(ks: KernelSet, request: PlanRequestIn) -> tuple[str, PlanRequest]:
    """(class, library request) of a wire request checked against ``ks``; ServiceError (404 / 422) naming the
    field otherwise."""
    return class_label(ks, request.label), wire_plan_request(request, ks)


def solve(planner_of: PlannerOf, ks: KernelSet, request: PlanRequestIn) -> tuple[str, PlanResult]:
    """(class, plan) of a wire request against ``ks``; ServiceError (404 / 422 naming the field) otherwise."""
    label, checked = checked_request(ks, request)
    return label, plan_checked(planner_of(ks, label), checked)


def plan_checked(planner: ClassPlanner, request: PlanRequest) -> PlanResult:
    """The plan of a checked request; ServiceError 422 (``infeasible`` or ``invalid_request``) when none exists."""
    try:
        return planner.plan(request)
    except PLAN_FAILURES as exc:
        raise plan_refusal(exc) from None


def cost_of(ks: KernelSet, label: str, request: PlanRequest, samples: SamplesIn | None = None) -> PlanCost:
    """The cost of a checked request for its class (:func:`fpca.planning.cost.plan_cost`), with its samples'
    (:func:`fpca.planning.sampling.sample_cost`) when it asks for some."""
    kernels = ks[label]
    n_dof, n_var = len(ks.dof_names), kernels.n_postures * kernels.n_harmonics
    cost = plan_cost(request, n_dof, n_var)
    if samples is None:
        return cost
    extra = sample_cost(request, n_dof, n_var, samples.n)
    return PlanCost(cost.multiply_adds + extra.multiply_adds, cost.nbytes + extra.nbytes)


def drawn_samples(planner: ClassPlanner, request: PlanRequest, result: PlanResult,
                  samples: SamplesIn | None) -> SampleSet | None:
    """The request's sampled plans around its plan (None when it asked for none); ServiceError 422 when a sample
    fails its check (:mod:`fpca.planning.sampling`)."""
    if samples is None:
        return None
    try:
        return sample_plan(planner, request, result, samples.n, samples.seed)
    except PLAN_FAILURES as exc:
        raise plan_refusal(exc) from None


def with_samples(document: bytes, drawn: SampleSet | None) -> bytes:
    """The plan document with its sampled plans (``samples``: n arrays n_frames x n_dof, and
    ``sample_max_residual``) after its other keys; the document unchanged without samples."""
    if drawn is None:
        return document
    samples = orjson.dumps(drawn.trajectories, option=orjson.OPT_SERIALIZE_NUMPY)
    return b"".join((document[:-1], b',"samples":', samples, b',"sample_max_residual":',
                     orjson.dumps(drawn.max_residual), b"}"))


@dataclass(frozen=True)
class PreparedPlan:
    """A request checked against its version, ready for the planner."""

    row: VersionRow
    kernel_set: KernelSet
    label: str
    request: PlanRequest
    record: bool
    cost: PlanCost
    samples: SamplesIn | None = None


class Plans:
    """Plans of stored versions, as plan documents (JSON bytes), computed on the lane."""

    def __init__(self, kernel_sets: KernelSets, lane: ComputeLane, *, record: RecordPlan | None = None,
                 observe: ObservePlan | None = None, budget: PlanBudget | None = None,
                 worker: PlanWorker | None = None) -> None:
        self.kernel_sets = kernel_sets
        self.lane = lane
        self.budget = budget or PlanBudget()
        self.worker = worker  # the costly lane (None: every plan in this process)
        self._record = record
        self._observe = observe

    def prepare(self, name: str, version: str | int | None, body: Document | PlanRequestIn, *,
                may_write: bool = True) -> PreparedPlan:
        """Resolve the version and check the request against it (no planning yet); ServiceError when invalid.
        ``may_write``: whether the caller may write to the store (it showed the token, or none is configured);
        ``record: true`` stores a recording, so it needs that (401 otherwise)."""
        row = self.kernel_sets.resolve(name, version)
        wire = parse(PlanRequestIn, body)
        if wire.record and not may_write:
            raise ServiceError(401, "unauthorized", "record: true stores a recording, a write: send "
                                                    "'Authorization: Bearer <token>'", field="record")
        ks = self.kernel_sets.kernel_set_of(row)
        label, request = checked_request(ks, wire)
        cost = cost_of(ks, label, request, wire.samples)
        self.budget.check(cost)
        return PreparedPlan(row, ks, label, request, wire.record, cost, wire.samples)

    def run(self, prepared: PreparedPlan) -> bytes:
        """The plan document of a prepared request, computed in this process."""
        result = plan_checked(self.kernel_sets.models.planner(prepared.kernel_set, prepared.label), prepared.request)
        return self._document(prepared, result)

    def _document(self, prepared: PreparedPlan, result: PlanResult) -> bytes:
        row, label = prepared.row, prepared.label
        if self._observe is not None:
            self._observe(result.solve_time_s)
        drawn = None if prepared.samples is None else drawn_samples(
            self.kernel_sets.models.planner(prepared.kernel_set, label), prepared.request, result, prepared.samples)
        recording = None
        if prepared.record and self._record is not None:
            recording = self._record(result, f"{row.name}@{row.version}/{label}", prepared.kernel_set[label], drawn)
        return with_samples(plan_document(result, label, ref_of(row), recording), drawn)

    def plan(self, name: str, version: str | int | None, body: Document | PlanRequestIn, *,
             may_write: bool = True) -> bytes:
        """The plan document of a request to ``name@version``, computed on the calling thread."""
        return self.run(self.prepare(name, version, body, may_write=may_write))

    def answer(self, name: str, version: str | int | None, body: bytes, *, may_write: bool = True
               ) -> bytes | Future[bytes]:
        """A transport's plan: the document now when the request is small and cheap and the lane is free (no
        thread hand-off), else the future of it on the lane. ServiceError for a request that is invalid.
        ``may_write`` as in :meth:`prepare`."""
        if len(body) > INLINE_MAX_BODY_BYTES or not self.kernel_sets.models.has_kernel_set(
                self.kernel_sets.resolve(name, version).digest):  # parsed, or loaded (milliseconds), on the lane
            step = self.lane.submit(lambda: self.prepare(name, version, body, may_write=may_write))
            return _then(step, self._dispatch)
        return self._dispatch(self.prepare(name, version, body, may_write=may_write))

    def _dispatch(self, prepared: PreparedPlan) -> bytes | Future[bytes]:
        """Plan a prepared request where its cost says (see :data:`IN_PROCESS_MAX_COST`)."""
        work = prepared.cost.multiply_adds
        if work > IN_PROCESS_MAX_COST and self.worker is not None:
            return self.worker.submit(prepared.kernel_set, prepared.label, prepared.request,
                                      lambda result: self._document(prepared, result))
        if (work <= INLINE_MAX_COST and not prepared.record
                and self.kernel_sets.models.has_planner(prepared.kernel_set, prepared.label)):
            done = self.lane.inline(self.run, prepared)
            if done is not BUSY:
                assert isinstance(done, bytes)
                return done
        return self.lane.submit(self.run, prepared)

    def close(self) -> None:
        if self.worker is not None:
            self.worker.close()


def _then(step: Future[PreparedPlan], dispatch: Callable[[PreparedPlan], bytes | Future[bytes]]) -> Future[bytes]:
    """The future of ``dispatch(step's result)`` (itself a document or a future of one)."""
    outer: Future[bytes] = Future()

    def stepped(done: Future[PreparedPlan]) -> None:
        try:
            answer = dispatch(done.result())
        except BaseException as exc:  # noqa: BLE001 - handed to the caller, whatever it is
            outer.set_exception(exc)
            return
        if isinstance(answer, bytes):
            outer.set_result(answer)
        else:
            answer.add_done_callback(lambda f: _copy(f, outer))

    step.add_done_callback(stepped)
    return outer


def _copy(source: Future[bytes], target: Future[bytes]) -> None:
    exc = source.exception()
    if exc is not None:
        target.set_exception(exc)
    else:
        target.set_result(source.result())
