"""Sampled plans: draws from a class's score prior conditioned on a plan request's constraints.

The planner's ``map`` objective is the most likely scores under the class's Gaussian score prior (see
:mod:`fpca.planning.planner`): in the scaled weights ``z`` (``w = c + D z``) the prior is ``N(0, R)``, ``R`` the
prior's correlation matrix, and the request's equality constraints are rows ``A z = b``. In this
linear-Gaussian model the scores given ``A z = b`` are Gaussian on the affine subspace of the solutions:
with ``N`` an orthonormal basis of the null space of ``A`` (n_var, k) and ``P = R^-1``,

    z = z_c + N u,   u ~ N(0, (N' P N)^-1),   z_c = the conditional mean (the ``map`` plan without limits),

so every draw meets every equality constraint exactly (``A N = 0``; the residual is rounding, ~1e-12). Drawn as
``z = z_c + M v`` with ``v ~ N(0, I_k)`` and ``M = N C^-T`` (``N' P N = C C'``).

With joint limits, velocity limits (on every frame) or the score region, the conditional is that Gaussian
truncated to the polytope ``lo <= G z <= hi`` (the planner's own inequality rows, see
:meth:`Planner._build_active_set`): exact rejection first (draws of the untruncated conditional, kept when
inside, up to ``REJECTION_BUDGET`` draws per sample), and for the samples it does not find a hit-and-run sampler
in the whitened coordinates ``v``: a uniformly random direction, the chord of the polytope along it, and the
exact truncated 1-D normal on the chord by its inverse CDF (the chain's stationary law is the truncated
Gaussian); one sample kept per sweep of k steps; started from an accepted draw (stationary at once) or else from
the plan (feasible; ``BURN_IN_SWEEPS`` sweeps of burn-in). Every sample is then checked against every
constraint and every limit on every frame.

Reproducible: the draws are a function of the request, the kernels and the ``seed`` only
(``numpy.random.default_rng(seed)``), so the same seed gives the same samples through every caller.
"""

from __future__ import annotations

import math
import threading
import weakref
from dataclasses import dataclass

import numpy as np
import scipy.linalg
import scipy.special
from numpy.typing import NDArray

from fpca.arrays import read_only
from fpca.cache import LRU
from fpca.errors import InputError
from fpca.planning.active_set import LIMIT_TOL
from fpca.planning.class_planner import ClassPlanner
from fpca.planning.constraints import PlanError, PlanRequest, PlanResult
from fpca.planning.cost import PlanCost, limit_rows
from fpca.planning.planner import Planner
from fpca.registration.warp import Warp

FloatArray = NDArray[np.float64]
MAX_SAMPLES = 100
REJECTION_BUDGET = 200  # rejection draws per requested sample (an acceptance down to 0.5 % stays exact)
BURN_IN_SWEEPS = 2  # hit-and-run sweeps (k steps each) of burn-in when no draw was accepted


@dataclass(frozen=True, eq=False)
class SampleSet:
    """Sampled plans of one request.

    Attributes
    ----------
    trajectories : (n, n_frames, n_dof), rad: joint trajectories of the samples, on the plan's frames
    weights : (n, n_postures, n_harmonics): their harmonic scores
    max_residual : largest equality-constraint miss over all samples (DOF units: rad, rad/s, rad/s^2)
    max_violation : largest limit violation over all samples and frames (0 when every limit holds)
    method : "conditional-gaussian" (no inequalities), "rejection" or "hit-and-run"
    acceptance : share of rejection draws inside the limits (1 without inequalities)
    seed : the seed drawn with
    """

    trajectories: FloatArray
    weights: FloatArray
    max_residual: float
    max_violation: float
    method: str
    acceptance: float
    seed: int

    @property
    def n(self) -> int:
        return int(self.trajectories.shape[0])


@dataclass(frozen=True, eq=False)
class _Conditional:
    """The conditional Gaussian's factor for one constraint structure: ``z = z_c + M v``, ``v ~ N(0, I_k)``;
    ``z_c = z_p - MP z_p`` for any point ``z_p`` meeting the constraints (``MP = M M' P``)."""

    M: FloatArray  # (n_var, k)
    MP: FloatArray  # (n_var, n_var): the P-orthogonal projection onto the null space of A


@dataclass(frozen=True, eq=False)
class _Rows:
    """A request's linear system in the scaled weights: ``A z = b`` and ``lo <= G z <= hi`` (G may be empty)."""

    A: FloatArray
    b: FloatArray
    key: tuple[object, ...]
    G: FloatArray
    lo: FloatArray
    hi: FloatArray


