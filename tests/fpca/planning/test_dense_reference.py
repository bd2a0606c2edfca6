"""Every benchmark case's plans against a straightforward dense solve of the same problem, on real raises.

The reference builds the problem from the kernels' public trajectories only (``ClassKernels.trajectories``,
linear in the scores: a column per score), in the planner's documented objective (module docstring of
:mod:`fpca.planning.planner`): scaled weights ``z = (w - c) / sqrt(diag Sigma)``; ``map``/``warp`` minimise
``(w - c)' Sigma^-1 (w - c)``, ``velocity`` the forward differences of the trajectory against the centroid's
(scaled to unit mean curvature, plus the ridge). Equality-only problems: the KKT system, solved with numpy.
With inequalities (score box, joint limits on every frame): PIQP finds the active rows, and the KKT system with
those rows held at their bounds gives the exact optimum, certified by the multipliers' signs and every row met.
Plans must equal it to 1e-9 rad on every frame and meet constraints and limits to 1e-9.

Cases (as bench/bench_planner.py): 1 equality only; 2a/2b score bounds with real / in-box constraints; 3 joint
limits on every frame; 1v a via frame per request (map); 1w, 3w, 1vw the same through the class's warp.
"""

from __future__ import annotations

from dataclasses import dataclass
from pathlib import Path

import numpy as np
import piqp
import pytest

from fpca.datasets.bandai import load_bandai
from fpca.kernel_build import BuildConfig, class_phase_kernels
from fpca.motion import MotionSet
from fpca.motion_kernels import ClassKernels, MotionKernels
from fpca.planning.constraints import PlanError, PlanRequest, PlanResult, position, velocity
from fpca.planning.planner import Planner
from fpca.planning.prior import score_prior
from fpca.planning.warp_planner import WarpPlanner
from fpca.preprocess import length_normalise
from fpca.preprocess.normalise import resample
from fpca.registration.warp import Warp

TOL = 1e-9  # rad (trajectories, position constraints, joint limits); rad/s for velocity constraints
FPS = 30.0
RIDGE = 1e-8  # Planner's default ridge on the velocity objective
N_FRAMES = (60, 75, 90)
PER_CASE = 6
BASE = {"1w": "1", "3w": "3", "1vw": "1v"}  # the warp cases: the same requests, objective warp
OBJECTIVE = {"1": "velocity", "2a": "velocity", "2b": "velocity", "3": "velocity", "1v": "map", "1w": "warp",
             "3w": "warp", "1vw": "warp"}


@dataclass(frozen=True)
class Rig:
    ms: MotionSet
    kernels: ClassKernels
    warp: WarpPlanner

    @property
    def trials(self) -> list[np.ndarray]:
        return [t.data for t in self.ms.trials]


@pytest.fixture(scope="module", params=[12, 29], ids=["48-weights", "116-weights"])
def rig(request: pytest.FixtureRequest, data_root: Path) -> Rig:
    ms = load_bandai(data_root, "raise-up-right-hand", styles=("normal",))
    n_harmonics = int(request.param)
    kernels = MotionKernels(n_harmonics=n_harmonics, n_basis=30, n_frames=75).fit(
        length_normalise(ms, 75)).classes_["normal"]
    phase = class_phase_kernels(ms, "normal", BuildConfig(n_harmonics=n_harmonics, n_basis=30), 75)
    return Rig(ms, kernels, WarpPlanner(phase.amplitude, phase.phase))


# ------------------------------------------------------------------------------------------------ requests
def _request(n: int, via: float, poses: np.ndarray, vels: np.ndarray, objective: str, *, box: bool = False,
             limits: np.ndarray | None = None) -> PlanRequest:
    frames = (0, round(via * (n - 1)), n - 1)
    cons = [position(p, f, name) for p, f, name in zip(poses, frames, ("start", "via", "end"), strict=True)]
    cons += [velocity(v, f) for v, f in zip(vels, frames, strict=True)]
    return PlanRequest(n, tuple(cons), frame_rate=FPS, objective=objective, score_bounds=box, joint_limits=limits)


def _frames(n: int, via: float) -> list[int]:
    return [0, round(via * (n - 1)), n - 1]


