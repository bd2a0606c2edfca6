"""The optimal humanlike trajectory planner (Dai 2013, ch. 5), solved jointly over all postures' weights.

For a class's kernels the joint trajectory is ``x(t) = m + sum_k p_k (mu_k(t) + Phi_k(t) w_k)``. The weights
are scaled around the class centroid, ``w = c + D z`` with ``D = sqrt(diag(Sigma))`` of the class's score
prior ``Sigma`` (see :func:`score_prior`), so that

- the velocity-shape objective (thesis) is ``||D Phi (w - c)||^2 = ||D J z||^2`` over all output frames and
  joints (D: forward difference; the postures are orthonormal, so the sum over postures equals the
  joint-space norm),
- the Gaussian-prior objective ("map": the most likely scores under N(c, Sigma)) is ``z' R^-1 z`` with
  ``R = D^-1 Sigma D^-1`` (a correlation matrix, well conditioned thanks to the shrinkage),
- a mix is a weighted sum (each term scaled to unit mean curvature),
- and the score region (the class's min/max box) stays a box on z.

Equality constraints (position/velocity/acceleration of chosen joints at chosen instants) are rows of
``A z = b``. Without active inequalities the optimum is the closed form of the KKT system, an affine map of
``b`` cached per constraint structure. When the closed form leaves the score box or a joint/velocity limit,
the Goldfarb-Idnani dual active-set method starts from it and adds the most violated inequality row at a
time, on matrices cached per structure (limits on every frame at once), until none is violated: the
optimum of this strictly convex QP. Should it not converge, PIQP solves the QP with the limits on a growing
frame set. Infeasible requests are diagnosed
(which constraint cannot be met, by how much), not just reported as a solver status.

What is computed when (so a request pays only for what it changes): per planner, the prior's precision and its
Cholesky factor and the joint-space B-spline coefficients of every weight; per length (and warp), the basis at
every frame (its derivatives on first use) and, for the velocity objective, its Hessian (from the Gram matrix of
the differenced basis) and factor; per constraint layout (kinds, instants, names, free joints), the rows, from
the basis at the constrained instants only, and the gain, solved in the constraints' space (the m x m Schur
complement ``A H^-1 A'`` on the cached factor); per request, a gather of its values, one gain product and the
trajectory from the weights' coefficients (n_frames x n_basis x n_postures). Limits are checked on that
trajectory; only a request that leaves them builds the limit rows (per structure: the rows themselves, their
``H^-1 g`` computed as each enters the active set; the score box's ``H^-1`` once per Hessian).

Thread safety: one Planner serves concurrent :meth:`Planner.plan` calls from many threads, and each result is
bit-identical to the same request planned alone. Everything cached (grids, structures, Hessians, gains,
active-set rows) is a pure function of its key, read-only once stored, and held in a locked cache bounded in
bytes (:mod:`fpca.cache`: one total for every planner of the process): a value is built outside the
lock and the first one stored wins, so every caller of a key sees the same object. Nothing
mutable is shared between calls: the active-set kernel allocates its work arrays per call (and runs without
the GIL), and the PIQP fallback sets up a fresh solver per solve, because a re-solved PIQP solver carries state
from its previous solve (measured: differences of 1e-13 to 2e-9, sometimes another iteration count), which
would make a plan depend on the requests before it.
"""

from __future__ import annotations

import time
from dataclasses import dataclass
from functools import partial

import numpy as np
import piqp
import scipy.linalg
from numpy.typing import NDArray
from scipy.interpolate import BSpline

from fpca.arrays import read_only
from fpca.cache import LRU
from fpca.errors import InputError
from fpca.motion_kernels import ClassKernels
from fpca.planning.active_set import LIMIT_TOL, InequalityRows, dual_active_set, feasible, row_bounds
from fpca.planning.constraints import PlanError, PlanRequest, PlanResult
from fpca.planning.prior import score_prior
from fpca.registration.warp import Warp

FloatArray = NDArray[np.float64]
IntArray = NDArray[np.intp]
EQ_TOL = 1e-9  # equality residual accepted from the feasibility check (DOF units)
MAX_LIMIT_ROUNDS = 8
DIAGNOSIS_MAX_ROWS = 2000  # inequality rows the infeasibility diagnosis gives a slack each (else per limit, joint)


@dataclass(frozen=True, eq=False)
class _Grid:
    """Everything that depends on the number of output frames only (read-only arrays).

    ``J[r]`` maps scaled weights z to the r-th derivative (per unit normalised time) of the joint trajectory
    at every frame, shape (n_frames, n_dof, n_var); ``x0[r]`` is the same derivative of the centroid
    trajectory, shape (n_frames, n_dof).
    """

    n_frames: int
    warp: Warp | None  # real -> registered time of the kernels (None: the kernels' time is real time)
    J: tuple[FloatArray, FloatArray, FloatArray]
    x0: tuple[FloatArray, FloatArray, FloatArray]
    H_velocity: FloatArray  # (n_var, n_var), scaled to unit mean diagonal


@dataclass(frozen=True, eq=False)
class _Structure:
    """The equality rows of one constraint structure (which kinds, instants and joints), for one length
    and duration: ``A z = values * 1 - offset``. Built once, reused by every request of that structure (read-only
    arrays)."""

    A: FloatArray  # (m, n_var), already divided by T^r
    offset: FloatArray  # (m,), the centroid's value of each row (divided by T^r)
    labels: tuple[tuple[str, str, float, int], ...]  # (constraint label as messages quote it, kind, frame, joint)
    pinned: tuple[tuple[int, int, int], ...]  # (deriv, frame, joint) of rows on a frame
    key: tuple[object, ...]
    named: tuple[tuple[str, str, float, str], ...]  # (display name, kind, frame, joint name), as results report them
    joints: IntArray  # (m,) joint of each row
    position_rows: IntArray  # rows that constrain a position (checked against joint limits)


