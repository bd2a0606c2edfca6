"""The planner on kernels learned from real raises: constraints met exactly, limits on every frame, the
ProMP equivalence of the Gaussian-prior objective, and a specific error for every kind of bad request."""

from __future__ import annotations

from pathlib import Path

import numpy as np
import pytest

from fpca.datasets.bandai import load_bandai
from fpca.errors import InputError
from fpca.motion_kernels import ClassKernels, MotionKernels
from fpca.planning.constraints import (
    Constraint,
    PlanError,
    PlanRequest,
    PlanResult,
    acceleration,
    position,
    velocity,
)
from fpca.planning.planner import Planner
from fpca.planning.prior import score_prior
from fpca.preprocess import length_normalise

EQ_TOL = 1e-8  # every equality constraint, in rad, rad/s, rad/s^2
LIMIT_TOL = 1e-9  # joint limits on every frame, rad




def _sampled(kernels: ClassKernels, n_frames: int, seed: int) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """A motion whose scores lie inside the class's score region: (scores, positions, velocities per tau)."""
    rng = np.random.default_rng(seed)
    s = rng.uniform(kernels.score_min, kernels.score_max)
    t = np.linspace(0, 1, n_frames)
    return s, kernels.trajectories(s, t), kernels.trajectories(s, t, deriv=1)


def _assert_constraints_met(result: PlanResult, request: PlanRequest) -> None:
    assert result.max_residual <= EQ_TOL
    for con in request.constraints:
        if con.frame is None:
            continue
        series = {"position": result.trajectory, "velocity": result.velocities,
                  "acceleration": result.accelerations}[con.kind]
        free = np.isnan(con.values)
        np.testing.assert_allclose(series[con.frame][~free], con.values[~free], atol=EQ_TOL, rtol=0)


def test_plan_meets_start_via_end_position_velocity_and_acceleration(planner: Planner, kernels: ClassKernels) -> None:
    _, x, _ = _sampled(kernels, 90, seed=0)
    zero = np.zeros(4)
    request = PlanRequest(90, (position(x[0], 0, "start"), position(x[40], 40, "via"), position(x[-1], 89, "end"),
                               velocity(zero, 0), velocity(zero, 40), velocity(zero, 89),
                               acceleration(zero, 0), acceleration(zero, 89)), frame_rate=30.0, score_bounds=False)
    for objective in ("velocity", "map", "mix"):
        result = planner.plan(PlanRequest(**{**request.__dict__, "objective": objective}))
        assert result.method == "closed-form" and result.status == "solved"
        _assert_constraints_met(result, request)
        assert len(result.residuals) == 8 * 4


def test_numpy_integer_frames_are_frames(planner: Planner, kernels: ClassKernels) -> None:
    _, x, _ = _sampled(kernels, 60, seed=1)
    numpy_frames = (position(x[0], np.int64(0)), position(x[-1], np.intp(59)))  # type: ignore[arg-type]  # on purpose
    result = planner.plan(PlanRequest(60, numpy_frames, frame_rate=30.0))
    _assert_constraints_met(result, PlanRequest(60, (position(x[0], 0), position(x[-1], 59)), frame_rate=30.0))


def test_constraint_between_frames_and_partial_joints(planner: Planner, kernels: ClassKernels) -> None:
    _, x, _ = _sampled(kernels, 60, seed=1)
    target = np.array([x[30, 0], np.nan, np.nan, x[30, 3]])
    request = PlanRequest(60, (position(x[0], 0), Constraint("position", target, time=0.377, name="mid"),
                               position(x[-1], 59)), frame_rate=30.0, score_bounds=False)
    result = planner.plan(request)
    mid = [r for r in result.residuals if r.constraint == "mid"]
    assert [r.joint for r in mid] == [kernels.dof_names[0], kernels.dof_names[3]]
    assert max(r.residual for r in mid) <= EQ_TOL
    assert mid[0].frame == pytest.approx(0.377 * 59)