def _requests(rig: Rig, case: str) -> list[PlanRequest]:
    """PER_CASE requests of a case, drawn as the benchmark draws them (real trials' poses, zero velocities)."""
    rng = np.random.default_rng(sum(map(ord, case)))
    trials, ck = rig.trials, rig.kernels
    frames_all = np.concatenate(trials)
    lo, hi = frames_all.min(axis=0), frames_all.max(axis=0)
    shrunk = np.stack([lo + 0.1 * (hi - lo), hi - 0.1 * (hi - lo)], axis=1)
    base = BASE.get(case, case)
    objective = OBJECTIVE[case]
    out = []
    for _ in range(PER_CASE):
        n = int(rng.choice(N_FRAMES))
        via = float(rng.uniform(0.25, 0.6)) if base == "1v" else 0.3
        if base == "2b":  # poses and velocities of a motion inside the score box
            s = rng.uniform(ck.score_min, ck.score_max)
            tau = np.array(_frames(n, via)) / (n - 1)
            poses, vels = ck.trajectories(s, tau), ck.trajectories(s, tau, deriv=1) / ((n - 1) / FPS)
        else:
            x = resample(trials[int(rng.integers(len(trials)))], n)
            poses, vels = x[_frames(n, via)], np.zeros((3, x.shape[1]))
        limits = None
        if base == "3":
            limits = shrunk.copy()
            limits[:, 0] = np.minimum(limits[:, 0], poses.min(axis=0) - 1e-3)
            limits[:, 1] = np.maximum(limits[:, 1], poses.max(axis=0) + 1e-3)
        out.append(_request(n, via, poses, vels, objective, box=base in ("2a", "2b"), limits=limits))
    return out


# ------------------------------------------------------------------------------------------------ reference
def _maps(ck: ClassKernels, n: int, warp: Warp | None, centroid: np.ndarray, scale: np.ndarray
          ) -> tuple[list[np.ndarray], list[np.ndarray]]:
    """Per derivative r (per unit normalised real time): J_r (n, n_dof, n_var) in z and x0_r (n, n_dof) of the
    centroid, from the kernels' trajectories (a column per score; through the warp by the chain rule)."""
    tau = np.linspace(0.0, 1.0, n)
    s = tau if warp is None else warp(tau)
    h1 = np.ones(n) if warp is None else warp(tau, 1)
    h2 = np.zeros(n) if warp is None else warp(tau, 2)
    n_var = centroid.size
    scores = np.concatenate([centroid.reshape(1, -1), centroid.reshape(1, -1) + np.diag(scale)])  # z = 0, e_j
    scores = scores.reshape(n_var + 1, *centroid.shape)
    y = [ck.trajectories(scores, s, deriv=r) for r in range(3)]  # (n_var + 1, n, n_dof)
    curves = [y[0], y[1] * h1[:, None], y[2] * h1[:, None] ** 2 + y[1] * h2[:, None]]
    J = [np.moveaxis(c[1:] - c[0], 0, -1) for c in curves]
    return J, [c[0] for c in curves]


def _hessian(ck: ClassKernels, J0: np.ndarray, objective: str, scale: np.ndarray) -> np.ndarray:
    n_var = scale.size
    if objective in ("map", "warp"):
        sigma = score_prior(ck)
        return np.linalg.inv(sigma / np.outer(scale, scale))
    dJ = np.diff(J0, axis=0).reshape(-1, n_var)
    H = dJ.T @ dJ
    return np.asarray(H / (np.trace(H) / n_var) + RIDGE * np.eye(n_var))


