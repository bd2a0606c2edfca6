"""The warp planner's edges: which constraint gives the via time, and landmark frames outside the motion
refused with the range they must lie in. Kernels of 8 real normal raises (a few seconds)."""

from __future__ import annotations

from pathlib import Path

import numpy as np
import pytest

from fpca.datasets.bandai import list_bandai
from fpca.errors import InputError
from fpca.io.arm import read_arm_trial
from fpca.kernel_build import BuildConfig, class_phase_kernels
from fpca.motion import MotionSet
from fpca.planning import PlanRequest
from fpca.planning.constraints import acceleration, position, velocity
from fpca.planning.warp_planner import WarpPlanner, request_via_time
from fpca.registration.phase import PhaseKernels

N = 101
POSE = [0.1, -0.5, -1.1, 0.4]


def test_only_a_position_inside_the_motion_gives_the_via_time() -> None:
    ends = [position(POSE, frame=0), position(POSE, frame=N - 1)]
    # velocity and acceleration constraints inside the motion do not pin the via landmark
    request = PlanRequest(N, (*ends, velocity([0.0] * 4, frame=30), acceleration([0.0] * 4, frame=70),
                              position(POSE, frame=50)), objective="warp")
    assert request_via_time(request) == pytest.approx(0.5)
    assert request_via_time(PlanRequest(N, (*ends, velocity([0.0] * 4, frame=30)), objective="warp")) is None
    two = PlanRequest(N, (*ends, position(POSE, frame=30), position(POSE, frame=60)), objective="warp")
    assert request_via_time(two) is None  # two via positions: none is "the" via


@pytest.fixture(scope="module")
def phase_kernels(data_root: Path) -> PhaseKernels:
    files = list_bandai(data_root, styles=["normal"])[:8]
    trials = MotionSet(read_arm_trial(str(f.path), label=f.style) for f in files)
    return class_phase_kernels(trials, "normal", BuildConfig())


@pytest.mark.parametrize("frame", [0, N - 1, -3.0, N + 0.5])
def test_a_landmark_frame_outside_the_motion_is_refused_naming_its_range(phase_kernels: PhaseKernels,
                                                                         frame: float) -> None:
    planner = WarpPlanner(phase_kernels.amplitude, phase_kernels.phase)
    request = PlanRequest(N, (position(POSE, frame=0), position(POSE, frame=N - 1)), objective="warp")
    with pytest.raises(InputError, match=rf"strictly inside 0\.\.{N - 1}$") as caught:
        planner.warp_for(request, {"peak": frame})
    assert caught.value.field == "landmarks"
    warp = planner.warp_for(request, {"peak": 40.0})  # inside: accepted, and the warp goes through it
    assert np.isfinite(warp(np.linspace(0.0, 1.0, 5))).all()


def test_the_objective_is_compared_by_value_and_the_prior_settings_by_keyword(phase_kernels: PhaseKernels) -> None:
    planner = WarpPlanner(phase_kernels.amplitude, phase_kernels.phase)
    objective = "".join(["wa", "rp"])  # an equal string that is not the interned literal (as parsed from JSON)
    result = planner.plan(PlanRequest(N, (position(POSE, frame=0),), objective=objective))
    assert result.trajectory.shape == (N, 4)
    np.testing.assert_allclose(result.trajectory[0], POSE, atol=1e-8)
    with pytest.raises(TypeError):
        WarpPlanner(phase_kernels.amplitude, phase_kernels.phase, 0.2)  # type: ignore[call-arg]
