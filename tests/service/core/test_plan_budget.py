"""What one plan may cost (issue 19): a budget checked before any work (422 ``too_costly`` naming it), costly plans
on their own worker process so that cheap ones are not held up, and a deadline past which the worker is stopped
and the lane is free. Real kernels (Bandai normal raises) in an in-process service."""

from __future__ import annotations

import json
import os
import re
import signal
import threading
import time
from collections.abc import Iterator
from concurrent.futures import Future
from pathlib import Path
from types import SimpleNamespace
from typing import Any, cast

import pytest

from fpca.datasets.bandai import load_bandai
from fpca.kernel_build import build_kernel_set
from fpca.kernel_set import KernelSet
from service.core.errors import ServiceError
from service.core.service import Service, build_service
from service.schemas import PlanResultOut
from service.settings import Settings
from tests.support.requests import thesis_task

N_MAX = 10_000


@pytest.fixture(scope="module")
def kernel_set(data_root: Path) -> KernelSet:
    return build_kernel_set(load_bandai(data_root, styles=["normal"]))


def make_service(home: Path, kernel_set: KernelSet, **settings: Any) -> Service:
    svc = build_service(Settings(home=home, rerun_live="none", **settings), jobs_enabled=False, live_enabled=False)
    svc.kernel_sets.create("default", kernel_set, {})
    return svc


@pytest.fixture(scope="module")
def service(tmp_path_factory: pytest.TempPathFactory, kernel_set: KernelSet) -> Iterator[Service]:
    svc = make_service(tmp_path_factory.mktemp("budget"), kernel_set, plan_deadline_s=120.0)
    yield svc
    svc.close()