def _kkt(H: np.ndarray, C: np.ndarray, d: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """argmin z'Hz subject to C z = d and its multipliers: [[H, C'], [C, 0]] [z; -lam] = [0; d]."""
    n, m = H.shape[0], C.shape[0]
    K = np.block([[H, C.T], [C, np.zeros((m, m))]])
    sol = np.linalg.solve(K, np.concatenate([np.zeros(n), d]))
    return sol[:n], -sol[n:]


@dataclass(frozen=True)
class Problem:
    H: np.ndarray
    A: np.ndarray
    b: np.ndarray
    G: np.ndarray  # inequality rows lo <= G z <= hi
    lo: np.ndarray
    hi: np.ndarray
    J0: np.ndarray  # (n, n_dof, n_var) positions
    x0: np.ndarray  # (n, n_dof)


def _problem(rig: Rig, req: PlanRequest, warp: Warp | None) -> Problem:
    ck = rig.warp.kernels if warp is not None else rig.kernels
    centroid = ck.centroid
    scale = np.sqrt(np.diag(score_prior(ck)))
    n, T = req.n_frames, (req.n_frames - 1) / FPS
    J, x0 = _maps(ck, n, warp, centroid, scale)
    A = np.concatenate([J[c.deriv][c.frame] / T**c.deriv for c in req.constraints])
    b = np.concatenate([c.values - x0[c.deriv][c.frame] / T**c.deriv for c in req.constraints])
    G, lo, hi = [np.zeros((0, scale.size))], [np.zeros(0)], [np.zeros(0)]
    if req.score_bounds:
        G.append(np.eye(scale.size))
        lo.append((ck.score_min - centroid).reshape(-1) / scale)
        hi.append((ck.score_max - centroid).reshape(-1) / scale)
    if req.joint_limits is not None:
        G.append(J[0].reshape(-1, scale.size))
        lo.append((req.joint_limits[:, 0] - x0[0]).reshape(-1))
        hi.append((req.joint_limits[:, 1] - x0[0]).reshape(-1))
    return Problem(_hessian(ck, J[0], req.objective, scale), A, b, np.vstack(G), np.concatenate(lo),
                   np.concatenate(hi), J[0], x0[0])


def _piqp(p: Problem, slack: float = 0.0) -> piqp.DenseSolver | None:
    """PIQP on the dense problem, its inequality rows widened by ``slack``; None when it finds it infeasible."""
    solver = piqp.DenseSolver()
    solver.settings.verbose = False
    solver.settings.eps_abs = solver.settings.eps_rel = 1e-11
    solver.settings.max_iter = 500
    solver.setup(P=np.asfortranarray(p.H), c=np.zeros(p.H.shape[0]), A=np.asfortranarray(p.A), b=p.b,
                 G=np.asfortranarray(p.G), h_l=p.lo - slack, h_u=p.hi + slack)
    status = solver.solve()
    if status in (piqp.PIQP_PRIMAL_INFEASIBLE, piqp.PIQP_DUAL_INFEASIBLE):
        return None
    assert status == piqp.PIQP_SOLVED
    return solver


def _reference(p: Problem) -> np.ndarray:
    """The exact optimum's z: the KKT system, with the rows PIQP finds active held at their bounds."""
    if p.G.shape[0] == 0:
        return _kkt(p.H, p.A, p.b)[0]
    solver = _piqp(p, slack=TOL)  # (a request feasible only to rounding stays solvable; rows found active are
    assert solver is not None  # then held at their exact bounds)
    g = p.G @ solver.result.x
    at_lo, at_hi = np.flatnonzero(g - p.lo < 1e-7), np.flatnonzero(p.hi - g < 1e-7)
    z, lam = _kkt(p.H, np.vstack([p.A, p.G[at_lo], p.G[at_hi]]), np.concatenate([p.b, p.lo[at_lo], p.hi[at_hi]]))
    m_e, k = p.A.shape[0], at_lo.size
    # the certificate of optimality: every row met, lower-bound multipliers >= 0, upper-bound ones <= 0
    g = p.G @ z
    assert np.all(g >= p.lo - TOL) and np.all(g <= p.hi + TOL)
    size = max(1.0, float(np.abs(lam).max()))
    assert np.all(lam[m_e:m_e + k] >= -1e-8 * size) and np.all(lam[m_e + k:] <= 1e-8 * size)
    return z


# ------------------------------------------------------------------------------------------------ the test
def _plan(rig: Rig, req: PlanRequest, planner: Planner) -> tuple[PlanResult, Warp | None]:
    if req.objective == "warp":
        return rig.warp.plan(req), rig.warp.warp_for(req)
    return planner.plan(req), None


@pytest.mark.parametrize("case", ["1", "2a", "2b", "3", "1v", "1w", "3w", "1vw"])
def test_every_case_plans_the_dense_reference_optimum(rig: Rig, case: str) -> None:
    planner = Planner(rig.kernels)
    methods = []
    for req in _requests(rig, case):
        try:
            result, warp = _plan(rig, req, planner)
        except PlanError:  # real poses the class's score box cannot reach (case 2a): the dense QP agrees
            assert _piqp(_problem(rig, req, rig.warp.warp_for(req) if req.objective == "warp" else None)) is None
            continue
        p = _problem(rig, req, warp)
        reference = p.x0 + p.J0 @ _reference(p)
        np.testing.assert_allclose(result.trajectory, reference, rtol=0, atol=TOL)
        # the plan meets its constraints and limits to TOL, on every frame
        assert result.max_residual <= TOL
        ck = rig.warp.kernels if warp is not None else rig.kernels
        z = (result.weights - ck.centroid).reshape(-1) / np.sqrt(np.diag(score_prior(ck)))
        assert np.all(p.G @ z >= p.lo - TOL) and np.all(p.G @ z <= p.hi + TOL)
        np.testing.assert_allclose(p.A @ z, p.b, rtol=0, atol=TOL)
        methods.append(result.method)
    assert len(methods) >= 2  # (2a at 48 weights: most real poses are outside the small score box)
    if case in ("2a", "2b", "3", "3w"):
        assert "active-set" in methods  # the case exercises the inequality solve, not only the closed form