@dataclass(frozen=True, eq=False)
class _Frames:
    """What every plan of one length (and warp) needs, computed once: the basis at every output frame,
    (n_frames, n_basis) (read-only; its derivatives: :meth:`Planner._design_of`, on first use). A trajectory is
    ``design @ coefficients`` (n_basis per posture): n_frames x n_basis x n_postures multiply-adds, where the
    joint maps of :class:`_Grid` would cost n_frames x n_dof x n_var."""

    n_frames: int
    warp: Warp | None
    design: FloatArray


@dataclass(frozen=True, eq=False)
class _Layout:
    """How a request's constraint values become the rows' targets, per constraint layout (kinds, instants,
    names, free joints): ``targets = flat[take]`` with ``flat`` the constraints' values concatenated; the
    values at ``same[0]`` and ``same[1]`` (one joint constrained twice at one instant) must be equal."""

    structure: _Structure
    take: IntArray
    same: tuple[IntArray, IntArray]


def _structure_bytes(s: _Structure) -> int:
    """What a structure holds, weighed without walking its label tuples (a few dozen bytes a row)."""
    return s.A.nbytes + s.offset.nbytes + s.joints.nbytes + s.position_rows.nbytes + 256 * (len(s.labels) + 1)


def _layout_bytes(layout: _Layout) -> int:
    return _structure_bytes(layout.structure) + layout.take.nbytes + layout.same[0].nbytes + layout.same[1].nbytes


def _array_bytes(a: FloatArray) -> int:
    return int(a.nbytes)


def _active_set_bytes(rows: InequalityRows) -> int:
    """What inequality rows hold: their arrays (each buffer once) and their names, weighed without walking the
    names one object at a time (a row per frame and joint: 10^4 names at 2,400 frames took ~30 ms to walk)."""
    arrays = [v for v in vars(rows).values() if isinstance(v, np.ndarray)] + list(rows.factored)
    bases = {id(a if a.base is None else a.base): (a if a.base is None else a.base) for a in arrays}
    return sum(int(b.nbytes) for b in bases.values() if isinstance(b, np.ndarray)) + \
        sum(map(len, rows.names)) + 64 * (len(rows.names) + 1)