class PlanSampler:
    """Draws sampled plans for the requests of one :class:`Planner` (one class's kernels and score prior).

    The prior is the planner's own: its precision is the inverse of the prior's correlation matrix scaled to
    unit mean diagonal, and a correlation matrix has a unit diagonal, so ``P = s * planner.precision`` with
    ``s = mean(diag(planner.precision^-1))``. Thread safe as the planner is (factors cached per structure).
    """

    def __init__(self, planner: Planner) -> None:
        self.planner = planner
        inverse = np.linalg.inv(planner.precision)
        self.precision = read_only(planner.precision * float(np.mean(np.diag(inverse))), copy=False)  # P = R^-1
        self._factors: LRU[_Conditional] = LRU()

    # ------------------------------------------------------------------ public
    def sample(self, request: PlanRequest, plan: PlanResult, n: int, seed: int,
               warp: Warp | None = None) -> SampleSet:
        """``n`` samples of the request's conditional score distribution around ``plan`` (the request's plan by
        this planner, through ``warp`` when it was planned through one); PlanError if a sample fails its check."""
        if isinstance(n, bool) or not isinstance(n, int | np.integer) or not 1 <= n <= MAX_SAMPLES:
            raise InputError(f"samples.n must be an integer in 1..{MAX_SAMPLES}, got {n!r}", field="samples.n")
        if isinstance(seed, bool) or not isinstance(seed, int | np.integer) or seed < 0:
            raise InputError(f"samples.seed must be a non-negative integer, got {seed!r}", field="samples.seed")
        p = self.planner
        rows = self._rows(request, warp)
        factor = self._factor(rows)
        z_p = (np.asarray(plan.weights, dtype=np.float64).reshape(-1) - p.centroid.reshape(-1)) / p.scale
        z_c = z_p - factor.MP @ z_p
        rng = np.random.default_rng(int(seed))
        k = factor.M.shape[1]
        if rows.G.shape[0] == 0 or k == 0:
            V, method, acceptance = rng.standard_normal((n, k)), "conditional-gaussian", 1.0
        else:
            V, method, acceptance = _truncated(rng, n, factor.M, z_c, z_p, rows)
        Z = z_c + V @ factor.M.T  # (n, n_var)
        return self._checked(Z, request, rows, warp, method, acceptance, int(seed))

    # ------------------------------------------------------------------ the planner's rows
    def _rows(self, request: PlanRequest, warp: Warp | None) -> _Rows:
        """The request's equality and inequality rows, built by the planner's own builders (the same rows the
        plan met)."""
        p = self.planner
        frames = p.frames(request.n_frames, warp)
        T = request.duration_s(p.kernels.duration)
        limits, vmax = p._checked_limits(request), p._checked_velocity_limits(request)
        structure, values = p._structure(frames, request, T)
        b = values - structure.offset
        if not (request.score_bounds or limits is not None or vmax is not None):
            empty = np.zeros(0)
            return _Rows(structure.A, b, structure.key, np.zeros((0, p.n_var)), empty, empty)
        grid = p.grid(request.n_frames, warp) if limits is not None or vmax is not None else None
        active = p._active_set_of(frames, grid, structure, p.hessian(frames, request), request, T)
        lo, hi = p._bounds(active, grid, request, T, limits, vmax)
        return _Rows(structure.A, b, structure.key, active.G, lo, hi)

    def _factor(self, rows: _Rows) -> _Conditional:
        def build() -> _Conditional:
            n_var = self.planner.n_var
            N = scipy.linalg.null_space(rows.A, rcond=1e-10) if rows.A.shape[0] else np.eye(n_var)
            if N.shape[1] == 0:
                M = np.zeros((n_var, 0))
            else:
                C = scipy.linalg.cholesky(N.T @ self.precision @ N, lower=True)
                M = scipy.linalg.solve_triangular(C, N.T, lower=True).T  # N C^-T
            return _Conditional(read_only(M, copy=False), read_only(M @ (M.T @ self.precision), copy=False))

        return self._factors.get_or(("conditional", rows.key), build)

    # ------------------------------------------------------------------ the check of every sample
    def _checked(self, Z: FloatArray, request: PlanRequest, rows: _Rows, warp: Warp | None, method: str,
                 acceptance: float, seed: int) -> SampleSet:
        """Trajectories of the scaled weights ``Z`` (n, n_var), each checked against every equality row and every
        limit on every frame (joint limits on the trajectory itself, velocity limits on its analytic velocity)."""
        p = self.planner
        grid = p.grid(request.n_frames, warp)
        T = request.duration_s(p.kernels.duration)
        residual = np.abs(Z @ rows.A.T - rows.b) if rows.A.shape[0] else np.zeros((Z.shape[0], 0))
        max_residual = float(residual.max()) if residual.size else 0.0
        if max_residual > 1e-6 * max(1.0, float(np.max(np.abs(rows.b), initial=0.0))):
            raise PlanError(f"a sampled plan misses its constraints by {max_residual:.3g}", constraint=None)
        X = trajectories(grid.x0[0], grid.J[0], Z)
        violation = 0.0
        limits, vmax = p._checked_limits(request), p._checked_velocity_limits(request)
        if limits is not None:
            violation = max(violation, float(np.max(np.maximum(limits[:, 0] - X, X - limits[:, 1]), initial=0.0)))
        if vmax is not None:
            V = trajectories(grid.x0[1], grid.J[1], Z) / T
            violation = max(violation, float(np.max(np.abs(V) - vmax, initial=0.0)))
        if request.score_bounds:
            lo, hi = p.score_box
            violation = max(violation, float(np.max(np.maximum(lo - Z, Z - hi), initial=0.0)))
        if violation > LIMIT_TOL:
            raise PlanError(f"a sampled plan violates a limit by {violation:.3g}", constraint=None)
        W = (p.centroid.reshape(-1) + Z * p.scale).reshape(Z.shape[0], *p.centroid.shape)
        return SampleSet(X, W, max_residual, max(violation, 0.0), method, acceptance, seed)


