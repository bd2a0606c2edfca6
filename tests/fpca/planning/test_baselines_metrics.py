"""Baselines (linear, cubic, quintic through start/via/end) and the metrics that judge generated trajectories.

Synthetic math only: closed forms of the polynomials, of minimum-jerk speed and jerk, and of simple paths.
"""

from __future__ import annotations

from collections.abc import Callable

import numpy as np
import pytest
from scipy.integrate import simpson

from fpca.arrays import FloatArray
from fpca.errors import InputError
from fpca.planning.baselines import (
    BASELINES,
    baseline,
    cubic_trajectory,
    linear_trajectory,
    quintic_trajectory,
)
from fpca.planning.metrics import (
    finite_velocity,
    hand_rmse,
    jerk_cost,
    max_hand_height_frame,
    path_straightness,
    rmse,
    sse,
    velocity_profile,
)

RATE = 100.0  # Hz
FRAMES = [0, 37, 90, 140]  # start, two via points, end
POSES = np.array([[0.3, -1.0, 0.0], [1.2, 0.5, -0.4], [0.9, 0.5, 0.8], [-0.2, 1.1, 0.1]])  # rad
N_FRAMES = 141


def _min_jerk(s: FloatArray) -> FloatArray:
    return 10 * s**3 - 15 * s**4 + 6 * s**5


# --------------------------------------------------------------------------------------------- baselines


@pytest.mark.parametrize("name", BASELINES)
def test_baselines_pass_exactly_through_start_via_and_end_poses(name: str) -> None:
    traj = baseline(name, FRAMES, POSES, N_FRAMES)
    assert traj.shape == (N_FRAMES, 3)
    np.testing.assert_array_equal(traj[FRAMES], POSES)


def test_linear_baseline_is_straight_between_knots() -> None:
    traj = linear_trajectory(FRAMES, POSES, N_FRAMES)
    for dof in range(3):
        np.testing.assert_allclose(traj[:, dof], np.interp(np.arange(N_FRAMES), FRAMES, POSES[:, dof]), atol=1e-14)
    # Within each segment the second difference vanishes; the kinks sit only at the via frames.
    second = np.abs(np.diff(traj, n=2, axis=0)).max(axis=1)
    kinks = np.flatnonzero(second > 1e-12) + 1
    assert kinks.tolist() == FRAMES[1:-1]


def test_cubic_segment_is_smoothstep_with_zero_knot_velocity() -> None:
    n, d = 81, np.array([0.5, -1.5])
    traj = cubic_trajectory([0, n - 1], np.vstack([np.zeros(2), d]), n)
    s = np.linspace(0.0, 1.0, n)
    np.testing.assert_allclose(traj, np.outer(3 * s**2 - 2 * s**3, d), atol=1e-14)
    velocity = cubic_trajectory([0, n - 1], np.vstack([np.zeros(2), d]), n, derivative=1, frame_rate=RATE)
    duration = (n - 1) / RATE
    np.testing.assert_allclose(velocity, np.outer(6 * (s - s**2) / duration, d), atol=1e-12)
    np.testing.assert_allclose(velocity[[0, -1]], 0.0, atol=1e-9)


def test_quintic_segment_is_minimum_jerk_with_zero_knot_velocity_and_acceleration() -> None:
    n, d = 101, np.array([0.7, -0.2, 1.3])
    traj = quintic_trajectory([0, n - 1], [np.zeros(3), d], n)
    s = np.linspace(0.0, 1.0, n)
    np.testing.assert_allclose(traj, np.outer(_min_jerk(s), d), atol=1e-14)
    duration = (n - 1) / RATE
    velocity = quintic_trajectory([0, n - 1], [np.zeros(3), d], n, derivative=1, frame_rate=RATE)
    np.testing.assert_allclose(velocity, np.outer(30 * (s**2 - 2 * s**3 + s**4) / duration, d), atol=1e-12)
    acceleration = quintic_trajectory([0, n - 1], [np.zeros(3), d], n, derivative=2, frame_rate=RATE)
    np.testing.assert_allclose(acceleration, np.outer(60 * (s - 3 * s**2 + 2 * s**3) / duration**2, d), atol=1e-10)
    np.testing.assert_allclose(velocity[[0, -1]], 0.0, atol=1e-9)
    np.testing.assert_allclose(acceleration[[0, -1]], 0.0, atol=1e-9)