def stretched(task: dict[str, Any], n: int, **extra: Any) -> dict[str, Any]:
    """The thesis task at ``n`` frames (its constraints on the same relative frames)."""
    cons = [dict(c, frame=min(c["frame"] * n // 75, n - 1)) for c in task["constraints"]]
    return {**task, "n_frames": n, "constraints": cons, **extra}


def refusal(svc: Service, body: dict[str, Any]) -> ServiceError:
    """The error of a plan, raised at once or by its future (a big body is read on the lane)."""
    with pytest.raises(ServiceError) as caught:
        outcome = svc.plans.answer("default", "latest", json.dumps(body).encode())
        if isinstance(outcome, Future):
            outcome.result(timeout=300)
    return caught.value


def answered(outcome: bytes | Future[bytes], timeout: float = 300) -> PlanResultOut:
    data = outcome if isinstance(outcome, bytes) else outcome.result(timeout=timeout)
    return PlanResultOut.model_validate_json(data)


def test_the_default_budget_admits_the_thesis_task_at_the_wire_maximum_with_limits_on_every_frame(
        service: Service, data_root: Path) -> None:
    body = stretched(thesis_task(data_root), N_MAX, joint_limits=[[-3.0, 3.0]] * 4, limit_stride=1)
    plan = answered(service.plans.answer("default", "latest", json.dumps(body).encode()))
    assert len(plan.trajectory) == N_MAX and plan.max_residual < 1e-9


@pytest.mark.parametrize(("extra", "constraint"), [
    # joint and velocity limits on every frame of 10,000: 3.0e9 multiply-adds, over the 2e9 budget
    ({"joint_limits": [[-3.0, 3.0]] * 4, "velocity_limits": [5.0] * 4, "limit_stride": 1}, "max_plan_cost"),
])
def test_a_plan_over_the_budget_is_a_422_too_costly_before_any_work(service: Service, data_root: Path,
                                                                     extra: dict[str, Any], constraint: str) -> None:
    error = refusal(service, stretched(thesis_task(data_root), N_MAX, **extra))
    assert (error.status, error.body.code, error.body.constraint) == (422, "too_costly", constraint)
    assert "FPCA_MAX_PLAN_COST" in error.body.message


def test_a_plan_needing_more_memory_than_the_cache_budget_is_refused(tmp_path: Path, kernel_set: KernelSet,
                                                                     data_root: Path) -> None:
    """1,000 constraints with limits on every frame of 10,000 would allocate 2.6 GB (a process was killed)."""
    svc = make_service(tmp_path, kernel_set, max_plan_cost=10**12)  # the work budget does not stop it
    try:
        task = thesis_task(data_root)
        body = {**task, "n_frames": N_MAX, "constraints": [task["constraints"][0]] * 1000,
                "joint_limits": [[-3.0, 3.0]] * 4, "velocity_limits": [5.0] * 4, "limit_stride": 1}
        error = refusal(svc, body)
        assert (error.status, error.body.code, error.body.constraint) == (422, "too_costly", "cache_bytes")
        found = re.match(r"this plan would need (\d+) MiB; a plan may use at most (\d+) MiB \(FPCA_CACHE_BYTES\)",
                         error.body.message)
        assert found is not None, error.body.message
        assert 1500 < int(found[1]) < 4000  # the 2.6 GB seen, in MiB
        assert int(found[2]) == round(svc.settings.cache_bytes / 2**20)
    finally:
        svc.close()


def test_cheap_plans_are_answered_while_a_costly_one_computes(service: Service, data_root: Path) -> None:
    """The costly plan's worker is stopped (SIGSTOP) mid-plan: it cannot finish, and cheap plans still are answered;
    let go (SIGCONT), it finishes. No clock involved."""
    task = thesis_task(data_root)
    answered(service.plans.answer("default", "latest", json.dumps(stretched(task, 3000)).encode()))  # worker up
    worker = service.plans.worker
    assert worker is not None and worker._process is not None and worker._process.pid is not None
    pid = worker._process.pid
    costly = service.plans.answer("default", "latest", json.dumps(stretched(task, 4000)).encode())
    assert isinstance(costly, Future)
    os.kill(pid, signal.SIGSTOP)
    try:
        for _ in range(20):
            cheap = answered(service.plans.answer("default", "latest", json.dumps(task).encode()), timeout=60)
            assert len(cheap.trajectory) == 75
        assert not costly.done()
    finally:
        os.kill(pid, signal.SIGCONT)
    assert len(answered(costly).trajectory) == 4000


def test_past_the_deadline_the_worker_is_stopped_and_the_next_plan_is_answered(tmp_path: Path, kernel_set: KernelSet,
                                                                              data_root: Path) -> None:
    """A deadline of 1 ms, far below any 10,000-frame plan (0.4 s and more): a 422 naming the deadline, the
    worker is killed, and the next costly plan (deadline raised) runs on a fresh worker."""
    svc = make_service(tmp_path, kernel_set, plan_deadline_s=0.001)
    try:
        body = json.dumps(stretched(thesis_task(data_root), N_MAX)).encode()
        outcome = svc.plans.answer("default", "latest", body)
        assert isinstance(outcome, Future)
        with pytest.raises(ServiceError) as caught:
            outcome.result(timeout=300)
        assert (caught.value.status, caught.value.body.code, caught.value.body.constraint) == (
            422, "too_costly", "plan_deadline_s")
        worker = svc.plans.worker
        assert worker is not None and worker.killed == 1
        worker.deadline_s = 300.0
        assert len(answered(svc.plans.answer("default", "latest", body)).trajectory) == N_MAX
    finally:
        svc.close()


def test_a_costly_plan_gives_the_same_document_as_in_process(service: Service, data_root: Path) -> None:
    """The worker plans with the same planner code: the document equals the in-process one, bit for bit (but
    solve_time_s)."""
    body = json.dumps(stretched(thesis_task(data_root), 2000)).encode()
    on_worker = json.loads(answered_bytes(service.plans.answer("default", "latest", body)))
    in_process = json.loads(service.plans.plan("default", "latest", body))
    for doc in (on_worker, in_process):
        doc.pop("solve_time_s")
    assert on_worker == in_process


def test_a_costly_plan_refused_by_the_worker_is_the_same_error_as_in_process(service: Service,
                                                                              data_root: Path) -> None:
    """An infeasible costly plan: the worker's refusal comes back as the ServiceError the in-process planner
    raises (status, code, message, field, constraint), not as a broken reply."""
    body = json.dumps(stretched(thesis_task(data_root), 2000, joint_limits=[[-0.01, 0.01]] * 4)).encode()
    outcome = service.plans.answer("default", "latest", body)
    assert isinstance(outcome, Future)  # a costly plan: computed on the worker
    with pytest.raises(ServiceError) as worker_refusal:
        outcome.result(timeout=300)
    with pytest.raises(ServiceError) as in_process_refusal:
        service.plans.plan("default", "latest", body)
    on_worker, in_process = worker_refusal.value, in_process_refusal.value
    assert on_worker.status == 422 and on_worker.body.code == "infeasible"
    assert (on_worker.status, on_worker.body) == (in_process.status, in_process.body)


def answered_bytes(outcome: bytes | Future[bytes]) -> bytes:
    return outcome if isinstance(outcome, bytes) else outcome.result(timeout=300)


def test_errors_name_the_store_and_the_data_root_by_their_settings_on_every_transport(tmp_path: Path) -> None:
    """The one scrubbing of server paths (HTTP and Zenoh error replies both send ``without_paths``)."""
    settings = Settings(home=tmp_path / "home", data=tmp_path / "data", rerun_live="none")
    error = ServiceError(507, "storage_full", f"no room for a blob in {settings.home}/blobs (reading "
                                              f"{settings.data}/bandai/x.bvh)", field="body")
    clean = error.without_paths(settings)
    assert clean.body.message == "no room for a blob in FPCA_HOME/blobs (reading FPCA_DATA/bandai/x.bvh)"
    assert (clean.status, clean.body.code, clean.body.field) == (507, "storage_full", "body")
    assert str(tmp_path) not in clean.json_bytes(with_status=True).decode()


def test_the_costly_lane_runs_one_plan_at_a_time(monkeypatch: pytest.MonkeyPatch, kernel_set: KernelSet) -> None:
    """The worker process has one pipe, so costly plans go to it one after another: a second plan submitted while
    the first is in the worker does not start until the first is done (``_plan`` stands in for the exchange)."""
    from service.core.plan_worker import PlanWorker

    worker = PlanWorker(cache_bytes=1, deadline_s=60.0)
    inside, overlap, first_in = [0], [False], threading.Event()

    def exchange(kernel_set: KernelSet, label: str, request: Any) -> str:
        inside[0] += 1
        overlap[0] |= inside[0] > 1
        if label == "first":
            first_in.set()
            time.sleep(1.0)  # a second lane thread, if there were one, would enter meanwhile
        inside[0] -= 1
        return label

    monkeypatch.setattr(worker, "_plan", exchange)
    first = worker.submit(kernel_set, "first", cast(Any, None), lambda plan: plan)
    assert first_in.wait(60)
    second = worker.submit(kernel_set, "second", cast(Any, None), lambda plan: plan)
    assert [first.result(60), second.result(60)] == cast(Any, ["first", "second"])
    assert not overlap[0]
    worker.close()


def test_a_worker_that_does_not_start_in_time_is_a_503_and_is_not_kept(monkeypatch: pytest.MonkeyPatch) -> None:
    """No "ready" within the start timeout (here 0 s: a new interpreter cannot be ready at once): the plan is a
    503 to retry, the process is stopped and the next plan starts a new one."""
    from service.core import plan_worker

    monkeypatch.setattr(plan_worker, "START_TIMEOUT_S", 0.0)
    worker = plan_worker.PlanWorker(cache_bytes=1, deadline_s=60.0)
    with pytest.raises(ServiceError) as caught:
        worker._ready()
    assert (caught.value.status, caught.value.body.code) == (503, "unavailable")
    assert caught.value.body.message == "the costly-plan worker did not start; retry the plan"
    assert worker._process is None and worker._conn is None
    worker.close()


def test_a_body_over_64_kib_is_parsed_on_the_lane_and_a_smaller_one_inline(service: Service,
                                                                          data_root: Path) -> None:
    """The same small, cheap plan padded (JSON whitespace) to exactly 64 KiB is answered now, on the caller's
    thread; one byte more and it is parsed on the lane (a future). Both give the same plan."""
    task = json.dumps(thesis_task(data_root))
    answered_bytes(service.plans.answer("default", "latest", task.encode()))  # the planner is warm, the lane free
    at_limit = (task[:-1] + " " * (64 * 1024 - len(task)) + "}").encode()
    assert len(at_limit) == 64 * 1024
    inline = service.plans.answer("default", "latest", at_limit)
    on_lane = service.plans.answer("default", "latest", at_limit[:-1] + b" }")
    assert isinstance(inline, bytes) and isinstance(on_lane, Future)
    plans = [json.loads(doc) for doc in (inline, answered_bytes(on_lane))]
    for doc in plans:
        doc.pop("solve_time_s")
    assert plans[0] == plans[1]


def test_a_plan_that_runs_out_of_memory_in_the_worker_is_a_422_too_costly() -> None:
    from service.core import plan_worker

    class Exhausted:
        def kernel_set(self, digest: str, load: Any) -> None:
            return None

        def planner(self, kernel_set: Any, label: str) -> Any:
            return SimpleNamespace(plan=lambda request: bytearray(2**62))  # no machine has 4 EiB: MemoryError

    with pytest.raises(ServiceError) as caught:
        plan_worker._result_of(plan_worker._answer(cast(Any, Exhausted()), "0" * 64, None, "normal",
                                                   cast(Any, None)))
    assert (caught.value.status, caught.value.body.code, caught.value.body.field,
            caught.value.body.constraint) == (422, "too_costly", "body", "cache_bytes")
    assert caught.value.body.message == "the plan needs more memory than the worker has"


def test_a_plans_cost_with_samples_is_the_plans_and_the_samples_added(kernel_set: KernelSet, data_root: Path) -> None:
    """docs/sampling.md: asking for samples adds their cost (work and bytes) to the plan's; the sum is what the
    budget and the cache limit are checked against."""
    from fpca.planning.cost import plan_cost
    from fpca.planning.sampling import sample_cost
    from service.core.plans import cost_of
    from service.core.wire import wire_plan_request
    from service.schemas import PlanRequestIn, SamplesIn

    request = wire_plan_request(PlanRequestIn.model_validate(thesis_task(data_root)), kernel_set)
    kernels = kernel_set["normal"]
    n_dof, n_var = len(kernel_set.dof_names), kernels.n_postures * kernels.n_harmonics
    alone = plan_cost(request, n_dof, n_var)
    assert cost_of(kernel_set, "normal", request) == alone
    for n in (1, 7, 64):
        extra = sample_cost(request, n_dof, n_var, n)
        with_samples = cost_of(kernel_set, "normal", request, SamplesIn(n=n, seed=3))
        assert with_samples.multiply_adds == alone.multiply_adds + extra.multiply_adds > alone.multiply_adds
        assert with_samples.nbytes == alone.nbytes + extra.nbytes > alone.nbytes
