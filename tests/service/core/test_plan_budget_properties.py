"""Property (hypothesis, seeded): a random schema-valid plan request is a plan or a 4xx - never a 500, never
another exception - and planning it never allocates more than the per-request memory budget
(``FPCA_CACHE_BYTES``), nor much more than the cost model's estimate (measured with tracemalloc: numpy's buffers
are traced). Requests span the wire's whole range: 2 to 10,000 frames, up to 60 constraints of every kind, joint
and velocity limits with any stride, score bounds, every objective."""

from __future__ import annotations

import tracemalloc
from collections.abc import Iterator
from pathlib import Path
from typing import Any

import pytest
from hypothesis import HealthCheck, given, settings
from hypothesis import strategies as st

from fpca.datasets.bandai import load_bandai
from fpca.kernel_build import build_kernel_set
from fpca.kernel_set import KernelSet
from service.core.errors import ServiceError
from service.core.plans import checked_request, cost_of
from service.core.service import Service, build_service
from service.schemas import PlanRequestIn, PlanResultOut
from service.settings import Settings

BUDGET = 512 * 1024 * 1024
MARGIN = 1.25  # measured peaks are within 20% of the estimate (fpca/planning/cost.py's table)
SLACK = 4 * 1024 * 1024  # what a plan allocates beside its matrices (JSON, labels)
CLIENT_ERRORS = {400, 404, 413, 422}


@pytest.fixture(scope="module")
def service(tmp_path_factory: pytest.TempPathFactory, data_root: Path) -> Iterator[Service]:
    svc = build_service(Settings(home=tmp_path_factory.mktemp("props"), rerun_live="none", cache_bytes=BUDGET),
                        jobs_enabled=False, live_enabled=False)
    svc.kernel_sets.create("default", build_kernel_set(load_bandai(data_root, styles=["normal", "elderly"])), {})
    yield svc
    svc.close()


value = st.floats(-4.0, 4.0, allow_nan=False)


@st.composite
def plan_requests(draw: st.DrawFn) -> dict[str, Any]:
    n = draw(st.one_of(st.integers(2, 120), st.integers(2, 10_000)))
    constraints = draw(st.lists(st.fixed_dictionaries({
        "kind": st.sampled_from(["position", "velocity", "acceleration"]),
        "values": st.lists(st.one_of(st.none(), value), min_size=4, max_size=4)},
    ).flatmap(lambda c: st.one_of(st.just({**c, "frame": draw(st.integers(0, n - 1))}),
                                  st.just({**c, "time": draw(st.floats(0.0, 1.0))}))), max_size=60))
    doc: dict[str, Any] = {"class": draw(st.sampled_from(["normal", "elderly"])), "n_frames": n,
                           "objective": draw(st.sampled_from(["map", "velocity", "mix"])), "constraints": constraints}
    if draw(st.booleans()):
        doc["duration"] = draw(st.floats(0.01, 100.0))
    else:
        doc["frame_rate"] = draw(st.floats(max(1.0, (n - 1) / 1e5), 1000.0))
    if draw(st.booleans()):
        lo = draw(st.floats(-4.0, 0.0))
        doc["joint_limits"] = [[lo, lo + draw(st.floats(0.0, 8.0))] for _ in range(4)]
    if draw(st.booleans()):
        doc["velocity_limits"] = [draw(st.floats(0.01, 50.0))] * 4
    doc["limit_stride"] = draw(st.integers(1, 1000))
    doc["score_bounds"] = draw(st.booleans())
    if doc["objective"] == "mix":
        doc["weights"] = [draw(st.floats(0.0, 1e6)), draw(st.floats(0.001, 1e6))]
    return doc


@settings(max_examples=40, deadline=None, derandomize=True, database=None,
          suppress_health_check=[HealthCheck.too_slow, HealthCheck.data_too_large])
@given(doc=plan_requests())
def test_schema_valid_plans_are_a_plan_or_a_4xx_within_the_memory_budget(service: Service, doc: dict[str, Any]) -> None:
    wire = PlanRequestIn.model_validate(doc)  # schema-valid by construction
    ks = service.kernel_sets.kernel_set_of(service.kernel_sets.resolve("default", "latest"))
    label, request = checked_request(ks, wire)
    estimate = cost_of(ks, label, request).nbytes
    document, peak = measured(service, ks, label, wire)
    if document is not None and peak > MARGIN * estimate + SLACK:
        document, peak = measured(service, ks, label, wire)  # the first use of a code path imports modules
    assert peak <= BUDGET
    if document is not None:  # planned: within the estimate
        assert peak <= MARGIN * estimate + SLACK, (peak, estimate)
        assert len(PlanResultOut.model_validate_json(document).trajectory) == doc["n_frames"]


def measured(service: Service, ks: KernelSet, label: str, wire: PlanRequestIn) -> tuple[bytes | None, int]:
    """(plan document or None for a 4xx, peak bytes traced) of a plan by a fresh planner (built before the
    measurement, as it is once per class in the service: the request's grid, rows and gains are built inside)."""
    models = service.kernel_sets.models
    models._planners._items.clear()
    models.planner(ks, label)
    tracemalloc.start()
    try:
        document: bytes | None = service.plans.plan("default", "latest", wire)
    except ServiceError as exc:
        assert exc.status in CLIENT_ERRORS, exc.body
        document = None
    finally:
        _, peak = tracemalloc.get_traced_memory()
        tracemalloc.stop()
    return document, peak