def test_a_constraint_within_the_first_half_frame_is_met_at_its_own_time(planner: Planner,
                                                                        kernels: ClassKernels) -> None:
    """Frame 0.3 is not frame 0: the plan's curve, evaluated by the kernels at that normalised time, must take the
    value (to EQ_TOL)."""
    s, _, _ = _sampled(kernels, 60, seed=3)
    early = 0.3 / 59
    target = kernels.trajectories(s, np.array([early]))[0] + 0.05
    end = kernels.trajectories(s, np.array([1.0]))[0]
    request = PlanRequest(60, (Constraint("position", target, time=early, name="early"), position(end, 59)),
                          frame_rate=30.0, score_bounds=False, objective="map")
    result = planner.plan(request)
    np.testing.assert_allclose(kernels.trajectories(result.weights, np.array([early, 1.0])), [target, end],
                               atol=EQ_TOL, rtol=0)
    assert [r.frame for r in result.residuals][:1] == [pytest.approx(0.3)]


@pytest.mark.parametrize("seed", range(12))
def test_randomized_constraints_inside_the_score_region_are_met_within_limits(planner: Planner,
                                                                              kernels: ClassKernels, seed: int) -> None:
    rng = np.random.default_rng(100 + seed)
    n = int(rng.integers(40, 160))
    _, x, v_tau = _sampled(kernels, n, seed)
    rate = float(rng.uniform(20, 60))
    v = v_tau / ((n - 1) / rate)
    frames = sorted({0, n - 1, *rng.integers(1, n - 1, size=2).tolist()})
    cons = [position(x[f], f, f"p{f}") for f in frames] + [velocity(v[f], f, f"v{f}") for f in frames[:2]]
    lo, hi = x.min(axis=0), x.max(axis=0)
    margin = 0.02 * (hi - lo)
    limits = np.column_stack([lo - margin, hi + margin])
    request = PlanRequest(n, tuple(cons), frame_rate=rate, joint_limits=limits, score_bounds=True,
                          objective=("velocity", "map")[seed % 2])
    result = planner.plan(request)
    _assert_constraints_met(result, request)
    _assert_within(result.trajectory, limits)
    assert np.all(result.weights >= kernels.score_min - 1e-7) and np.all(result.weights <= kernels.score_max + 1e-7)


def test_active_joint_limits_are_met_on_every_frame(planner: Planner, kernels: ClassKernels) -> None:
    _, x, _ = _sampled(kernels, 120, seed=3)
    zero = np.zeros(4)
    free = planner.plan(PlanRequest(120, (position(x[0], 0), position(x[60], 60), position(x[-1], 119),
                                          velocity(zero, 0), velocity(zero, 119)), frame_rate=30.0,
                                    score_bounds=False))
    # Limits that cut into the unconstrained plan but leave the constrained poses inside.
    lo = np.minimum(free.trajectory.min(axis=0) + 0.3 * np.ptp(free.trajectory, axis=0), x[[0, 60, -1]].min(axis=0))
    hi = np.maximum(free.trajectory.max(axis=0) - 0.1 * np.ptp(free.trajectory, axis=0), x[[0, 60, -1]].max(axis=0))
    limits = np.column_stack([lo - 1e-3, hi + 1e-3])
    request = PlanRequest(120, free_request_constraints(x, zero), frame_rate=30.0, joint_limits=limits,
                          score_bounds=False, limit_stride=10)
    result = planner.plan(request)
    assert result.method in ("active-set", "piqp")
    _assert_constraints_met(result, request)
    _assert_within(result.trajectory, limits)
    assert np.any(np.isclose(result.trajectory, limits[:, 0], atol=1e-6) | np.isclose(result.trajectory, limits[:, 1],
                                                                                      atol=1e-6))  # active


def _assert_within(trajectory: np.ndarray, limits: np.ndarray) -> None:
    assert np.all(trajectory >= limits[:, 0] - LIMIT_TOL) and np.all(trajectory <= limits[:, 1] + LIMIT_TOL)


def free_request_constraints(x: np.ndarray, zero: np.ndarray) -> tuple[Constraint, ...]:
    return (position(x[0], 0), position(x[60], 60), position(x[-1], 119), velocity(zero, 0), velocity(zero, 119))


def test_velocity_limits_are_met_on_every_frame(planner: Planner, kernels: ClassKernels) -> None:
    _, x, _ = _sampled(kernels, 80, seed=5)
    base = PlanRequest(80, (position(x[0], 0), position(x[-1], 79)), frame_rate=30.0, score_bounds=False)
    free = planner.plan(base)
    vmax = 0.8 * np.abs(free.velocities).max(axis=0)
    result = planner.plan(PlanRequest(**{**base.__dict__, "velocity_limits": vmax}))
    assert result.method in ("active-set", "piqp")
    assert np.all(np.abs(result.velocities) <= vmax + 1e-7)
    _assert_constraints_met(result, base)


