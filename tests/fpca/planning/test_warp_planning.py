"""Planning through a warp: amplitude kernels in registered time, constraints and limits met in real time."""

from __future__ import annotations

import io
import json
from pathlib import Path

import numpy as np
import pytest

from fpca.datasets.bandai import load_bandai
from fpca.errors import InputError
from fpca.kernel_build import BuildConfig, build_kernel_set, class_phase_kernels
from fpca.kernel_set import KernelSet
from fpca.motion import MotionSet
from fpca.planning import ClassPlanner, Constraint, Planner, PlanRequest
from fpca.planning.evaluation import holdout_split, reach_task
from fpca.planning.warp_planner import WarpPlanner, request_via_time
from fpca.registration import landmark_times
from fpca.registration.phase import PhaseKernels

LIMIT_TOL = 1e-9


@pytest.fixture(scope="module")
def split(data_root: Path) -> tuple[MotionSet, MotionSet]:
    ms = load_bandai(data_root, "raise-up-right-hand", styles=("normal", "youthful"))
    return holdout_split(ms, 0.3, 0)


@pytest.fixture(scope="module")
def normal_phase(split: tuple[MotionSet, MotionSet]) -> PhaseKernels:
    return class_phase_kernels(split[0], "normal", BuildConfig())


def _task_request(trial: object, **kw: object) -> PlanRequest:
    task = reach_task(trial)  # type: ignore[arg-type]
    return PlanRequest(trial.n_frames, task.constraints, frame_rate=trial.frame_rate,  # type: ignore[attr-defined]
                       objective="warp", **kw)  # type: ignore[arg-type]


def test_warp_plans_meet_the_task_exactly_in_real_time(split: tuple[MotionSet, MotionSet],
                                                       normal_phase: PhaseKernels) -> None:
    planner = WarpPlanner(normal_phase.amplitude, normal_phase.phase)
    for trial in split[1].of_class("normal"):
        task = reach_task(trial)
        result = planner.plan(_task_request(trial))
        assert result.max_residual <= 1e-8
        frames = list(task.frames)
        # checked on the returned arrays, not on the planner's own residual report
        np.testing.assert_allclose(result.trajectory[frames], task.poses, atol=1e-8)
        np.testing.assert_allclose(result.velocities[frames], 0.0, atol=1e-8)


def test_warp_plan_velocities_are_the_time_derivative_of_its_trajectory(split: tuple[MotionSet, MotionSet],
                                                                        normal_phase: PhaseKernels) -> None:
    trial = split[1].of_class("normal")[0]
    task = reach_task(trial)
    n = 2001  # the same task on a fine grid: finite differences then approximate the derivative closely
    via = round(task.frames[1] / (trial.n_frames - 1) * (n - 1))
    on_fine: dict[int | None, int] = {0: 0, task.frames[1]: via, trial.n_frames - 1: n - 1}
    request = PlanRequest(n, tuple(Constraint(c.kind, c.values, frame=on_fine[c.frame], name=c.name)
                                   for c in task.constraints), duration=trial.duration, objective="warp")
    result = WarpPlanner(normal_phase.amplitude, normal_phase.phase).plan(request)
    dt = trial.duration / (n - 1)
    fd = np.gradient(result.trajectory, dt, axis=0)
    np.testing.assert_allclose(result.velocities[5:-5], fd[5:-5], atol=2e-3 * np.abs(result.velocities).max())
    fd2 = np.gradient(result.velocities, dt, axis=0)
    np.testing.assert_allclose(result.accelerations[5:-5], fd2[5:-5], atol=2e-2 * np.abs(result.accelerations).max())


def test_warp_plans_keep_joint_limits_on_every_frame(split: tuple[MotionSet, MotionSet],
                                                     normal_phase: PhaseKernels) -> None:
    planner = WarpPlanner(normal_phase.amplitude, normal_phase.phase)
    trials = split[0].of_class("normal")
    frames = np.concatenate([t.data for t in trials])
    lo, hi = frames.min(axis=0), frames.max(axis=0)
    limits = np.stack([lo + 0.1 * (hi - lo), hi - 0.1 * (hi - lo)], axis=1)
    checked = 0
    for trial in split[1].of_class("normal"):
        task = reach_task(trial)
        lim = limits.copy()
        lim[:, 0] = np.minimum(lim[:, 0], task.poses.min(axis=0) - 1e-3)
        lim[:, 1] = np.maximum(lim[:, 1], task.poses.max(axis=0) + 1e-3)
        free = planner.plan(_task_request(trial))
        if np.all((free.trajectory >= lim[:, 0]) & (free.trajectory <= lim[:, 1])):
            continue  # the limits do not bind this task
        result = planner.plan(_task_request(trial, joint_limits=lim))
        assert result.max_residual <= 1e-8
        assert np.all(result.trajectory >= lim[:, 0] - LIMIT_TOL) and np.all(result.trajectory <= lim[:, 1] + LIMIT_TOL)
        checked += 1
    assert checked >= 3  # the limits did bind for several held-out trials