_SAMPLERS: weakref.WeakKeyDictionary[Planner, PlanSampler] = weakref.WeakKeyDictionary()
_SAMPLERS_LOCK = threading.Lock()


def sampler_for(planner: Planner) -> PlanSampler:
    """The planner's sampler, built once per planner (kept while the planner lives)."""
    with _SAMPLERS_LOCK:
        sampler = _SAMPLERS.get(planner)
        if sampler is None:
            sampler = _SAMPLERS[planner] = PlanSampler(planner)
        return sampler


def sample_plan(planner: ClassPlanner, request: PlanRequest, plan: PlanResult, n: int, seed: int) -> SampleSet:
    """``n`` sampled plans of ``request`` around its ``plan`` by a class's planner: objective ``warp`` through the
    plan's warp (the class's most likely warp for the request) and its amplitude prior, every other objective
    with the class's score prior in linear time (whatever the objective, the samples are the prior's: only for
    ``map`` and ``warp`` is the plan their mean)."""
    if request.objective == "warp" and planner.warp is not None:
        return sampler_for(planner.warp.amplitude).sample(request, plan, n, seed, planner.warp.warp_for(request))
    return sampler_for(planner.planner).sample(request, plan, n, seed)


def sample_cost(request: PlanRequest, n_dof: int, n_var: int, n: int) -> PlanCost:
    """What drawing ``n`` samples adds to a plan's cost (:func:`fpca.planning.cost.plan_cost`'s units): the
    null space of the equality rows (``m n_var^2``), each sample's trajectory and velocity (``2 n_frames n_dof
    n_var``), and with limits the rejection draws and the hit-and-run steps against every limit row; bytes of
    the samples, those row products and the document's numbers (~24 bytes each)."""
    m = len(request.constraints) * n_dof
    rows = limit_rows(request, n_dof, n_var)
    values = n * request.n_frames * n_dof
    steps = (BURN_IN_SWEEPS + n) * n_var if rows else 0  # hit-and-run, at most
    draws = REJECTION_BUDGET * n if rows else 0
    work = m * n_var**2 + n_var**3 + 2 * values * n_var + (draws + 2 * steps) * rows * n_var
    nbytes = 8 * (3 * values + 2 * n_var**2 + (steps + max(64, 4 * n)) * rows) + 24 * values
    return PlanCost(multiply_adds=int(work), nbytes=int(nbytes))


def trajectories(x0: FloatArray, J: FloatArray, Z: FloatArray) -> FloatArray:
    """``x0 + J z`` for each row of ``Z``: x0 (n_frames, n_dof), J (n_frames, n_dof, n_var), Z (n, n_var) ->
    (n, n_frames, n_dof)."""
    flat = J.reshape(-1, J.shape[-1]) @ Z.T  # (n_frames * n_dof, n)
    return np.ascontiguousarray(x0[None] + flat.T.reshape(Z.shape[0], *x0.shape))