def test_gaussian_prior_plan_equals_closed_form_gaussian_conditioning(planner: Planner, kernels: ClassKernels) -> None:
    """With position constraints only, the most likely scores under N(c, Sigma) that meet them are the
    Gaussian conditioning of the scores (the ProMP equivalence), computed here without the planner, for a
    covariance made up here (not the planner's own prior)."""
    n = 75
    t = np.linspace(0, 1, n)
    c = kernels.centroid.reshape(-1)
    rng = np.random.default_rng(11)
    root = rng.normal(size=(c.size, c.size)) * 0.3 + np.diag(rng.uniform(0.5, 2.0, c.size))
    sigma = root @ root.T * np.mean(kernels.eigenvalues)
    base = kernels.trajectories(c.reshape(kernels.centroid.shape), t)
    # Columns of the linear map scores -> trajectory, by evaluating unit changes of each score.
    basis = np.stack([kernels.trajectories((c + e).reshape(kernels.centroid.shape), t) - base
                      for e in np.eye(c.size)], axis=-1)  # (n, n_dof, n_var)
    _, x, _ = _sampled(kernels, n, seed=7)
    frames = [0, 20, 41, 74]
    A = basis[frames].reshape(-1, c.size)
    b = x[frames].reshape(-1) - base[frames].reshape(-1)
    w_conditioned = c + sigma @ A.T @ np.linalg.solve(A @ sigma @ A.T, b)
    request = PlanRequest(n, tuple(position(x[f], f) for f in frames), frame_rate=30.0, objective="map",
                          score_bounds=False)
    result = Planner(kernels, covariance=sigma).plan(request)
    np.testing.assert_allclose(result.weights.reshape(-1), w_conditioned, atol=1e-8 * np.abs(w_conditioned).max())
    np.testing.assert_allclose(result.trajectory, base + basis @ (w_conditioned - c), atol=1e-8)
    # The default prior is score_prior's (checked by hand in test_prior.py) with its default shrinkage.
    default = planner.plan(request)
    np.testing.assert_allclose(default.weights, Planner(kernels, covariance=score_prior(kernels, 0.1, 0.1))
                               .plan(request).weights, atol=1e-10)
    assert not np.allclose(default.weights, Planner(kernels, covariance=score_prior(kernels, 0.0, 0.1))
                           .plan(request).weights, atol=1e-6)


def test_the_unconstrained_plan_is_the_class_mean_motion(planner: Planner, kernels: ClassKernels,
                                                          trials: np.ndarray) -> None:
    """No constraints: the most likely scores are the class centroid, and the motion is the mean of the class's
    trials (up to the smoothing of the curves: measured 0.002 rad)."""
    result = planner.plan(PlanRequest(75, (), frame_rate=30.0, score_bounds=False, objective="map"))
    np.testing.assert_allclose(result.weights, kernels.scores.mean(axis=0), atol=1e-12)
    np.testing.assert_allclose(result.trajectory, trials.mean(axis=0), atol=0.01)
    np.testing.assert_allclose(planner.mean_trajectory(75), trials.mean(axis=0), atol=0.01)
    assert result.method == "closed-form" and result.residuals == ()


def _energies(result: PlanResult, kernels: ClassKernels, mean: np.ndarray) -> tuple[float, float]:
    """(velocity-shape energy: squared frame differences of the deviation from the mean motion; prior energy:
    the Mahalanobis norm of the scores' deviation from the centroid under score_prior)."""
    deviation = result.trajectory - mean
    dw = (result.weights - kernels.centroid).reshape(-1)
    return float(np.sum(np.diff(deviation, axis=0) ** 2)), float(dw @ np.linalg.solve(score_prior(kernels), dw))