@pytest.mark.parametrize(("make", "share"), [(cubic_trajectory, 0.12), (quintic_trajectory, 0.02)])
def test_via_point_baselines_stop_at_every_knot(make: Callable[..., np.ndarray], share: float) -> None:
    """Piecewise: the cubic and quintic come to rest at the via frames too. One frame either side of a knot
    the finite-difference speed is a small share of the peak (measured 10 % cubic, 1.4 % quintic: the cubic
    leaves a knot with nonzero acceleration, the quintic with zero)."""
    velocity = make(FRAMES, POSES, N_FRAMES, derivative=1, frame_rate=RATE)
    np.testing.assert_allclose(velocity[FRAMES], 0.0, atol=1e-9)
    near = np.abs(finite_velocity(make(FRAMES, POSES, N_FRAMES), RATE)[[36, 38, 89, 91]]).max()
    assert near < share * np.abs(velocity).max()


def test_cubic_with_knot_velocities_reproduces_a_cubic_polynomial() -> None:
    t = np.arange(61) / RATE
    coef = np.array([0.2, -1.0, 3.0, -7.0])  # rad, rad/s, rad/s^2, rad/s^3
    x = np.polynomial.polynomial.polyval(t, coef)
    v = np.polynomial.polynomial.polyval(t, np.polynomial.polynomial.polyder(coef))
    knots = [0, 25, 60]
    traj = cubic_trajectory(knots, x[knots, None], 61, velocities=v[knots, None], frame_rate=RATE)
    np.testing.assert_allclose(traj[:, 0], x, atol=1e-13)
    velocity = cubic_trajectory(knots, x[knots, None], 61, velocities=v[knots, None], derivative=1, frame_rate=RATE)
    np.testing.assert_allclose(velocity[:, 0], v, atol=1e-11)


def test_quintic_with_knot_velocities_and_accelerations_reproduces_a_quintic_polynomial() -> None:
    t = np.arange(81) / RATE
    coef = np.array([0.1, 0.5, -2.0, 4.0, -6.0, 3.0])
    x = np.polynomial.polynomial.polyval(t, coef)
    v = np.polynomial.polynomial.polyval(t, np.polynomial.polynomial.polyder(coef))
    a = np.polynomial.polynomial.polyval(t, np.polynomial.polynomial.polyder(coef, 2))
    knots = [0, 30, 80]
    traj = quintic_trajectory(
        knots, x[knots, None], 81, velocities=v[knots, None], accelerations=a[knots, None], frame_rate=RATE
    )
    np.testing.assert_allclose(traj[:, 0], x, atol=1e-13)


def test_minimum_jerk_peak_speed_is_at_the_segment_middle() -> None:
    traj = quintic_trajectory([0, 120], [[0.0, 0.0], [1.0, -0.5]], 121)
    profile = velocity_profile(traj, RATE)
    assert profile.peak_time_fraction == 0.5
    assert abs(profile.skewness) < 1e-9
    # Peak of d (30 s^2 (1 - s)^2) / T at s = 1/2 is 1.875 |d| / T; central differences are within 0.1 %.
    assert profile.peak_speed == pytest.approx(1.875 * np.hypot(1.0, 0.5) / 1.2, rel=1e-3)


@pytest.mark.parametrize(
    ("frames", "poses", "n_frames", "field"),
    [
        ([0, 50, 40, 100], np.zeros((4, 2)), 101, "frames"),  # not increasing
        ([0, 50, 50, 100], np.zeros((4, 2)), 101, "frames"),  # repeated frame
        ([5, 50, 100], np.zeros((3, 2)), 101, "frames"),  # not starting at 0
        ([0, 50, 99], np.zeros((3, 2)), 101, "frames"),  # not ending at n_frames - 1
        ([0, 50.5, 100], np.zeros((3, 2)), 101, "frames"),  # not integer
        ([100], np.zeros((1, 2)), 101, "frames"),  # one knot
        ([0, 50, 100], np.zeros((2, 2)), 101, "poses"),  # rows do not match frames
        ([0, 50, 100], np.zeros(3), 101, "poses"),  # 1-D poses
        ([0, 50, 100], [[0.0, 1.0], [np.nan, 0.0], [1.0, 1.0]], 101, "poses"),  # NaN
        ([0, 1], np.zeros((2, 2)), 1, "n_frames"),
    ],
)
@pytest.mark.parametrize("name", BASELINES)
def test_baselines_reject_bad_constraints(name: str, frames: list[float], poses: object, n_frames: int,
                                          field: str) -> None:
    with pytest.raises(InputError) as caught:
        baseline(name, frames, poses, n_frames)  # type: ignore[arg-type]
    assert caught.value.field == field