class Planner:
    """Plans humanlike trajectories for one motion class.

    Parameters
    ----------
    kernels : ClassKernels of the class (or pooled kernels with a class's centroid)
    centroid : scores the velocity shape follows and the prior is centred on, shape (n_postures,
        n_harmonics); default: the class's own centroid (mean score)
    covariance : prior covariance of the flattened scores, (n_var, n_var); default
        :func:`score_prior`: the class's score covariance (all postures jointly: scores of different
        postures are correlated) shrunk toward its diagonal by ``shrinkage``, plus ``local_variance`` of
        local B-spline deviations
    ridge : relative ridge on the velocity objective: a constant offset has no velocity, so without
        position constraints the objective would be singular along it
    """

    def __init__(self, kernels: ClassKernels, *, centroid: FloatArray | None = None,
                 covariance: FloatArray | None = None, shrinkage: float = 0.1, local_variance: float = 0.1,
                 ridge: float = 1e-8) -> None:
        self.kernels = kernels
        shape = (kernels.n_postures, kernels.n_harmonics)
        self.n_var = kernels.n_postures * kernels.n_harmonics
        self.n_dof = len(kernels.dof_names)
        self.centroid = read_only(kernels.centroid if centroid is None else centroid, np.float64)
        if self.centroid.shape != shape:
            raise InputError(f"centroid must have shape {shape}", field="centroid")
        cov = score_prior(kernels, shrinkage, local_variance) if covariance is None else np.asarray(covariance, float)
        if cov.shape != (self.n_var, self.n_var) or not np.all(np.diag(cov) > 0):
            raise InputError(f"covariance must be ({self.n_var}, {self.n_var}) with a positive diagonal",
                             field="covariance")
        # The arrays computed here and in the caches are held by no one else: frozen in place, not copied.
        self.scale = read_only(np.sqrt(np.diag(cov)), copy=False)  # D
        correlation = cov / np.outer(self.scale, self.scale)
        precision = np.linalg.inv(correlation)
        precision = (precision + precision.T) / (2 * np.mean(np.diag(precision)))
        self.precision = read_only(precision, copy=False)  # R^-1, unit mean diagonal
        self._prior_factor = read_only(scipy.linalg.cholesky(precision, lower=True), copy=False)
        self.ridge = ridge
        self._harmonics = read_only(np.stack([k.harmonics for k in kernels.posture_kernels]),  # (K, L, n_basis)
                                    copy=False)
        self._means = read_only(np.stack([k.mean for k in kernels.posture_kernels]), copy=False)  # (K, n_basis)
        # joint-space B-spline coefficients of the mean curves, (n_basis, n_dof), and of each score: (K L, n_basis
        # n_dof), score (k, l) -> harmonics[k, l] (outer) postures[k]
        self._mean_curves = read_only(self._means.T @ kernels.postures, np.float64)
        self._score_curves = read_only(np.einsum("klb,kd->klbd", self._harmonics, kernels.postures).reshape(
            self.n_var, -1), np.float64)
        # the same per scaled weight z (n_basis, n_dof n_var), and the centroid's (n_basis, n_dof)
        n_basis = self._means.shape[1]
        self._z_curves = read_only((self._score_curves * self.scale[:, None]).reshape(
            self.n_var, n_basis, self.n_dof).transpose(1, 2, 0).reshape(n_basis, -1), np.float64)
        self._centroid_curves = read_only(self._mean_curves + (self.centroid.reshape(-1) @ self._score_curves)
                                          .reshape(self._mean_curves.shape), np.float64)
        c = self.centroid.reshape(-1)
        #: The class's score region on the scaled weights z: (lower, upper), each shape (n_var,).
        self.score_box = (read_only((kernels.score_min.reshape(-1) - c) / self.scale, copy=False),
                          read_only((kernels.score_max.reshape(-1) - c) / self.scale, copy=False))
        basis = kernels.basis
        self._basis_functions = BSpline(basis.knots, np.eye(basis.n_basis), basis.degree, extrapolate=False)
        self._postures = read_only(np.ascontiguousarray(kernels.postures), np.float64)  # (K, n_dof)
        self._grids: LRU[_Grid] = LRU()
        self._frames: LRU[_Frames] = LRU()
        self._frames_derivatives: LRU[FloatArray] = LRU(size_of=_array_bytes)
        self._layouts: LRU[_Layout] = LRU(size_of=_layout_bytes)
        self._gains: LRU[tuple[FloatArray, float]] = LRU(size_of=lambda g: g[0].nbytes + 64)
        self._hessians: LRU[FloatArray] = LRU(size_of=_array_bytes)
        self._factors: LRU[FloatArray] = LRU(size_of=_array_bytes)
        self._active_sets: LRU[InequalityRows] = LRU(size_of=_active_set_bytes)

    # ------------------------------------------------------------------ precomputation
    def grid(self, n_frames: int, warp: Warp | None = None) -> _Grid:
        """The joint maps of every frame (for limit rows on every frame), computed once and kept."""
        key = (n_frames, None if warp is None else warp.key)
        return self._grids.get_or(key, lambda: self._build_grid(n_frames, warp))

    def _build_grid(self, n_frames: int, warp: Warp | None) -> _Grid:
        tau = np.linspace(0.0, 1.0, n_frames)
        J, x0 = zip(*(self._maps_at(tau, r, warp) for r in range(3)), strict=True)
        J = tuple(read_only(a, copy=False) for a in J)
        x0 = tuple(read_only(a, copy=False) for a in x0)
        H = self._velocity_hessian(self.frames(n_frames, warp))
        return _Grid(n_frames, warp, (J[0], J[1], J[2]), (x0[0], x0[1], x0[2]), H)

    def frames(self, n_frames: int, warp: Warp | None = None) -> _Frames:
        """The design matrices of one length (and warp), computed once and kept."""
        key = (n_frames, None if warp is None else warp.key)
        return self._frames.get_or(key, lambda: self._build_frames(n_frames, warp))

    def _build_frames(self, n_frames: int, warp: Warp | None) -> _Frames:
        return _Frames(n_frames, warp, read_only(self._design(np.linspace(0.0, 1.0, n_frames), 0, warp), copy=False))

    def _design_of(self, frames: _Frames, r: int) -> FloatArray:
        """The basis's ``r``-th derivative per unit normalised real time at every frame, (n_frames, n_basis)."""
        if r == 0:
            return frames.design
        key = (frames.n_frames, None if frames.warp is None else frames.warp.key, r)
        return self._frames_derivatives.get_or(key, lambda: read_only(
            self._design(np.linspace(0.0, 1.0, frames.n_frames), r, frames.warp), copy=False))

    def _velocity_hessian(self, frames: _Frames) -> FloatArray:
        """``dJ' dJ`` of the joint maps' forward differences (unit mean diagonal), through the Gram matrix ``Q``
        of the differenced basis: entry ``(kl, k'l')`` is ``(h_kl' Q h_k'l') (p_k . p_k') s_kl s_k'l'``;
        ``n_frames n_basis^2 + n_var^2 n_basis`` multiply-adds instead of ``n_frames n_dof n_var^2``."""
        dB = np.diff(frames.design, axis=0)  # (n_frames - 1, n_basis)
        K, L, n_basis = self._harmonics.shape
        harm = self._harmonics.reshape(K * L, n_basis)
        H = harm @ (dB.T @ dB) @ harm.T  # (K L, K L)
        H *= np.repeat(np.repeat(self._postures @ self._postures.T, L, axis=0), L, axis=1)
        H *= np.outer(self.scale, self.scale)
        H = (H + H.T) / 2
        H /= np.trace(H) / self.n_var
        return read_only(H, copy=False)

    def _design(self, tau: FloatArray, deriv: int, warp: Warp | None) -> FloatArray:
        """The basis's ``deriv``-th derivative per unit normalised real time at ``tau``, shape (n_t, n_basis).

        Through a warp ``s = h(t)`` by the chain rule: ``B(h)``, ``B'(h) h'``, ``B''(h) h'^2 + B'(h) h''``.
        """
        basis = self._basis_functions  # every basis function at once, straight from the knots (no sparse matrix)
        if warp is None:
            return np.asarray(basis(tau, nu=deriv))
        s = warp(tau)
        if deriv == 0:
            return np.asarray(basis(s, nu=0))
        h1 = warp(tau, 1)[:, None]
        if deriv == 1:
            return np.asarray(basis(s, nu=1) * h1)
        return np.asarray(basis(s, nu=2) * h1**2 + basis(s, nu=1) * warp(tau, 2)[:, None])

    def _maps_at(self, tau: FloatArray, deriv: int, warp: Warp | None = None) -> tuple[FloatArray, FloatArray]:
        """(J (n_t, n_dof, n_var), x0 (n_t, n_dof)) of the ``deriv``-th derivative at normalised times: the
        basis there times the joint-space coefficients of each scaled weight and of the centroid."""
        design = self._design(tau, deriv, warp)  # (n_t, n_basis)
        J = (design @ self._z_curves).reshape(len(tau), self.n_dof, self.n_var)
        x0 = design @ self._centroid_curves + (self.kernels.mean_posture if deriv == 0 else 0.0)
        return J, x0

    def hessian(self, grid: _Grid | _Frames, request: PlanRequest) -> FloatArray:
        """The objective's Hessian in z (the linear term is zero: both targets are z = 0)."""
        return self._hessians.get_or(self._hessian_key(grid, request), lambda: self._build_hessian(grid, request))

    @staticmethod
    def _hessian_key(grid: _Grid | _Frames, request: PlanRequest) -> tuple[object, ...]:
        if request.objective in ("map", "warp"):  # the prior's: the same for every length and warp
            return ("prior",)
        return (grid.n_frames, None if grid.warp is None else grid.warp.key, request.objective, request.weights)

    def _build_hessian(self, grid: _Grid | _Frames, request: PlanRequest) -> FloatArray:
        if request.objective in ("map", "warp"):
            return self.precision
        frames = grid if isinstance(grid, _Frames) else self.frames(grid.n_frames, grid.warp)
        H = self._velocity_hessian(frames) + self.ridge * np.eye(self.n_var)
        if request.objective == "velocity":
            return read_only(H, copy=False)
        wv, wp = request.weights
        return read_only(wv * H + wp * self.precision, copy=False)

    def _factor(self, frames: _Frames, H: FloatArray, request: PlanRequest) -> FloatArray:
        """The lower Cholesky factor ``L`` of the Hessian, ``H = L L'`` (n_var, n_var), once per Hessian (the
        prior's: once per planner)."""
        if self._hessian_key(frames, request) == ("prior",):
            return self._prior_factor
        return self._factors.get_or(self._hessian_key(frames, request),
                                    lambda: read_only(scipy.linalg.cholesky(H, lower=True), copy=False))

    def _inverse(self, frames: _Frames, H: FloatArray, request: PlanRequest) -> FloatArray:
        """``H^-1`` (n_var, n_var), once per Hessian: the score box's products for every structure."""
        L = self._factor(frames, H, request)
        return self._factors.get_or(("inverse", self._hessian_key(frames, request)),
                                    lambda: read_only(scipy.linalg.cho_solve((L, True), np.eye(self.n_var)),
                                                      copy=False))

    # ------------------------------------------------------------------ planning
    def plan(self, request: PlanRequest, warp: Warp | None = None) -> PlanResult:
        """Solve one request; raises :class:`PlanError` naming the constraint that cannot be met.

        ``warp`` maps the request's normalised real time to the kernels' registered time (see
        :mod:`fpca.planning.warp_planner`); constraints, limits and the returned trajectory are in real time.
        """
        start = time.perf_counter()
        if request.objective == "warp" and warp is None:
            raise InputError("objective 'warp' needs kernels with a phase part (a kernel set of format 3 built "
                             "from recordings with landmarks); plan these with 'map'", field="objective")
        frames = self.frames(request.n_frames, warp)
        T = request.duration_s(self.kernels.duration)
        limits = self._checked_limits(request)
        vmax = self._checked_velocity_limits(request)
        structure, values = self._structure(frames, request, T)
        b = values - structure.offset
        self._check_against_limits(structure, values, limits)
        H = self.hessian(frames, request)
        z = self._closed_form(frames, H, structure, b, request)
        method, status, iterations = "closed-form", "solved", 0
        limit_frames: tuple[int, ...] = ()
        trajectory = None if limits is None else self._trajectory(frames, self._weights(z), T, 0)
        if (request.score_bounds or limits is not None or vmax is not None) and \
                not self._within(z, frames, T, trajectory, request, limits, vmax):
            grid = self.grid(request.n_frames, warp) if limits is not None or vmax is not None else None
            active = self._active_set_of(frames, grid, structure, H, request, T)
            lo, hi = self._bounds(active, grid, request, T, limits, vmax)
            solved = dual_active_set(active, b, lo, hi, self.n_var)
            if solved is None:
                z, status, iterations, limit_frames = self._solve_qp(
                    H, structure, b, self.grid(request.n_frames, warp), request, T, limits)
                method, trajectory = "piqp", None
            elif solved[1]:  # (no step: the closed form met every row after all, to the rounding of the check)
                (z, iterations), method, trajectory = solved, "active-set", None
        return self._result(z, frames, structure, values, T, H, request.objective, method, status, iterations,
                            limit_frames, time.perf_counter() - start, trajectory)

    def _weights(self, z: FloatArray) -> FloatArray:
        """The harmonic scores of scaled weights z, (n_postures, n_harmonics)."""
        return np.asarray((self.centroid.reshape(-1) + self.scale * z).reshape(self.centroid.shape))

    def _within(self, z: FloatArray, frames: _Frames, T: float, trajectory: FloatArray | None, request: PlanRequest,
                limits: FloatArray | None, vmax: FloatArray | None) -> bool:
        """Whether z meets the score box and the limits on every frame (to LIMIT_TOL): read off the trajectory
        (n_frames x n_basis per posture), not off the limit rows (n_frames x n_dof x n_var)."""
        if request.score_bounds and not feasible(z, *self.score_box):
            return False
        if limits is not None and trajectory is not None and not feasible(trajectory, limits[:, 0], limits[:, 1]):
            return False
        return vmax is None or feasible(self._trajectory(frames, self._weights(z), T, 1), -vmax, vmax)

    def _checked_limits(self, request: PlanRequest) -> FloatArray | None:
        if request.joint_limits is None:
            return None
        lim = np.asarray(request.joint_limits, dtype=np.float64)
        if lim.shape != (self.n_dof, 2) or not all(lo <= hi for lo, hi in lim.tolist()):  # (False for a NaN too)
            raise InputError(f"joint_limits must be ({self.n_dof}, 2) [lower, upper] with lower <= upper",
                             field="joint_limits")
        return lim

    def _checked_velocity_limits(self, request: PlanRequest) -> FloatArray | None:
        if request.velocity_limits is None:
            return None
        vmax = np.asarray(request.velocity_limits, dtype=np.float64).reshape(-1)
        if vmax.shape != (self.n_dof,) or not np.all(vmax > 0):
            raise InputError(f"velocity_limits must be {self.n_dof} positive values (rad/s)",
                             field="velocity_limits")
        return vmax

    # ------------------------------------------------------------------ equality rows
    def _structure(self, frames: _Frames, request: PlanRequest, T: float) -> tuple[_Structure, FloatArray]:
        """The cached rows of this request's constraint structure and its constrained values, shape (m,).

        Looked up by the constraints' layout (kinds, instants, names, which joints are free), so a request whose
        layout was seen costs one concatenation and one gather; a new layout is parsed (and checked) once."""
        cons = request.constraints
        flat = np.concatenate([c.values for c in cons]) if cons else np.zeros(0)
        key = (request.n_frames, T, None if frames.warp is None else frames.warp.key,
               tuple((c.kind, c.frame, c.time, c.name, c.values.size) for c in cons), np.isnan(flat).tobytes())
        layout = self._layouts.get_or(key, lambda: self._build_layout(frames, request, T))
        a, b = layout.same
        if a.size and not np.array_equal(flat[a], flat[b]):
            self._build_layout(frames, request, T)  # raises: which constraints contradict each other
        return layout.structure, flat[layout.take]

    def _build_layout(self, frames: _Frames, request: PlanRequest, T: float) -> _Layout:
        """Parse the request's constraints into rows (raising on values of the wrong size, frames outside the
        output, and one joint given two values at one instant)."""
        key_parts = []
        take: list[int] = []
        same_a: list[int] = []
        same_b: list[int] = []
        seen: dict[tuple[int, float], tuple[str, FloatArray, FloatArray]] = {}  # -> (label, values, flat index)
        base = 0
        for con in request.constraints:
            if con.values.shape != (self.n_dof,):
                raise InputError(f"constraint {con.label}: {con.values.size} values for {self.n_dof} joints "
                                 f"({', '.join(self.kernels.dof_names)})", field="values")
            deriv, tau = con.deriv, round(con.tau(request.n_frames), 12)
            free = np.isnan(con.values)
            index = np.where(free, -1, base + np.arange(self.n_dof))
            previous = seen.get((deriv, tau))
            if previous is not None:  # the same instant again: equal values need no row, others contradict
                both = ~free & ~np.isnan(previous[1])
                clash = np.flatnonzero(both & (con.values != previous[1]))
                if clash.size:
                    d = int(clash[0])
                    raise PlanError(f"constraints {previous[0]} and {con.label} contradict each other: {con.kind} "
                                    f"of {self.kernels.dof_names[d]} at frame {tau * (request.n_frames - 1):g} is "
                                    f"{previous[1][d]:.6g} and {con.values[d]:.6g}", constraint=con.display_name)
                same_a.extend(previous[2][both].tolist())
                same_b.extend(index[both].tolist())
                free = free | both
                merged = np.isnan(previous[1])
                seen[(deriv, tau)] = (previous[0], np.where(merged, con.values, previous[1]),
                                      np.where(merged, index, previous[2]))
            else:
                seen[(deriv, tau)] = (con.label, con.values, index)
            joints = tuple(np.flatnonzero(~free).tolist())
            take.extend(base + j for j in joints)
            key_parts.append((deriv, tau, joints, con.label, con.kind, con.display_name))
            base += con.values.size
        # The exact duration, not a rounded one: a structure must be a pure function of its key (a rounded key
        # would hand a request the rows built for a slightly different duration of whichever request came first).
        key = (request.n_frames, T, None if frames.warp is None else frames.warp.key, tuple(key_parts))
        return _Layout(self._build_structure(frames, key_parts, T, key), read_only(np.array(take, dtype=np.intp)),
                       (read_only(np.array(same_a, dtype=np.intp)), read_only(np.array(same_b, dtype=np.intp))))

    def _build_structure(self, frames: _Frames, parts: list[tuple[int, float, tuple[int, ...], str, str, str]],
                         T: float, key: tuple[object, ...]) -> _Structure:
        """The rows, evaluated from the basis at the constrained instants only (one map per derivative)."""
        maps = {}
        for deriv in {p[0] for p in parts}:
            taus = sorted({p[1] for p in parts if p[0] == deriv})
            J, x0 = self._maps_at(np.array(taus), deriv, frames.warp)
            maps.update({(deriv, t): (J[i], x0[i]) for i, t in enumerate(taus)})
        A: list[FloatArray] = [np.zeros((0, self.n_var))]
        offset: list[FloatArray] = [np.zeros(0)]
        labels: list[tuple[str, str, float, int]] = []
        pinned: list[tuple[int, int, int]] = []
        named: list[tuple[str, str, float, str]] = []
        joint_of: list[int] = []
        positions: list[int] = []
        for deriv, tau, joints, label, kind, shown in parts:
            frame = tau * (frames.n_frames - 1)
            on_frame = abs(frame - round(frame)) < 1e-9
            J_r, x0_r = maps[(deriv, tau)]
            rows = list(joints)
            if deriv == 0:
                positions.extend(range(len(joint_of), len(joint_of) + len(rows)))
            A.append(J_r[rows] * T**-deriv)
            offset.append(x0_r[rows] * T**-deriv)
            at = int(round(frame)) if on_frame else frame
            labels.extend((label, kind, frame, d) for d in rows)
            named.extend((shown, kind, at, self.kernels.dof_names[d]) for d in rows)
            joint_of.extend(rows)
            if on_frame:
                pinned.extend((deriv, int(round(frame)), d) for d in rows)
        return _Structure(read_only(np.concatenate(A), copy=False), read_only(np.concatenate(offset), copy=False),
                          tuple(labels), tuple(pinned), key, tuple(named), read_only(np.array(joint_of, dtype=np.intp)),
                          read_only(np.array(positions, dtype=np.intp)))

    def _check_against_limits(self, structure: _Structure, values: FloatArray, limits: FloatArray | None) -> None:
        if limits is None:
            return
        bounds, targets, joints = limits.tolist(), values.tolist(), structure.joints.tolist()
        if all(bounds[joints[r]][0] - LIMIT_TOL <= targets[r] <= bounds[joints[r]][1] + LIMIT_TOL
               for r in structure.position_rows.tolist()):
            return
        for (label, kind, _, d), named, value in zip(structure.labels, structure.named, values, strict=True):
            lo, hi = limits[d]
            if kind == "position" and not lo - LIMIT_TOL <= value <= hi + LIMIT_TOL:
                raise PlanError(f"constraint {label}: {self.kernels.dof_names[d]} = {value:.6g} rad is outside "
                                f"its joint limits [{lo:.6g}, {hi:.6g}]", constraint=named[0])

    # ------------------------------------------------------------------ equality-only closed form
    def _closed_form(self, frames: _Frames, H: FloatArray, structure: _Structure, b: FloatArray,
                     request: PlanRequest) -> FloatArray:
        if structure.A.shape[0] == 0:
            return np.zeros(self.n_var)
        gain, miss = self._gain(frames, H, structure, request)
        z = gain @ b
        if miss > 0.1 * EQ_TOL:  # the rows may not all be met: look (|A z - b| <= miss |b|_inf, to rounding)
            residual = structure.A @ z - b
            if np.max(np.abs(residual)) > EQ_TOL * max(1.0, float(np.max(np.abs(b)))):
                self._raise_unmeetable(structure, residual)
        return np.asarray(z)

    def _gain(self, frames: _Frames, H: FloatArray, structure: _Structure, request: PlanRequest
              ) -> tuple[FloatArray, float]:
        """The map b -> z minimising z'Hz subject to A z = b: H^-1 A' (A H^-1 A')^+ (pseudo-inverse, so that
        consistent redundant rows are fine and inconsistent ones show up as a residual), and how far it may
        miss the rows: ``max_i sum_j |(A gain - I)_ij|``, the bound of ``|A z - b|_inf / |b|_inf`` (zero but
        for rounding when the rows are independent, so a request need not compute its residual).

        Solved in the constraints' space (m x m, m = rows) on the Hessian's cached Cholesky factor ``L``
        (:meth:`_factor`): with ``M = A L^-T`` (m, n_var), ``gain = L^-T M' (M M')^+``, the Schur
        complement ``M M' = A H^-1 A'`` pseudo-inverted through its eigenvalues, cut at 1e-10 of the largest
        (rcond 1e-5 on M's singular values, as ``pinv(M)`` would: ``M^+ = M' (M M')^+``). A new structure costs
        ``2 m n_var^2`` multiply-adds and an (m, m) eigen-decomposition. With more rows than weights (m > n_var:
        redundant by construction) M itself is pseudo-inverted, m n_var^2 rather than m^3 (1,000 constraints on 4
        joints: 0.1 s instead of 16 s)."""
        def build() -> tuple[FloatArray, float]:
            L = self._factor(frames, H, request)
            M = scipy.linalg.solve_triangular(L, structure.A.T, lower=True, check_finite=False).T  # (m, n_var)
            if M.shape[0] > self.n_var:
                right = np.linalg.pinv(M, rcond=1e-5)
            else:
                lam, V = np.linalg.eigh(M @ M.T)
                keep = lam > 1e-10 * max(float(lam[-1]), 0.0)
                right = M.T @ ((V[:, keep] / lam[keep]) @ V[:, keep].T)
            gain = scipy.linalg.solve_triangular(L.T, right, lower=False, check_finite=False)
            miss = np.abs(structure.A @ gain - np.eye(M.shape[0])).sum(axis=1).max()
            return read_only(gain, copy=False), float(miss)

        return self._gains.get_or((structure.key, request.objective, request.weights), build)

    def _raise_unmeetable(self, structure: _Structure, residual: FloatArray) -> None:
        worst = int(np.argmax(np.abs(residual)))
        label, kind, frame, d = structure.labels[worst]
        rank = np.linalg.matrix_rank(structure.A)
        raise PlanError(
            f"the kernels cannot meet constraint {label}: {kind} of {self.kernels.dof_names[d]} at frame {frame:g} "
            f"misses by {abs(residual[worst]):.3g}; {structure.A.shape[0]} constrained values but only {rank} "
            f"independent ones are reachable with {self.kernels.n_postures} postures x {self.kernels.n_harmonics} "
            f"harmonics (add harmonics{self._posture_hint()}, or drop or move constraints)",
            constraint=structure.named[worst][0])

    def _posture_hint(self) -> str:
        if self.kernels.n_postures >= self.n_dof:
            return ""
        return (f"; the {self.kernels.n_postures} postures span only {self.kernels.n_postures} of the {self.n_dof} "
                "joint dimensions: keep all postures")

    # ------------------------------------------------------------------ inequalities: active set
    def _active_set_of(self, frames: _Frames, grid: _Grid | None, structure: _Structure, H: FloatArray,
                       request: PlanRequest, T: float) -> InequalityRows:
        """The inequality rows of this structure and objective (``grid``: the joint maps, when limits are asked)."""
        key = ("active", structure.key, request.objective, request.weights, request.score_bounds,
               request.joint_limits is not None, request.velocity_limits is not None)
        return self._active_sets.get_or(key, lambda: self._build_active_set(frames, grid, structure, H, request, T))

    def _build_active_set(self, frames: _Frames, grid: _Grid | None, structure: _Structure, H: FloatArray,
                          request: PlanRequest, T: float) -> InequalityRows:
        G, offset, kinds, joints, rows_frames, names = [], [], [], [], [], []
        designs: list[FloatArray] = []
        design_rows: list[IntArray] = [np.zeros(self.n_var if request.score_bounds else 0, dtype=np.intp)]
        pinned = set(structure.pinned)
        if request.score_bounds:
            G.append(np.eye(self.n_var))
            offset.append(np.zeros(self.n_var))
            kinds.append(np.zeros(self.n_var, dtype=np.intp))
            joints.append(np.zeros(self.n_var, dtype=np.intp))
            rows_frames.append(np.arange(self.n_var, dtype=np.intp))
            names += [f"score bound of posture {k} harmonic {h}" for k in range(self.kernels.n_postures)
                      for h in range(self.kernels.n_harmonics)]
        for kind, deriv, present in ((1, 0, request.joint_limits is not None),
                                     (2, 1, request.velocity_limits is not None)):
            if not present or grid is None:
                continue
            # rows pinned by an equality constraint on the same frame and joint are met by it
            rows = [(f, d) for f in range(grid.n_frames) for d in range(self.n_dof) if (deriv, f, d) not in pinned]
            f_idx, d_idx = (np.array(x, dtype=np.intp) for x in zip(*rows, strict=True))
            G.append(grid.J[deriv][f_idx, d_idx] / T**deriv)
            designs.append(self._design_of(frames, deriv) / T**deriv)
            design_rows.append(f_idx + sum(len(d) for d in designs[:-1]))
            offset.append(grid.x0[deriv][f_idx, d_idx] / T**deriv)
            kinds.append(np.full(len(rows), kind, dtype=np.intp))
            joints.append(d_idx)
            rows_frames.append(f_idx)
            what = "joint limit" if kind == 1 else "velocity limit"
            names += [f"{what} of {self.kernels.dof_names[d]} at frame {f}" for f, d in rows]
        return InequalityRows.build(H, structure.A, np.vstack(G), offset=np.concatenate(offset),
                                    kinds=np.concatenate(kinds), joints=np.concatenate(joints),
                                    frames=np.concatenate(rows_frames), names=tuple(names),
                                    factor=self._factor(frames, H, request),
                                    inverse=self._inverse(frames, H, request) if request.score_bounds else None,
                                    factored=None if not designs else (np.vstack(designs), np.concatenate(design_rows),
                                                                       self._z_curves.reshape(-1, self.n_var)))

    def _bounds(self, active: InequalityRows, grid: _Grid | None, request: PlanRequest, T: float,
                limits: FloatArray | None, vmax: FloatArray | None) -> tuple[FloatArray, FloatArray]:
        """Lower and upper bounds of every inequality row for this request, each shape (m_i,)."""
        return row_bounds(active, self.score_box, limits, vmax)

    # ------------------------------------------------------------------ inequalities: PIQP fallback
    def _ineq_rows_at(self, grid: _Grid, request: PlanRequest, T: float, limits: FloatArray | None,
                      frames: IntArray) -> tuple[FloatArray, FloatArray, FloatArray, list[str]]:
        """(G, h_l, h_u, names) of joint limits at ``frames`` and velocity limits on every frame."""
        G, lo, hi, names = [], [], [], []
        if limits is not None and frames.size:
            G.append(grid.J[0][frames].reshape(-1, self.n_var))
            x0 = grid.x0[0][frames]
            lo.append((limits[:, 0] - x0).reshape(-1))
            hi.append((limits[:, 1] - x0).reshape(-1))
            names += [f"joint limit of {self.kernels.dof_names[d]} at frame {f}" for f in frames
                      for d in range(self.n_dof)]
        vmax = self._checked_velocity_limits(request)
        if vmax is not None:
            G.append(grid.J[1].reshape(-1, self.n_var) / T)
            v0 = grid.x0[1] / T
            lo.append((-vmax - v0).reshape(-1))
            hi.append((vmax - v0).reshape(-1))
            names += [f"velocity limit of {self.kernels.dof_names[d]} at frame {f}" for f in range(grid.n_frames)
                      for d in range(self.n_dof)]
        if not G:
            return np.zeros((0, self.n_var)), np.zeros(0), np.zeros(0), []
        return np.vstack(G), np.concatenate(lo), np.concatenate(hi), names

    def _violated_frames(self, z: FloatArray, grid: _Grid, limits: FloatArray | None) -> IntArray:
        if limits is None:
            return np.zeros(0, dtype=np.intp)
        x = grid.x0[0] + grid.J[0] @ z
        bad = (x < limits[:, 0] - LIMIT_TOL) | (x > limits[:, 1] + LIMIT_TOL)
        return np.flatnonzero(bad.any(axis=1))

    def _solve_qp(self, H: FloatArray, structure: _Structure, b: FloatArray, grid: _Grid, request: PlanRequest,
                  T: float, limits: FloatArray | None) -> tuple[FloatArray, str, int, tuple[int, ...]]:
        """PIQP with the inequalities; joint limits on a growing frame set until every frame is met."""
        constrained = {int(round(f)) for _, _, f, _ in structure.labels}
        frames = np.array(sorted(set(range(0, grid.n_frames, request.limit_stride)) | constrained
                                 | {grid.n_frames - 1}), dtype=np.intp) if limits is not None else \
            np.zeros(0, dtype=np.intp)
        iterations = 0
        for _ in range(MAX_LIMIT_ROUNDS):
            G, h_l, h_u, names = self._ineq_rows_at(grid, request, T, limits, frames)
            z, status, iters = self._piqp(H, structure, b, G, h_l, h_u, request)
            iterations += iters
            if status != "solved":
                self._raise_infeasible(structure, b, G, h_l, h_u, names, request, status)
            z = self._polish(z, structure, b)
            violated = self._violated_frames(z, grid, limits)
            if violated.size == 0:
                return z, status, iterations, tuple(int(f) for f in frames)
            frames = np.union1d(frames, violated)
        raise PlanError(f"joint limits still violated after {MAX_LIMIT_ROUNDS} rounds of adding frames "
                        f"(frames {violated[:10].tolist()})", constraint="joint_limits")

    def _piqp(self, H: FloatArray, structure: _Structure, b: FloatArray, G: FloatArray, h_l: FloatArray,
              h_u: FloatArray, request: PlanRequest) -> tuple[FloatArray, str, int]:
        """One PIQP solve on a solver of its own: set up per call, never shared or re-solved (see the module
        docstring: a re-solved solver's answer depends on its previous solve)."""
        has_eq, has_g = structure.A.shape[0] > 0, G.shape[0] > 0
        box = self.score_box if request.score_bounds else (None, None)
        solver = piqp.DenseSolver()
        solver.settings.verbose = False
        solver.settings.eps_abs = 1e-10
        solver.settings.eps_rel = 1e-10
        solver.settings.max_iter = 200
        solver.setup(P=np.asfortranarray(H), c=np.zeros(self.n_var), A=_f(structure.A) if has_eq else None,
                     b=b if has_eq else None, G=_f(G) if has_g else None, h_l=h_l if has_g else None,
                     h_u=h_u if has_g else None, x_l=box[0], x_u=box[1])
        status = solver.solve()
        name = "solved" if status == piqp.PIQP_SOLVED else str(status).rsplit(".", 1)[-1]
        return np.array(solver.result.x, copy=True), name, int(solver.result.info.iter)

    def _polish(self, z: FloatArray, structure: _Structure, b: FloatArray) -> FloatArray:
        """Remove the interior-point method's last ~1e-10 of equality residual (minimal-norm correction)."""
        if structure.A.shape[0] == 0:
            return z
        r = b - structure.A @ z
        return z + np.linalg.lstsq(structure.A, r, rcond=None)[0]

    def _raise_infeasible(self, structure: _Structure, b: FloatArray, G: FloatArray, h_l: FloatArray,
                          h_u: FloatArray, names: list[str], request: PlanRequest, status: str) -> None:
        """Solve with a slack on every inequality; the largest slack names what cannot be met."""
        n = self.n_var
        if request.score_bounds:
            lo, hi = self.score_box
            G = np.vstack([np.eye(n), G])
            h_l, h_u = np.concatenate([lo, h_l]), np.concatenate([hi, h_u])
            names = [f"score bound of posture {k} harmonic {h}" for k in range(self.kernels.n_postures)
                     for h in range(self.kernels.n_harmonics)] + names
        # a slack per row, or, past DIAGNOSIS_MAX_ROWS rows (a dense identity of m^2 would not fit the memory
        # budget), one per limit and joint shared by its frames: E (rows, slacks) maps each row to its slack
        if G.shape[0] <= DIAGNOSIS_MAX_ROWS:
            E = np.eye(G.shape[0])
        else:
            groups = [name.split(" at frame ")[0] for name in names]
            index = {g: i for i, g in enumerate(dict.fromkeys(groups))}
            E = np.zeros((G.shape[0], len(index)))
            E[np.arange(G.shape[0]), [index[g] for g in groups]] = 1.0
            names = list(index)
        m = E.shape[1]
        # variables [z, s (m)]: minimise the sum of slacks (+ a tiny ridge for uniqueness)
        P = np.zeros((n + m, n + m))
        P[np.diag_indices_from(P)] = 1e-8
        c = np.concatenate([np.zeros(n), np.ones(m)])
        Gs = np.block([[G, -E], [-G, -E]])
        hs_u = np.concatenate([h_u, -h_l])
        finite = np.isfinite(hs_u)
        solver = piqp.DenseSolver()
        solver.settings.verbose = False
        x_l = np.concatenate([np.full(n, -np.inf), np.zeros(m)])
        A_s = np.hstack([structure.A, np.zeros((structure.A.shape[0], m))])
        solver.setup(P=np.asfortranarray(P), c=c, A=_f(A_s) if structure.A.shape[0] else None,
                     b=b if structure.A.shape[0] else None, G=_f(Gs[finite]), h_l=None, h_u=hs_u[finite], x_l=x_l,
                     x_u=None)
        if solver.solve() != piqp.PIQP_SOLVED:
            raise PlanError(f"no plan meets the constraints and limits (solver status {status}); the slack "
                            "diagnosis did not converge either", constraint=None)
        slack = solver.result.x[n:]
        worst = int(np.argmax(slack))
        what = names[worst]
        raise PlanError(f"the constraints cannot be met within the {what} (short by {slack[worst]:.3g}); "
                        "relax that limit or move the constraints", constraint=what)

    # ------------------------------------------------------------------ result
    def _result(self, z: FloatArray, frames: _Frames, structure: _Structure, values: FloatArray, T: float,
                H: FloatArray, objective: str, method: str, status: str, iterations: int,
                limit_frames: tuple[int, ...], elapsed: float, trajectory: FloatArray | None = None) -> PlanResult:
        """``trajectory``: z's, when the caller has it."""
        achieved = structure.A @ z + structure.offset if structure.A.shape[0] else np.zeros(0)
        w = self._weights(z)
        trajectory = self._trajectory(frames, w, T, 0) if trajectory is None else trajectory
        return PlanResult(trajectory=trajectory, derivative=partial(self._trajectory, frames,
                          w, T), weights=w, objective=objective, objective_value=float(z @ H @ z), method=method,
                          status=status, iterations=iterations, solve_time_s=elapsed, residual_labels=structure.named,
                          residual_targets=values, residual_achieved=achieved, limit_frames=limit_frames,
                          frame_rate=(frames.n_frames - 1) / T, dof_names=self.kernels.dof_names)

    def _trajectory(self, frames: _Frames, weights: FloatArray, T: float, r: int) -> FloatArray:
        """The ``r``-th time derivative (per second^r) of the trajectory of scores ``weights`` (K, L) at every
        frame, (n_frames, n_dof): the postures' curves from their B-spline coefficients ``mean_k + H_k' w_k``,
        ``design_r @ (coefficients' postures)``, the coefficients' part of the scores one product."""
        x = self._design_of(frames, r) @ (self._mean_curves + (weights.reshape(-1) @ self._score_curves)
                                          .reshape(self._mean_curves.shape))
        if r == 0:
            return np.asarray(x + self.kernels.mean_posture)
        # np.float64's power: a duration near 1e308 s gives inf (and derivatives 0), not an OverflowError
        with np.errstate(over="ignore", invalid="ignore", divide="ignore"):
            return np.asarray(x / np.float64(T) ** r)

    def mean_trajectory(self, n_frames: int, warp: Warp | None = None) -> FloatArray:
        """The class centroid's trajectory (no constraints), shape (n_frames, n_dof)."""
        return self._trajectory(self.frames(n_frames, warp), np.asarray(self.centroid), 1.0, 0)


def _f(a: FloatArray | None) -> FloatArray | None:
    return None if a is None else np.asfortranarray(a)