def test_mix_weights_trade_velocity_shape_against_likelihood(planner: Planner, kernels: ClassKernels) -> None:
    """``mix`` minimises w_v * (velocity shape) + w_p * (prior): the ends are the two pure objectives, only the
    ratio counts, and a larger prior weight gives a more likely plan with a worse velocity shape."""
    _, x, _ = _sampled(kernels, 80, seed=9)
    zero = np.zeros(4)
    base = PlanRequest(80, (position(x[0], 0), position(x[30], 30), position(x[-1], 79), velocity(zero, 0)),
                       frame_rate=30.0, score_bounds=False)

    def plan(objective: str, weights: tuple[float, float] = (1.0, 1.0)) -> PlanResult:
        return planner.plan(PlanRequest(**{**base.__dict__, "objective": objective, "weights": weights}))

    np.testing.assert_allclose(plan("mix", (1.0, 0.0)).trajectory, plan("velocity").trajectory, atol=1e-9)
    np.testing.assert_allclose(plan("mix", (0.0, 1.0)).trajectory, plan("map").trajectory, atol=1e-9)
    np.testing.assert_allclose(plan("mix", (2.0, 20.0)).trajectory, plan("mix", (1.0, 10.0)).trajectory, atol=1e-9)
    mean = planner.mean_trajectory(80)
    energies = [_energies(plan("mix", (1.0, p)), kernels, mean) for p in (0.01, 0.1, 1.0, 10.0, 100.0)]
    velocity_energy, prior_energy = np.array(energies).T
    assert np.all(np.diff(velocity_energy) > 0), velocity_energy
    assert np.all(np.diff(prior_energy) < 0), prior_energy
    v_only, p_only = _energies(plan("velocity"), kernels, mean), _energies(plan("map"), kernels, mean)
    assert v_only[0] <= velocity_energy.min() and p_only[1] <= prior_energy.min()
    for r in (plan("mix", (1.0, 10.0)), plan("velocity"), plan("map")):
        _assert_constraints_met(r, base)


def test_mix_is_the_weighted_sum_of_both_objectives_each_at_unit_mean_curvature(kernels: ClassKernels) -> None:
    """The module docstring: on z = D^-1 (w - c), D = sqrt(diag(Sigma)), the velocity shape is ||diff(J z)||^2 and
    the prior z' D Sigma^-1 D z, and a mix weights the two after scaling each Hessian to unit mean diagonal.
    Built here from kernels.trajectories (not the planner's matrices) for a covariance made up here, and
    solved as min z'Hz s.t. A z = b; agreement to 1e-7 rad (the ridge, 1e-8, is included)."""
    n, frames = 80, [0, 30, 79]
    t = np.linspace(0, 1, n)
    c = kernels.centroid.reshape(-1)
    rng = np.random.default_rng(5)
    root = rng.normal(size=(c.size, c.size)) * 0.3 + np.diag(rng.uniform(0.5, 2.0, c.size))
    sigma = root @ root.T * np.mean(kernels.eigenvalues)
    D = np.sqrt(np.diag(sigma))
    base = kernels.trajectories(c.reshape(kernels.centroid.shape), t)
    basis = np.stack([kernels.trajectories((c + e).reshape(kernels.centroid.shape), t) - base
                      for e in np.eye(c.size)], axis=-1) * D  # (n, n_dof, n_var): z -> trajectory
    dB = np.diff(basis, axis=0).reshape(-1, c.size)
    velocity_shape = dB.T @ dB / np.mean(np.diag(dB.T @ dB)) + 1e-8 * np.eye(c.size)
    prior = D[:, None] * np.linalg.inv(sigma) * D[None, :]
    prior /= np.mean(np.diag(prior))
    _, x, _ = _sampled(kernels, n, seed=9)
    A = basis[frames].reshape(-1, c.size)
    b = (x[frames] - base[frames]).reshape(-1)
    planner = Planner(kernels, covariance=sigma)
    for weights in ((1.0, 1.0), (1.0, 10.0)):
        H = weights[0] * velocity_shape + weights[1] * prior
        HiAt = np.linalg.solve(H, A.T)
        z = HiAt @ np.linalg.solve(A @ HiAt, b)
        request = PlanRequest(n, tuple(position(x[f], f) for f in frames), frame_rate=30.0, objective="mix",
                              weights=weights, score_bounds=False)
        np.testing.assert_allclose(planner.plan(request).trajectory, base + basis @ z, atol=1e-7, rtol=0)


def test_both_hessians_have_unit_mean_diagonal(planner: Planner) -> None:
    # "each term scaled to unit mean curvature" (module docstring): trace n_var for both, to rounding.
    assert np.mean(np.diag(planner.precision)) == pytest.approx(1.0, rel=1e-12)
    assert np.trace(planner.grid(70).H_velocity) == pytest.approx(planner.n_var, rel=1e-12)