def test_baselines_reject_per_second_inputs_without_a_frame_rate_and_unknown_names() -> None:
    with pytest.raises(InputError, match="frame_rate"):
        cubic_trajectory([0, 10], np.zeros((2, 1)), 11, velocities=np.ones((2, 1)))
    with pytest.raises(InputError, match="frame_rate"):
        quintic_trajectory([0, 10], np.zeros((2, 1)), 11, derivative=1)
    with pytest.raises(InputError, match="shape of poses"):
        quintic_trajectory([0, 10], np.zeros((2, 1)), 11, accelerations=np.zeros((2, 2)), frame_rate=RATE)
    with pytest.raises(InputError, match="unknown baseline"):
        baseline("spline", [0, 10], np.zeros((2, 1)), 11)


# --------------------------------------------------------------------------------------------- metrics


def test_finite_velocity_is_central_inside_and_one_sided_at_the_ends() -> None:
    t = np.arange(11) / RATE
    x = np.column_stack([t**2, 3 * t])  # central differences are exact for a parabola
    velocity = finite_velocity(x, RATE)
    np.testing.assert_allclose(velocity[1:-1, 0], 2 * t[1:-1], atol=1e-12)
    np.testing.assert_allclose(velocity[:, 1], 3.0, atol=1e-12)
    np.testing.assert_allclose(velocity[[0, -1], 0], [(x[1, 0] - x[0, 0]) * RATE, (x[-1, 0] - x[-2, 0]) * RATE])


def test_sse_per_dof_sums_to_the_total_and_rmse_matches() -> None:
    rng = np.random.default_rng(3)
    reference = rng.normal(size=(50, 4))
    generated = reference + np.array([0.1, -0.2, 0.0, 0.3])
    per_dof, total = sse(generated, reference)
    np.testing.assert_allclose(per_dof, 50 * np.array([0.01, 0.04, 0.0, 0.09]), rtol=1e-12)
    assert total == pytest.approx(per_dof.sum(), rel=1e-15)
    error = rmse(generated, reference)
    np.testing.assert_allclose(error.per_dof, [0.1, 0.2, 0.0, 0.3], rtol=1e-12)
    assert error.total == pytest.approx(np.sqrt(0.14 / 4), rel=1e-12)
    with pytest.raises(InputError, match="differ in shape"):
        sse(generated[:-1], reference)


def test_velocity_profile_of_an_early_peak_has_positive_skew() -> None:
    """Speed proportional to s (1 - s)^3, a Beta(2, 4) density: peak at s = 1/4, skewness 4 sqrt(7) / (8 sqrt(8))
    = 0.4677. Its mirror image peaks at 3/4 with the opposite sign."""
    s = np.linspace(0.0, 1.0, 401)
    distance = s**2 / 2 - s**3 + 3 * s**4 / 4 - s**5 / 5  # the integral of s (1 - s)^3
    direction = np.array([0.6, 0.0, -0.8])
    early = velocity_profile(np.outer(distance, direction), RATE)
    expected = 4 * np.sqrt(7) / (8 * np.sqrt(8))
    assert early.peak_time_fraction == pytest.approx(0.25, abs=1 / 400)
    assert early.skewness == pytest.approx(expected, abs=0.005)
    late = velocity_profile(np.outer(distance[::-1], direction), RATE)
    assert late.peak_time_fraction == pytest.approx(0.75, abs=1 / 400)
    assert late.skewness == pytest.approx(-expected, abs=0.005)
    with pytest.raises(InputError, match="does not move"):
        velocity_profile(np.zeros((10, 3)), RATE)


