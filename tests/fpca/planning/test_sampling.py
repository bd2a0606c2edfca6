"""Sampled plans on kernels learned from real raises: every sample meets the task's constraints exactly and every
limit on every frame; the samples are the conditional Gaussian (their mean is the map plan, their spread the
conditional covariance); the same seed gives the same samples; the energy score is the proper score it claims."""

from __future__ import annotations

import numpy as np
import pytest

from fpca.errors import InputError
from fpca.planning import ClassPlanner, PlanRequest, position, velocity
from fpca.planning.constraints import Constraint
from fpca.planning.cost import plan_cost
from fpca.planning.evaluation import energy_score, trajectory_norm
from fpca.planning.planner import Planner
from fpca.planning.prior import score_prior
from fpca.planning.sampling import PlanSampler, sample_cost, sample_plan, sampler_for, trajectories

EQ_TOL = 1e-9  # rad, rad/s
LIMIT_TOL = 1e-9




@pytest.fixture(scope="module")
def sampler(planner: Planner) -> PlanSampler:
    return PlanSampler(planner)


def task(trial: np.ndarray) -> tuple[Constraint, ...]:
    """The thesis task of a real trial: its start, middle and end poses, zero velocity at all three."""
    n, zero = trial.shape[0], np.zeros(trial.shape[1])
    frames = (0, n // 2, n - 1)
    return (*(position(trial[f], f, name) for f, name in zip(frames, ("start", "via", "end"), strict=True)),
            *(velocity(zero, f, f"{name} velocity") for f, name in zip(frames, ("start", "via", "end"), strict=True)))


def assert_meets(request: PlanRequest, X: np.ndarray, V: np.ndarray) -> None:
    """Every sample (X positions, V velocities: (n, n_frames, n_dof)) meets every constraint and limit."""
    for c in request.constraints:
        assert c.frame is not None
        got = (X if c.kind == "position" else V)[:, c.frame]
        free = np.isnan(c.values)
        assert np.max(np.abs(got[:, ~free] - c.values[~free])) <= EQ_TOL, c.name
    if request.joint_limits is not None:
        lo, hi = request.joint_limits[:, 0], request.joint_limits[:, 1]
        assert np.all(lo - LIMIT_TOL <= X) and np.all(hi + LIMIT_TOL >= X)
    if request.velocity_limits is not None:
        assert np.all(np.abs(V) <= request.velocity_limits + LIMIT_TOL)


def velocities(planner: Planner, request: PlanRequest, weights: np.ndarray) -> np.ndarray:
    """The samples' analytic velocities (rad/s) from their scores, independently of the sampler's own check."""
    grid = planner.grid(request.n_frames)
    Z = (weights.reshape(weights.shape[0], -1) - planner.centroid.reshape(-1)) / planner.scale
    return trajectories(grid.x0[1], grid.J[1], Z) / request.duration_s(planner.kernels.duration)


def test_samples_meet_the_constraints_exactly_and_scatter_around_the_map_plan(planner, sampler, trials):
    request = PlanRequest(75, task(trials[3]), frame_rate=30.0)
    plan = planner.plan(request)
    drawn = sampler.sample(request, plan, 100, seed=7)
    assert drawn.trajectories.shape == (100, 75, 4) and drawn.method == "conditional-gaussian"
    assert_meets(request, drawn.trajectories, velocities(planner, request, drawn.weights))
    assert drawn.max_residual <= EQ_TOL
    # not the plan 100 times: they differ away from the constrained frames, and their mean is the map plan
    spread = drawn.trajectories.std(axis=0)
    assert spread[[0, 37, 74]].max() < 1e-8 < 0.02 < spread.max()
    sem = spread / np.sqrt(100)
    assert np.all(np.abs(drawn.trajectories.mean(axis=0) - plan.trajectory) <= 5 * sem + 1e-9)


def test_samples_follow_the_conditional_covariance(planner, sampler, kernels, trials):
    """Against the textbook conditional of N(c, Sigma) given A w = b: Sigma - Sigma A'(A Sigma A')^-1 A Sigma on
    the weights (Sigma the planner's score prior), checked through the variance of one joint at one frame."""
    request = PlanRequest(75, task(trials[5]), frame_rate=30.0)
    plan = planner.plan(request)
    drawn = sampler.sample(request, plan, 100, seed=11)
    more = np.concatenate([sampler.sample(request, plan, 100, seed=s).trajectories for s in range(12, 40)])
    X = np.concatenate([drawn.trajectories, more])  # 2,900 samples
    grid, T = planner.grid(75), request.duration_s(kernels.duration)
    structure, _ = planner._structure(planner.frames(75), request, T)
    A = structure.A / planner.scale  # rows on the raw weights w: A z = A D^-1 (w - c)
    Sigma = score_prior(kernels)
    cond = Sigma - Sigma @ A.T @ np.linalg.pinv(A @ Sigma @ A.T) @ A @ Sigma
    J = grid.J[0] / planner.scale  # joint maps on the raw weights
    for frame, joint in ((18, 0), (55, 3), (60, 1)):
        expected = J[frame, joint] @ cond @ J[frame, joint]
        observed = X[:, frame, joint].var()
        assert observed == pytest.approx(expected, rel=0.12), (frame, joint)


def test_the_same_seed_gives_the_same_samples(planner, sampler, trials):
    request = PlanRequest(75, task(trials[0]), frame_rate=30.0)
    plan = planner.plan(request)
    a = sampler.sample(request, plan, 20, seed=3)
    b = PlanSampler(Planner(planner.kernels)).sample(request, Planner(planner.kernels).plan(request), 20, seed=3)
    c = sampler.sample(request, plan, 20, seed=4)
    assert np.array_equal(a.trajectories, b.trajectories)
    assert not np.allclose(a.trajectories, c.trajectories)


@pytest.mark.parametrize("limits", ["joint", "joint+velocity+score"])
def test_samples_meet_limits_on_every_frame(planner, sampler, trials, limits):
    """Limits that the untruncated conditional breaks (tight joint limits: the real trials' 5-95 % range widened
    to the task's poses; velocity limits below the unconstrained samples' peak speed): every sample inside."""
    trial = trials[0]
    lo = np.minimum(np.percentile(trials, 5, axis=(0, 1)), trial[[0, 37, 74]].min(axis=0))
    hi = np.maximum(np.percentile(trials, 95, axis=(0, 1)), trial[[0, 37, 74]].max(axis=0))
    loose = PlanRequest(75, task(trial), frame_rate=30.0)
    free = sampler.sample(loose, planner.plan(loose), 50, seed=0)
    extra = {}
    if limits != "joint":
        peak = np.abs(velocities(planner, loose, free.weights)).max(axis=(0, 1))
        extra = {"velocity_limits": 0.9 * peak, "score_bounds": True}
    request = PlanRequest(75, task(trial), frame_rate=30.0, joint_limits=np.column_stack([lo, hi]), **extra)
    X = free.trajectories
    assert np.any((lo > X) | (hi < X))  # the limits bind: the plain conditional would break them
    plan = planner.plan(request)
    drawn = sampler.sample(request, plan, 30, seed=1)
    assert drawn.method in ("rejection", "hit-and-run") and drawn.n == 30
    assert_meets(request, drawn.trajectories, velocities(planner, request, drawn.weights))
    assert drawn.max_residual <= EQ_TOL and drawn.max_violation <= LIMIT_TOL
    if request.score_bounds:
        lo_z, hi_z = planner.score_box
        Z = (drawn.weights.reshape(30, -1) - planner.centroid.reshape(-1)) / planner.scale
        assert np.all(lo_z - LIMIT_TOL <= Z) and np.all(hi_z + LIMIT_TOL >= Z)
    assert len({s.tobytes() for s in drawn.trajectories}) == 30  # 30 different samples, not one repeated


def test_samples_through_the_class_planner_for_every_objective(kernels, trials):
    cp = ClassPlanner(kernels)
    for objective in ("map", "velocity", "mix"):
        request = PlanRequest(75, task(trials[1]), frame_rate=30.0, objective=objective)
        drawn = sample_plan(cp, request, cp.plan(request), 5, 0)
        assert drawn.max_residual <= EQ_TOL
    assert sampler_for(cp.planner) is sampler_for(cp.planner)


def test_bad_sample_counts_and_seeds_are_refused(planner, sampler, trials):
    request = PlanRequest(75, task(trials[0]), frame_rate=30.0)
    plan = planner.plan(request)
    for n in (0, 101, True, 2.0):
        with pytest.raises(InputError, match="samples.n"):
            sampler.sample(request, plan, n, 0)
    with pytest.raises(InputError, match="samples.seed"):
        sampler.sample(request, plan, 2, -1)


def test_sample_cost_grows_with_samples_and_limit_rows(trials):
    request = PlanRequest(75, task(trials[0]), frame_rate=30.0)
    limited = PlanRequest(75, task(trials[0]), frame_rate=30.0, joint_limits=np.tile([-3.0, 3.0], (4, 1)))
    assert sample_cost(request, 4, 80, 20).multiply_adds < sample_cost(request, 4, 80, 100).multiply_adds
    assert sample_cost(request, 4, 80, 20).multiply_adds < sample_cost(limited, 4, 80, 20).multiply_adds
    assert sample_cost(request, 4, 80, 20).multiply_adds < plan_cost(request, 4, 80).multiply_adds


def test_energy_score_is_the_distance_for_a_point_and_rewards_calibrated_spread():
    rng = np.random.default_rng(0)
    y = rng.standard_normal((50, 4))
    x = y + 0.1
    assert energy_score(x[None], y) == pytest.approx(float(trajectory_norm(x - y)))
    assert trajectory_norm(np.ones((50, 4))) == pytest.approx(2.0)  # sqrt(4 joints x 1 rad^2)
    # y drawn from N(0, I): samples from the same law score better than a too-narrow or a too-wide ensemble
    scores = {s: np.mean([energy_score(s * rng.standard_normal((20, 50, 4)), rng.standard_normal((50, 4)))
                          for _ in range(40)]) for s in (0.2, 1.0, 3.0)}
    assert scores[1.0] < scores[0.2] and scores[1.0] < scores[3.0]
    with pytest.raises(InputError):
        energy_score(np.zeros((3, 10, 4)), y)