@pytest.mark.parametrize("solver", ["active-set", "piqp"])
def test_joint_limits_hold_on_unconstrained_frames_including_the_last(kernels: ClassKernels, solver: str,
                                                                      monkeypatch: pytest.MonkeyPatch) -> None:
    """The end is left free; the free plan leaves the limit on the last frame only: the plan must move it back."""
    if solver == "piqp":
        monkeypatch.setattr("fpca.planning.planner.dual_active_set", lambda *args, **kwargs: None)
    planner = Planner(kernels)
    n, checked = 80, 0
    for seed in range(8):
        _, x, v_tau = _sampled(kernels, n, seed)
        cons = (position(x[0], 0, "start"), position(x[40], 40, "mid"), velocity(v_tau[40] / ((n - 1) / 30), 40))
        free = planner.plan(PlanRequest(n, cons, frame_rate=30.0, score_bounds=False)).trajectory
        for d in range(4):
            before = free[:-1, d]
            if free[-1, d] >= before.min():  # the last frame is not this joint's lowest
                continue
            limits = np.column_stack([free.min(axis=0) - 1.0, free.max(axis=0) + 1.0])
            limits[d, 0] = (free[-1, d] + before.min()) / 2  # only the last frame is below it
            request = PlanRequest(n, cons, frame_rate=30.0, score_bounds=False, joint_limits=limits, limit_stride=7)
            result = planner.plan(request)
            assert result.method == solver
            _assert_constraints_met(result, request)
            _assert_within(result.trajectory, limits)
            assert result.trajectory[-1, d] == pytest.approx(limits[d, 0], abs=1e-6)  # active on the last frame
            checked += 1
    assert checked >= 3


# ------------------------------------------------------------------------------------------- errors


def test_position_outside_joint_limits_names_the_constraint(planner: Planner, kernels: ClassKernels) -> None:
    _, x, _ = _sampled(kernels, 50, seed=2)
    limits = np.column_stack([x.min(axis=0), x.max(axis=0)])
    bad = x[25].copy()
    bad[2] = limits[2, 1] + 0.5
    with pytest.raises(PlanError, match=r"'via'.*shoulder_z_right = .* outside its joint limits") as info:
        planner.plan(PlanRequest(50, (position(x[0], 0), position(bad, 25, "via")), frame_rate=30.0,
                                 joint_limits=limits))
    assert info.value.constraint == "via"


def test_contradictory_constraints_name_both(planner: Planner, kernels: ClassKernels) -> None:
    _, x, _ = _sampled(kernels, 50, seed=2)
    other = x[10] + 0.1
    with pytest.raises(PlanError, match=r"constraints 'a' and 'b' contradict each other: position of "):
        planner.plan(PlanRequest(50, (position(x[10], 10, "a"), position(other, 10, "b")), frame_rate=30.0))


def test_more_constraints_than_the_kernels_can_meet(data_root: Path) -> None:
    ms = load_bandai(data_root, "raise-up-right-hand", styles=("elderly",))
    small = MotionKernels(n_harmonics=2, n_basis=12, n_frames=60).fit(length_normalise(ms, 60)).classes_["elderly"]
    x = length_normalise(ms, 60)[0].data
    cons = tuple(position(x[f], f, f"p{f}") for f in range(0, 60, 6))
    with pytest.raises(PlanError, match=r"the kernels cannot meet constraint 'p\d+'.*only 8 independent.*"
                                        r"2 harmonics"):
        Planner(small).plan(PlanRequest(60, cons, frame_rate=30.0, score_bounds=False))


def test_constraints_outside_the_score_region_name_the_bound(planner: Planner, kernels: ClassKernels) -> None:
    _, x, _ = _sampled(kernels, 60, seed=4)
    far = x[30] + np.array([0.0, 0.0, 0.0, 1.2])  # an elbow the class never reaches at mid-motion
    with pytest.raises(PlanError, match=r"cannot be met within the score bound of posture \d harmonic \d+"):
        planner.plan(PlanRequest(60, (position(x[0], 0), position(far, 30), position(x[-1], 59)), frame_rate=30.0,
                                 score_bounds=True))