def _truncated(rng: np.random.Generator, n: int, M: FloatArray, z_c: FloatArray, z_p: FloatArray,
               rows: _Rows) -> tuple[FloatArray, str, float]:
    """(V (n, k), method, acceptance) of the whitened coordinates of ``n`` draws inside ``lo <= G z <= hi``:
    exact rejection within a budget of draws; the samples it does not find by hit-and-run, started from an
    accepted draw (then the chain is in its stationary law from the first step: no burn-in) or else from the
    plan (``BURN_IN_SWEEPS`` sweeps of burn-in)."""
    GM = rows.G @ M  # (m_i, k)
    lo, hi = rows.lo - rows.G @ z_c, rows.hi - rows.G @ z_c  # bounds on GM v
    k = M.shape[1]
    kept: list[FloatArray] = []
    drawn = 0
    batch_size = max(64, 4 * n)
    while drawn < REJECTION_BUDGET * n and len(kept) < n:
        batch = rng.standard_normal((batch_size, k))
        drawn += batch_size
        g = batch @ GM.T
        kept += list(batch[np.all((g >= lo) & (g <= hi), axis=1)])
    acceptance = len(kept) / drawn
    if len(kept) >= n:
        return np.array(kept[:n]), "rejection", acceptance
    if kept:
        start, burn_in = kept[-1], 0
    else:  # the plan meets every row to LIMIT_TOL: the chain's bounds are relaxed by half of that
        start = np.asarray(np.linalg.lstsq(M, z_p - z_c, rcond=None)[0], dtype=np.float64)  # z_p - z_c in range(M)
        burn_in = BURN_IN_SWEEPS * k
    chain = _hit_and_run(rng, n - len(kept), GM, lo - LIMIT_TOL / 2, hi + LIMIT_TOL / 2, start, burn_in)
    return np.vstack([np.array(kept).reshape(len(kept), k), chain]), "hit-and-run", acceptance


def _hit_and_run(rng: np.random.Generator, n: int, GM: FloatArray, lo: FloatArray, hi: FloatArray,
                 v: FloatArray, burn_in: int) -> FloatArray:
    """``n`` hit-and-run samples of N(0, I_k) truncated to ``lo <= GM v <= hi`` from the feasible ``v``: after
    ``burn_in`` steps, one kept every sweep (k steps: as many random directions as dimensions)."""
    k = v.size
    g = GM @ v
    out = np.empty((n, k))
    steps = burn_in + k * n
    directions = rng.standard_normal((steps, k))
    directions /= np.linalg.norm(directions, axis=1, keepdims=True)
    along = directions @ GM.T  # (steps, m_i): every step's row products in one product
    with np.errstate(divide="ignore"):
        # rows a direction does not move (|a| ~ 0) give the chord 0 at both ends: no bound beyond the current point
        inverse = np.where(np.abs(along) > 1e-14, 1.0 / along, 0.0)
    uniforms = rng.random(steps)
    for step in range(steps):
        d, a, inv = directions[step], along[step], inverse[step]
        t1, t2 = (lo - g) * inv, (hi - g) * inv
        t_lo, t_hi = float(np.minimum(t1, t2).max()), float(np.maximum(t1, t2).min())
        t = _truncated_normal(-float(v @ d), min(t_lo, 0.0), max(t_hi, 0.0), float(uniforms[step]))
        v = v + t * d
        g = g + t * a
        kept = step + 1 - burn_in
        if kept > 0 and kept % k == 0:
            out[kept // k - 1] = v
    return out


def _truncated_normal(mean: float, lo: float, hi: float, u: float) -> float:
    """The ``u``-quantile of N(mean, 1) truncated to [lo, hi], by the inverse CDF in log space (exact in the
    tails: an interval on the right is mirrored to the left, where ``log Phi`` keeps its precision)."""
    a, b, sign = lo - mean, hi - mean, 1.0
    if a > -b:  # mostly right of the mean: mirror
        a, b, sign = -b, -a, -1.0
    la, lb = scipy.special.log_ndtr(a), scipy.special.log_ndtr(b)
    # log(Phi(a) + u (Phi(b) - Phi(a))) = log Phi(b) + log(u + (1 - u) Phi(a) / Phi(b))
    x = float(scipy.special.ndtri_exp(lb + math.log(u + (1.0 - u) * math.exp(la - lb))))
    return mean + sign * min(max(x, a), b)
