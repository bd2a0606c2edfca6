"""Plans: one path for every caller. :func:`checked_request` turns a wire request into the library's, checked
against a kernel set; :func:`plan_checked` plans it with the class's planner (:func:`solve` does both);
:func:`~service.core.wire.plan_document` writes the one plan document. :class:`Plans` does all three for a stored
version (HTTP and Zenoh, :meth:`Plans.answer`); the local CLI calls the same functions on a kernel-set file."""

from __future__ import annotations

import math
from collections.abc import Callable
from concurrent.futures import Future
from dataclasses import dataclass

from fpca.errors import FpcaError
from fpca.kernel_set import KernelSet
from fpca.planning import ClassPlanner, PlanRequest, PlanResult
from service.core.errors import Document, ServiceError, from_fpca_error, non_finite_plan, parse
from service.core.kernel_sets import KernelSets
from service.core.lane import BUSY, ComputeLane
from service.core.wire import class_label, plan_document, ref_of, wire_plan_request
from service.schemas import PlanRequestIn
from service.store import VersionRow

PlannerOf = Callable[[KernelSet, str], ClassPlanner]
RecordPlan = Callable[[PlanResult, str], str]  # (plan, its id) -> the URL of its stored recording
ObservePlan = Callable[[float], None]  # told each plan's solve time (seconds; metrics)
# A request at most this big is read on the caller's thread, and a plan at most this costly (frames x constraint
# and limit rows, :func:`plan_cost`) runs there when the lane is free: the thesis task costs ~1,800 (75 frames x
# 24 rows), ~11,000 with joint limits on every 5th frame; a plan of this cost takes about a millisecond.
INLINE_MAX_BODY_BYTES = 64 * 1024
INLINE_MAX_COST = 20_000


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
    except FpcaError as exc:
        raise from_fpca_error(exc) from None
    except (OverflowError, FloatingPointError, ZeroDivisionError):  # the request's numbers (schemathesis found)
        raise non_finite_plan() from None


def plan_cost(request: PlanRequest, n_dof: int) -> int:
    """What a request asks of the planner, in frame-rows: frames x (constrained joint values + limit rows on the
    frames the limits are imposed on)."""
    rows = len(request.constraints) * n_dof
    limited = (request.joint_limits is not None) + (request.velocity_limits is not None)
    rows += 2 * n_dof * limited * math.ceil(request.n_frames / request.limit_stride)
    return request.n_frames * max(rows, 1)


@dataclass(frozen=True)
class PreparedPlan:
    """A request checked against its version, ready for the planner."""

    row: VersionRow
    kernel_set: KernelSet
    label: str
    request: PlanRequest
    record: bool
    cost: int


class Plans:
    """Plans of stored versions, as plan documents (JSON bytes), computed on the lane."""

    def __init__(self, kernel_sets: KernelSets, lane: ComputeLane, *, record: RecordPlan | None = None,
                 observe: ObservePlan | None = None) -> None:
        self.kernel_sets = kernel_sets
        self.lane = lane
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
        return PreparedPlan(row, ks, label, request, wire.record, plan_cost(request, len(ks.dof_names)))

    def run(self, prepared: PreparedPlan) -> bytes:
        """The plan document of a prepared request (on the lane)."""
        row, label = prepared.row, prepared.label
        result = plan_checked(self.kernel_sets.models.planner(prepared.kernel_set, label), prepared.request)
        if self._observe is not None:
            self._observe(result.solve_time_s)
        recording = None
        if prepared.record and self._record is not None:
            recording = self._record(result, f"{row.name}@{row.version}/{label}")
        return plan_document(result, label, ref_of(row), recording)

    def plan(self, name: str, version: str | int | None, body: Document | PlanRequestIn, *,
             may_write: bool = True) -> bytes:
        """The plan document of a request to ``name@version``, computed on the calling thread."""
        return self.run(self.prepare(name, version, body, may_write=may_write))

    def answer(self, name: str, version: str | int | None, body: bytes, *, may_write: bool = True
               ) -> bytes | Future[bytes]:
        """A transport's plan: the document now when the request is small and cheap and the lane is free (no
        thread hand-off), else the future of it on the lane. ServiceError for a request that is invalid.
        ``may_write`` as in :meth:`prepare`."""
        if len(body) > INLINE_MAX_BODY_BYTES:
            return self.lane.submit(lambda: self.plan(name, version, body, may_write=may_write))
        row = self.kernel_sets.resolve(name, version)
        if not self.kernel_sets.models.has_kernel_set(row.digest):  # its first plan loads it (milliseconds)
            return self.lane.submit(lambda: self.plan(name, version, body, may_write=may_write))
        prepared = self.prepare(name, version, body, may_write=may_write)
        if (prepared.cost <= INLINE_MAX_COST and not prepared.record
                and self.kernel_sets.models.has_planner(prepared.kernel_set, prepared.label)):
            done = self.lane.inline(self.run, prepared)
            if done is not BUSY:
                assert isinstance(done, bytes)
                return done
        return self.lane.submit(self.run, prepared)