@pytest.mark.parametrize("make, message", [
    (lambda x: PlanRequest(50, (position(x[0][:3], 0),)), r"3 values for 4 joints"),
    (lambda x: PlanRequest(50, (position(x[0], 50),)), r"frame 50 is outside 0..49"),
    (lambda x: PlanRequest(50, (Constraint("jerk", x[0], frame=0),)), r"kind must be one of"),
    (lambda x: PlanRequest(50, (Constraint("position", x[0], time=1.5),)), r"outside \[0, 1\]"),
    (lambda x: PlanRequest(50, (Constraint("position", x[0], frame=0, time=0.0),)), r"exactly one of frame or time"),
    (lambda x: PlanRequest(50, (Constraint("position", np.full(4, np.inf), frame=0),)), r"must be finite"),
    (lambda x: PlanRequest(50, (Constraint("position", x[0], frame=True),)), r"frame must be an integer, got True"),
    (lambda x: PlanRequest(50, (Constraint("position", x[0], frame=2.0),)),  # type: ignore[arg-type]  # a float
     r"frame must be an integer, got 2.0"),
    (lambda x: PlanRequest(1), r"n_frames must be an integer >= 2"),
    (lambda x: PlanRequest(50, objective="fastest"), r"objective must be one of"),
    (lambda x: PlanRequest(50, frame_rate=-3.0), r"frame_rate must be positive"),
    (lambda x: PlanRequest(50, joint_limits=np.zeros((3, 2))), r"joint_limits must be \(4, 2\)"),
    (lambda x: PlanRequest(50, velocity_limits=np.zeros(4)), r"velocity_limits must be 4 positive"),
])
def test_malformed_requests_get_a_specific_error(planner: Planner, kernels: ClassKernels, make, message) -> None:
    _, x, _ = _sampled(kernels, 50, seed=0)
    with pytest.raises(InputError, match=message):
        planner.plan(make(x))


def test_active_set_and_piqp_reach_the_same_optimum(planner: Planner, kernels: ClassKernels,
                                                    monkeypatch: pytest.MonkeyPatch) -> None:
    """The active-set fast path stops only at a KKT point; PIQP (the fallback) must agree with it."""
    checked = 0
    for seed in range(16):
        _, x, _ = _sampled(kernels, 75, seed)
        zero = np.zeros(4)
        lo, hi = x.min(axis=0), x.max(axis=0)
        limits = np.column_stack([lo - 0.01, hi - 0.15 * (hi - lo)])
        limits[:, 1] = np.maximum(limits[:, 1], x[[0, 30, 74]].max(axis=0) + 1e-3)
        request = PlanRequest(75, (position(x[0], 0), position(x[30], 30), position(x[-1], 74), velocity(zero, 0),
                                   velocity(zero, 74)), frame_rate=30.0, joint_limits=limits, score_bounds=True)
        fast = planner.plan(request)
        if fast.method != "active-set":
            continue
        with monkeypatch.context() as m:
            m.setattr("fpca.planning.planner.dual_active_set", lambda *args, **kwargs: None)
            slow = Planner(kernels).plan(request)
        assert slow.method == "piqp"
        np.testing.assert_allclose(fast.trajectory, slow.trajectory, atol=1e-6)
        assert fast.objective_value <= slow.objective_value + 1e-7 * max(1.0, slow.objective_value)
        checked += 1
    assert checked >= 3


def test_a_failed_solve_reports_the_bare_solver_status(kernels: ClassKernels, monkeypatch: pytest.MonkeyPatch) -> None:
    """PIQP stopped after one iteration (both the plan and the slack diagnosis): the error quotes the status by
    its name, PIQP_MAX_ITER_REACHED, not the enum's repr 'Status.PIQP_MAX_ITER_REACHED'."""
    import piqp

    class OneIteration(piqp.DenseSolver):  # type: ignore[misc]  # piqp ships no types: its classes are Any
        def solve(self):
            self.settings.max_iter = 1
            return super().solve()

    monkeypatch.setattr("fpca.planning.planner.dual_active_set", lambda *args, **kwargs: None)
    monkeypatch.setattr("fpca.planning.planner.piqp.DenseSolver", OneIteration)
    _, x, _ = _sampled(kernels, 75, seed=0)
    lo, hi = x.min(axis=0), x.max(axis=0)
    limits = np.column_stack([lo - 0.01, np.maximum(hi - 0.15 * (hi - lo), x[[0, 74]].max(axis=0) + 1e-3)])
    request = PlanRequest(75, (position(x[0], 0), position(x[-1], 74)), frame_rate=30.0, joint_limits=limits)
    with pytest.raises(PlanError, match=r"\(solver status PIQP_MAX_ITER_REACHED\)"):
        Planner(kernels).plan(request)


# ------------------------------------------------------------------------------------------- sharing


