"""Thesis table 6.1 on NAO: kernels learned from retargeted Bandai raises plan the start / target / end reach."""

from __future__ import annotations

from dataclasses import replace
from pathlib import Path

import numpy as np
import pytest

from fpca.datasets.bandai import load_bandai
from fpca.errors import InputError
from fpca.io.arm import ArmJoints
from fpca.io.bvh import BvhMotion
from fpca.motion import MotionSet, Trial
from fpca.motion_kernels import MotionKernels
from fpca.planning.planner import Planner
from fpca.robot.export import read_trajectory
from fpca.robot.nao import NAO_JOINT_NAMES, NAO_RIGHT, THESIS_TABLE_6_1, check_limits
from fpca.robot.nao_task import (
    NaoSetReport,
    NaoTaskResult,
    export_nao_plan,
    nao_motion_set,
    plan_thesis_task,
)
from fpca.robot.retarget import retarget

EQ_TOL = 1e-8  # rad for positions, rad/s for velocities
N_HARMONICS = 12  # the fewest with which every style class can meet the table inside the limits
FRAMES = (0, 200, 408)
POSES = np.array([THESIS_TABLE_6_1["poses"][k] for k in ("start", "target", "end")])


@pytest.fixture(scope="module")
def raises(data_root: Path) -> MotionSet:
    return load_bandai(data_root, "raise-up-right-hand")


@pytest.fixture(scope="module")
def nao_set(raises: MotionSet) -> tuple[MotionSet, NaoSetReport]:
    return nao_motion_set(raises)


@pytest.fixture(scope="module")
def kernels(nao_set: tuple[MotionSet, NaoSetReport]) -> MotionKernels:
    return MotionKernels(n_harmonics=N_HARMONICS, n_basis=30).fit(nao_set[0])


@pytest.fixture(scope="module")
def planner(kernels: MotionKernels) -> Planner:
    return Planner(kernels.pooled_)


@pytest.fixture(scope="module", params=["velocity", "map"])
def table_plan(request: pytest.FixtureRequest, kernels: MotionKernels, planner: Planner) -> NaoTaskResult:
    return plan_thesis_task(kernels.pooled_, objective=request.param, planner=planner)


def assert_meets_table(result: NaoTaskResult) -> None:
    q, v = result.plan.trajectory, result.plan.velocities
    assert q.shape == (409, 4)
    np.testing.assert_allclose(q[list(FRAMES)], POSES, rtol=0, atol=EQ_TOL)
    np.testing.assert_allclose(v[list(FRAMES)], 0.0, rtol=0, atol=EQ_TOL)
    assert result.max_residual < EQ_TOL
    assert len(result.plan.residuals) == 24  # 3 poses + 3 velocities, 4 joints each
    assert check_limits(q) == [] and result.limit_violations == ()


# --------------------------------------------------------------------------------------------- the motion set


def test_retargeted_set_keeps_smooth_trials_and_says_why_the_rest_were_dropped(
        raises: MotionSet, nao_set: tuple[MotionSet, NaoSetReport]) -> None:
    nao, report = nao_set
    assert report.n_input == len(raises) == 371
    assert report.n_kept == len(nao) and report.n_kept + len(report.dropped) == report.n_input
    assert report.n_kept >= 200  # most raises stay below NAO's shoulder-roll singularity
    assert set(report.dropped_by_reason()) <= {"jump", "clipped", "class too small"}
    for check in report.checks:
        if check.reason == "jump":
            assert check.max_jump_deg > 30.0
        elif check.kept:
            assert check.max_jump_deg <= 30.0
    assert all(count >= 3 for count in report.kept_per_class().values())
    for trial in nao:
        assert trial.dof_names == NAO_JOINT_NAMES and trial.units == ("rad",) * 4
        assert np.degrees(np.abs(np.diff(trial.data, axis=0))).max() <= 30.0
        assert check_limits(trial.data) == []


def test_retargeted_trial_keeps_label_source_and_the_retargeted_angles(
        raises: MotionSet, nao_set: tuple[MotionSet, NaoSetReport]) -> None:
    nao, _ = nao_set
    human = {t.source: t for t in raises}
    first = nao[0]
    original = human[first.source]
    assert first.label == original.label and first.frame_rate == original.frame_rate
    motion, arm = original.meta["bvh"], original.meta["arm"]
    assert isinstance(motion, BvhMotion) and isinstance(arm, ArmJoints)
    expected = retarget(motion, arm).q
    np.testing.assert_array_equal(first.data, expected)


def test_trial_without_its_bvh_motion_is_refused() -> None:
    bare = Trial(np.zeros((5, 4)), ("a", "b", "c", "d"), ("rad",) * 4, 30.0, source="x.bvh")
    with pytest.raises(InputError, match="BVH motion") as info:
        nao_motion_set(MotionSet([bare]))
    assert info.value.source == "x.bvh"


# --------------------------------------------------------------------------------------------- the plan


def test_table_6_1_plan_meets_every_constraint_within_the_nao_limits(table_plan: NaoTaskResult) -> None:
    assert_meets_table(table_plan)
    assert table_plan.plan.status == "solved"
    assert table_plan.plan.method in ("closed-form", "piqp")
    assert np.all(table_plan.limit_clearance >= 0.0)


def test_table_6_1_plan_raises_the_hand_on_a_nearly_straight_path(table_plan: NaoTaskResult) -> None:
    assert 0.5 < table_plan.straightness <= 1.0
    z = table_plan.hand[list(FRAMES), 2]
    assert z[1] > z[0] + 100 and z[1] > z[2] + 100  # mm: the target hand is far above start and end


def test_default_frame_rate_spans_the_class_median_duration(kernels: MotionKernels,
                                                             table_plan: NaoTaskResult) -> None:
    assert table_plan.duration_s == pytest.approx(kernels.pooled_.duration, rel=1e-12)
    at_30 = plan_thesis_task(kernels.pooled_, frame_rate=30.0)
    assert at_30.frame_rate == 30.0 and at_30.duration_s == pytest.approx(408 / 30)
    assert_meets_table(at_30)


@pytest.mark.parametrize("objective", ["velocity", "map"])
def test_every_style_class_plans_the_table_within_the_limits(kernels: MotionKernels, objective: str) -> None:
    results = [plan_thesis_task(ck, objective) for ck in kernels.classes_.values()]
    for result in results:
        assert_meets_table(result)
        assert 0.5 < result.straightness <= 1.0
    # the style classes' kernels run into the limits: the constrained path is exercised and exact
    assert any(r.plan.method in ("active-set", "piqp") and r.active_limits for r in results)


def test_kernels_not_learned_on_nao_joints_are_refused(kernels: MotionKernels) -> None:
    pooled = kernels.pooled_
    human = replace(pooled, dof_names=("a", "b", "c", "d"))
    with pytest.raises(InputError, match="not NAO's joints"):
        plan_thesis_task(human)


# --------------------------------------------------------------------------------------------- export


def test_exported_plan_reads_back_exactly(table_plan: NaoTaskResult, tmp_path: Path) -> None:
    json_path, csv_path = export_nao_plan(table_plan, tmp_path / "robot")
    t_expected = np.arange(409) / table_plan.frame_rate
    for path in (json_path, csv_path):
        t, q, names = read_trajectory(path)
        assert names == NAO_RIGHT.joint_names
        # both formats write repr(float): they read back bit for bit
        np.testing.assert_array_equal(t, t_expected)
        np.testing.assert_array_equal(q, table_plan.plan.trajectory)