def test_jerk_cost_of_minimum_jerk_move_is_720_d2_over_t5() -> None:
    """The constant: jerk of d (10 s^3 - 15 s^4 + 6 s^5) is 60 d (1 - 6 s + 6 s^2) / T^3, whose square integrates
    to 3600 d^2 / T^5 * 1/5 = 720 d^2 / T^5. Checked here on the analytic jerk, then the finite-difference
    estimate against it (0.2 % at 121 frames)."""
    d, n = np.array([0.8, -0.3]), 121
    duration = (n - 1) / RATE
    closed_form = 720 * float(d @ d) / duration**5
    analytic_jerk = quintic_trajectory([0, n - 1], [np.zeros(2), d], n, derivative=3, frame_rate=RATE)
    integral = simpson(np.sum(analytic_jerk**2, axis=1), dx=1 / RATE)
    assert integral == pytest.approx(closed_form, rel=1e-6)
    traj = quintic_trajectory([0, n - 1], [np.zeros(2), d], n)
    assert jerk_cost(traj, RATE) == pytest.approx(closed_form, rel=2e-3)
    assert jerk_cost(linear_trajectory([0, n - 1], [np.zeros(2), d], n), RATE) == pytest.approx(0.0, abs=1e-9)


def test_jerk_cost_of_a_quartic_is_192_t3() -> None:
    """x = t^4 has jerk 24 t, whose square integrates over [0, T] to 192 T^3; its third differences are exactly
    that jerk at the half frames, so only the trapezoid rule errs (about 1 / (2 (n - 1)^2), 5e-5 at 101 frames).
    Unlike a rest-to-rest move the jerk is not symmetric in time, so it tests where the jerk samples sit."""
    n = 101
    t = np.arange(n) / RATE
    assert jerk_cost(t**4, RATE) == pytest.approx(192 * t[-1] ** 3, rel=2e-4)
    assert jerk_cost(np.column_stack([t**4, -2 * t**4]), RATE) == pytest.approx(5 * 192 * t[-1] ** 3, rel=2e-4)


def test_jerk_cost_accepts_the_minimum_of_four_frames() -> None:
    """Four frames of x = i^3 (1 Hz) give one third difference, 6 = the exact jerk, held over the 3 s: 36 * 3."""
    assert jerk_cost(np.arange(4.0) ** 3, 1.0) == pytest.approx(108.0, rel=1e-12)
    with pytest.raises(InputError, match="n_frames >= 4"):
        jerk_cost(np.arange(3.0) ** 3, 1.0)


def test_path_straightness_is_one_for_a_line_and_a_half_for_a_circle() -> None:
    s = np.linspace(0.0, 1.0, 50)[:, None]
    line = np.array([10.0, -5.0, 2.0]) + s**2 * np.array([1.0, 2.0, -3.0])
    assert path_straightness(line) == pytest.approx(1.0, abs=1e-12)
    angle = np.linspace(0.0, 2 * np.pi, 200, endpoint=False)
    circle = np.column_stack([np.cos(angle), np.sin(angle), np.zeros_like(angle)])
    assert path_straightness(circle) == pytest.approx(0.5, abs=1e-12)
    with pytest.raises(InputError, match="do not move"):
        path_straightness(np.ones((5, 3)))


def test_hand_rmse_of_a_shifted_copy_is_the_shift() -> None:
    rng = np.random.default_rng(0)
    path = rng.normal(size=(40, 3))
    shift = np.array([3.0, -4.0, 12.0])  # length 13
    assert hand_rmse(path + shift, path) == pytest.approx(13.0, rel=1e-12)
    with pytest.raises(InputError, match="shape"):
        hand_rmse(path[:, :2], path[:, :2])


def test_max_hand_height_frame_follows_the_up_axis() -> None:
    s = np.linspace(0.0, 1.0, 31)
    points = np.column_stack([s, np.sin(np.pi * s), 1 - s])
    assert max_hand_height_frame(points, up_axis=1) == 15
    assert max_hand_height_frame(points, up_axis=2) == 0
    with pytest.raises(InputError, match="up_axis"):
        max_hand_height_frame(points, up_axis=3)