def test_a_piqp_plan_does_not_depend_on_the_plans_before_it(kernels: ClassKernels,
                                                           monkeypatch: pytest.MonkeyPatch) -> None:
    """PIQP re-solves carry state from the previous solve; each plan gets a solver of its own instead, so a
    plan is the same bits whatever the Planner solved before (and whichever thread asks)."""
    monkeypatch.setattr("fpca.planning.planner.dual_active_set", lambda *args, **kwargs: None)

    def request(seed: int) -> PlanRequest:  # one structure, other poses
        _, x, _ = _sampled(kernels, 75, seed)
        return PlanRequest(75, (position(x[0], 0), position(x[30], 30), position(x[-1], 74)), frame_rate=30.0,
                           score_bounds=True, objective="map")

    planner = Planner(kernels)
    for seed in range(6):
        after = planner.plan(request(seed))
        alone = Planner(kernels).plan(request(seed))
        assert alone.method == after.method == "piqp"
        assert alone.iterations == after.iterations and np.array_equal(alone.trajectory, after.trajectory)


def test_cached_matrices_are_read_only(planner: Planner, kernels: ClassKernels) -> None:
    """Shared between concurrent plans, so nobody may write to them; results are the caller's own arrays."""
    _, x, _ = _sampled(kernels, 60, seed=0)
    result = planner.plan(PlanRequest(60, (position(x[0], 0), position(x[-1], 59)), frame_rate=30.0))
    grid = planner.grid(60)
    for a in (*grid.J, *grid.x0, grid.H_velocity, *planner.score_box, planner.precision, planner.scale,
              planner.centroid):
        assert not a.flags.writeable
    with pytest.raises(ValueError, match="read-only"):
        grid.J[0][0, 0, 0] = 1.0
    assert result.trajectory.flags.writeable and result.weights.flags.writeable


def test_velocity_objective_without_position_constraints_is_defined(planner: Planner, kernels: ClassKernels) -> None:
    """Only velocities constrained: a constant offset costs no velocity, so the ridge must make the objective
    strictly convex (the plan is the one nearest the class centroid)."""
    _, _, v_tau = _sampled(kernels, 60, seed=2)
    v = v_tau / (59 / 30)
    request = PlanRequest(60, (velocity(v[10], 10, "v10"), velocity(np.zeros(4), 59, "end v")), frame_rate=30.0,
                          objective="velocity", score_bounds=False)
    result = planner.plan(request)
    assert result.method == "closed-form" and np.all(np.isfinite(result.trajectory))
    _assert_constraints_met(result, request)


def test_velocity_limits_are_met_by_the_active_set_on_every_frame(planner: Planner, kernels: ClassKernels) -> None:
    """The velocity-limit rows of the active set (not only the PIQP fallback) hold on every frame."""
    _, x, _ = _sampled(kernels, 80, seed=5)
    base = PlanRequest(80, (position(x[0], 0), position(x[-1], 79)), frame_rate=30.0, score_bounds=False)
    vmax = 0.8 * np.abs(planner.plan(base).velocities).max(axis=0)
    result = planner.plan(PlanRequest(**{**base.__dict__, "velocity_limits": vmax}))
    assert result.method == "active-set"
    assert np.all(np.abs(result.velocities) <= vmax + 1e-7)
    assert np.any(np.isclose(np.abs(result.velocities), vmax, atol=1e-6))  # a limit is active


def test_limit_rows_are_weighed_like_the_generic_cache_weighing(planner: Planner, kernels: ClassKernels) -> None:
    """The active-set cache weighs its rows without walking their 10^4 names: the same bytes as
    :func:`fpca.cache.nbytes_of` to within a few percent (it counts each buffer once too)."""
    from fpca.cache import nbytes_of
    from fpca.planning.planner import _active_set_bytes

    _, x, _ = _sampled(kernels, 120, seed=3)
    limits = np.column_stack([x.min(axis=0) - 1e-3, x.max(axis=0) + 1e-3])
    request = PlanRequest(120, free_request_constraints(x, np.zeros(4)), frame_rate=30.0, joint_limits=limits,
                          score_bounds=True)
    frames = planner.frames(120)
    T = request.duration_s(kernels.duration)
    structure, _ = planner._structure(frames, request, T)
    H = planner.hessian(frames, request)
    rows = planner._active_set_of(frames, planner.grid(120), structure, H, request, T)
    assert len(rows.names) > 400
    assert _active_set_bytes(rows) == pytest.approx(nbytes_of(rows), rel=0.05)