def test_the_warp_puts_the_given_landmarks_on_the_class_means(split: tuple[MotionSet, MotionSet],
                                                             normal_phase: PhaseKernels) -> None:
    planner = WarpPlanner(normal_phase.amplitude, normal_phase.phase)
    trial = split[1].of_class("normal")[0]
    request = _task_request(trial)
    n = trial.n_frames
    real = landmark_times(trial, ("rise", "fall")) * (n - 1)
    warp = planner.warp_for(request, {"rise": real[0], "fall": real[1]})
    np.testing.assert_allclose(warp(real / (n - 1)), normal_phase.phase.registered, atol=1e-14)
    t = np.linspace(0, 1, 5001)
    assert np.all(warp(t, 1) > 0)
    # without given landmarks: the most likely warp through the request's via frame
    via = request_via_time(request)
    assert via == pytest.approx(reach_task(trial).frames[1] / (n - 1))
    expected = normal_phase.phase.most_likely_warp(via)
    np.testing.assert_allclose(planner.warp_for(request)(t), expected(t), atol=0)
    with pytest.raises(InputError, match="unknown landmark"):
        planner.warp_for(request, {"onset": 3.0})


def test_given_real_landmarks_bring_the_plan_closer_to_the_real_motion(split: tuple[MotionSet, MotionSet],
                                                                       normal_phase: PhaseKernels) -> None:
    planner = WarpPlanner(normal_phase.amplitude, normal_phase.phase)
    errors = []
    for trial in split[1].of_class("normal"):
        request = _task_request(trial)
        real = landmark_times(trial, ("rise", "fall")) * (trial.n_frames - 1)
        told = planner.plan(request, {"rise": real[0], "fall": real[1]})
        guessed = planner.plan(request)
        errors.append((np.sum((told.trajectory - trial.data) ** 2), np.sum((guessed.trajectory - trial.data) ** 2)))
    told_sse, guessed_sse = np.median(np.array(errors), axis=0)
    assert told_sse < 0.6 * guessed_sse  # measured: about 0.3 (README, "Timing")


def test_linear_time_planner_refuses_the_warp_objective(normal_phase: PhaseKernels) -> None:
    with pytest.raises(InputError, match="phase part"):
        Planner(normal_phase.amplitude).plan(PlanRequest(50, (), objective="warp"))


def _as_format(data: bytes, fmt: str) -> bytes:
    with np.load(io.BytesIO(data), allow_pickle=False) as npz:
        arrays = {k: npz[k] for k in npz.files}
    header = json.loads(bytes(arrays["header"]).decode())
    header["format"] = fmt
    arrays["header"] = np.frombuffer(json.dumps(header).encode(), dtype=np.uint8)
    buf = io.BytesIO()
    np.savez(buf, **arrays)
    return buf.getvalue()


def test_format_3_kernel_sets_carry_the_phase_part_and_older_ones_plan_with_map(
        split: tuple[MotionSet, MotionSet]) -> None:
    train, test = split
    ks = build_kernel_set(train)
    assert set(ks.phases) == {"normal", "youthful"} and "warp" in ks.objectives
    assert ks.default_objective == "map"
    again = KernelSet.from_bytes(ks.to_bytes())
    assert again.digest == ks.digest
    trial = test.of_class("youthful")[0]
    a = ClassPlanner.of(ks, "youthful").plan(_task_request(trial))
    b = ClassPlanner.of(again, "youthful").plan(_task_request(trial))
    np.testing.assert_array_equal(a.trajectory, b.trajectory)
    np.testing.assert_array_equal(again.phases["youthful"].phase.times, ks.phases["youthful"].phase.times)

    old = KernelSet(ks.classes, ks.posture_variance_ratio, ks.info, ks.classifier)  # no phase part
    loaded = KernelSet.from_bytes(_as_format(old.to_bytes(), "fpca-kernel-set/2"))
    assert loaded.digest == old.digest != ks.digest  # the phase part is in the digest, absent it changes nothing
    assert loaded.phases == {} and "warp" not in loaded.objectives
    planner = ClassPlanner.of(loaded, "youthful")
    task = reach_task(trial)
    result = planner.plan(PlanRequest(trial.n_frames, task.constraints, frame_rate=trial.frame_rate))
    assert result.max_residual <= 1e-8
    with pytest.raises(InputError, match="no amplitude-phase kernels"):
        planner.plan(_task_request(trial))
