"""The optimal humanlike trajectory planner (Dai 2013, ch. 5), solved jointly over all postures' weights.

For a class's kernels the joint trajectory is ``x(t) = m + sum_k p_k (mu_k(t) + Phi_k(t) w_k)``. The weights
are posed in whitened form around the class centroid, ``w = c + S z`` with ``S = diag(sqrt(var))`` of the
class's scores, so that

- the velocity-shape objective (thesis) is ``||D Phi (w - c)||^2 = ||D J z||^2`` over all output frames and
  joints (D: forward difference; the postures are orthonormal, so the sum over postures equals the
  joint-space norm),
- the Gaussian-prior objective ("map": the most likely scores under N(c, S^2)) is ``||z||^2``,
- and a mix is a weighted sum (each term scaled to unit mean curvature).

Equality constraints (position/velocity/acceleration of chosen joints at chosen instants) are rows of
``A z = b``. Without active inequalities the optimum is the closed form of the KKT system, an affine map of
``b`` cached per constraint structure (a few microseconds per request). When the closed form leaves the
score region or a joint/velocity limit, PIQP solves the QP with those inequalities; joint limits are imposed
on a subsampled frame grid first, checked on every frame, and violated frames are added until none is left.
Infeasible requests are diagnosed (which constraint cannot be met, by how much), not just reported as a
solver status.
"""

from __future__ import annotations

import time
from collections import OrderedDict
from dataclasses import dataclass, replace
from functools import cached_property

import numpy as np
import piqp
import scipy.linalg
from numpy.typing import NDArray

from fpca.errors import InputError
from fpca.kernels import ClassKernels
from fpca.planning.constraints import Constraint, ConstraintResidual, PlanError, PlanRequest, PlanResult

FloatArray = NDArray[np.float64]
EQ_TOL = 1e-9  # equality residual accepted from the least-squares feasibility check (DOF units)
LIMIT_TOL = 1e-9  # joint-limit violation tolerated on the full grid (rad)
MAX_LIMIT_ROUNDS = 8
_CACHE = 64


@dataclass(frozen=True, eq=False)
class _Grid:
    """Everything that depends on the number of output frames only.

    ``J[r]`` maps whitened weights to the r-th derivative (per unit normalised time) of the joint
    trajectory at every frame, shape (n_frames, n_dof, n_var); ``x0[r]`` is the same derivative of the
    centroid trajectory, shape (n_frames, n_dof).
    """

    n_frames: int
    J: tuple[FloatArray, FloatArray, FloatArray]
    x0: tuple[FloatArray, FloatArray, FloatArray]
    H_velocity: FloatArray  # (n_var, n_var), scaled to unit mean diagonal


@dataclass(frozen=True, eq=False)
class _Rows:
    """Equality rows of a request: ``A z = b``, with what each row means."""

    A: FloatArray
    b: FloatArray
    labels: tuple[tuple[str, str, float, int], ...]  # (constraint label, kind, frame, joint index)
    targets: FloatArray
    key: tuple[object, ...]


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
        local B-spline deviations (see :func:`score_prior`)
    ridge : relative ridge on the velocity objective: a constant offset has no velocity, so without
        position constraints the objective would be singular along it
    """

    def __init__(self, kernels: ClassKernels, *, centroid: FloatArray | None = None,
                 covariance: FloatArray | None = None, shrinkage: float = 0.1, local_variance: float = 0.1,
                 ridge: float = 1e-8) -> None:
        self.kernels = kernels
        shape = (kernels.n_postures, kernels.n_harmonics)
        self.n_var = kernels.n_postures * kernels.n_harmonics
        self.centroid = np.asarray(kernels.centroid if centroid is None else centroid, dtype=np.float64)
        if self.centroid.shape != shape:
            raise InputError(f"centroid must have shape {shape}", field="centroid")
        cov = score_prior(kernels, shrinkage, local_variance) if covariance is None else np.asarray(covariance, float)
        if cov.shape != (self.n_var, self.n_var):
            raise InputError(f"covariance must have shape ({self.n_var}, {self.n_var})", field="covariance")
        self.factor = np.linalg.cholesky(cov)  # L: w = c + L z
        self.ridge = ridge
        self.n_dof = len(kernels.dof_names)
        self._harmonics = np.stack([k.harmonics for k in kernels.kernels])  # (K, L, n_basis)
        self._means = np.stack([k.mean for k in kernels.kernels])  # (K, n_basis)
        self._grids: OrderedDict[int, _Grid] = OrderedDict()
        self._maps: OrderedDict[tuple[object, ...], FloatArray] = OrderedDict()
        self._solvers: OrderedDict[tuple[object, ...], piqp.DenseSolver] = OrderedDict()

    @cached_property
    def score_box(self) -> tuple[FloatArray, FloatArray, FloatArray]:
        """The class's score region as rows on whitened weights: lo <= L z <= hi, (L, lo, hi)."""
        c = self.centroid.reshape(-1)
        return self.factor, self.kernels.score_min.reshape(-1) - c, self.kernels.score_max.reshape(-1) - c

    # ------------------------------------------------------------------ precomputation
    def grid(self, n_frames: int) -> _Grid:
        """The per-length matrices (computed once per number of frames, kept for the next requests)."""
        if n_frames in self._grids:
            self._grids.move_to_end(n_frames)
            return self._grids[n_frames]
        tau = np.linspace(0.0, 1.0, n_frames)
        J, x0 = [], []
        for r in range(3):
            J_r, x0_r = self._maps_at(tau, r)
            J.append(J_r)
            x0.append(x0_r)
        dJ = np.diff(J[0], axis=0).reshape(-1, self.n_var)
        H = dJ.T @ dJ
        H /= np.trace(H) / self.n_var
        grid = _Grid(n_frames, (J[0], J[1], J[2]), (x0[0], x0[1], x0[2]), H)
        self._grids[n_frames] = grid
        if len(self._grids) > _CACHE:
            self._grids.popitem(last=False)
        return grid

    def _maps_at(self, tau: FloatArray, deriv: int) -> tuple[FloatArray, FloatArray]:
        """(J (n_t, n_dof, n_var), x0 (n_t, n_dof)) of the ``deriv``-th derivative at normalised times."""
        ck = self.kernels
        design = ck.basis.design(tau, deriv)  # (n_t, n_basis)
        phi = np.einsum("tb,klb->tkl", design, self._harmonics)  # (n_t, K, L)
        J = np.einsum("tkl,kd->tdkl", phi, ck.postures).reshape(len(tau), self.n_dof, self.n_var) @ self.factor
        curves = design @ self._means.T + np.einsum("tkl,kl->tk", phi, self.centroid)  # (n_t, K)
        x0 = curves @ ck.postures + (ck.mean_posture if deriv == 0 else 0.0)
        return J, x0

    def hessian(self, grid: _Grid, request: PlanRequest) -> FloatArray:
        """The objective's Hessian in whitened weights (the linear term is zero: both targets are z = 0)."""
        eye = np.eye(self.n_var)
        if request.objective == "map":
            return eye
        H = grid.H_velocity + self.ridge * eye
        if request.objective == "velocity":
            return H
        wv, wp = request.weights
        return wv * H + wp * eye

    # ------------------------------------------------------------------ planning
    def plan(self, request: PlanRequest) -> PlanResult:
        """Solve one request; raises :class:`PlanError` naming the constraint that cannot be met."""
        start = time.perf_counter()
        grid = self.grid(request.n_frames)
        T = request.duration_s(self.kernels.duration)
        limits = self._checked_limits(request)
        rows = self._rows(grid, request, T, limits)
        H = self.hessian(grid, request)
        z = self._closed_form(H, rows, request)
        method, status, iterations = "closed-form", "solved", 0
        limit_frames: tuple[int, ...] = ()
        if not self._inequalities_hold(z, grid, request, T, limits):
            z, status, iterations, limit_frames = self._solve_qp(H, rows, grid, request, T, limits)
            method = "piqp"
        return self._result(z, grid, rows, request, T, H, method, status, iterations, limit_frames,
                            time.perf_counter() - start)

    def _checked_limits(self, request: PlanRequest) -> FloatArray | None:
        if request.joint_limits is None:
            return None
        lim = np.asarray(request.joint_limits, dtype=np.float64)
        if lim.shape != (self.n_dof, 2) or np.isnan(lim).any() or np.any(lim[:, 0] > lim[:, 1]):
            raise InputError(f"joint_limits must be ({self.n_dof}, 2) [lower, upper] with lower <= upper",
                             field="joint_limits")
        return lim

    def _rows(self, grid: _Grid, request: PlanRequest, T: float, limits: FloatArray | None) -> _Rows:
        A, b, labels, targets, key = [], [], [], [], []
        seen: dict[tuple[int, float, int], tuple[str, float]] = {}
        for con in request.constraints:
            if con.values.shape != (self.n_dof,):
                raise InputError(f"constraint {con.label}: {con.values.size} values for {self.n_dof} joints "
                                 f"({', '.join(self.kernels.dof_names)})", field="values")
            tau = con.tau(request.n_frames)
            frame = tau * (request.n_frames - 1)
            J_r, x0_r = self._rows_at(grid, con, tau)
            for d in np.flatnonzero(~np.isnan(con.values)):
                value = float(con.values[d])
                self._check_against_limits(con, int(d), value, limits)
                previous = seen.setdefault((con.deriv, round(tau, 12), int(d)), (con.label, value))
                if previous[1] != value:
                    raise PlanError(f"constraints {previous[0]} and {con.label} contradict each other: "
                                    f"{con.kind} of {self.kernels.dof_names[d]} at frame {frame:g} is "
                                    f"{previous[1]:.6g} and {value:.6g}", constraint=con.label)
                if previous[0] != con.label:
                    continue  # the same requirement twice: one row is enough
                scale = T ** -con.deriv
                A.append(J_r[d] * scale)
                b.append(value - x0_r[d] * scale)
                labels.append((con.label, con.kind, frame, int(d)))
                targets.append(value)
                key.append((con.deriv, round(tau, 12), int(d)))
        key_t = (request.n_frames, round(T, 12), tuple(key))
        A_arr = np.array(A).reshape(len(A), self.n_var)
        return _Rows(A_arr, np.array(b), tuple(labels), np.array(targets), key_t)

    def _rows_at(self, grid: _Grid, con: Constraint, tau: float) -> tuple[FloatArray, FloatArray]:
        frame = tau * (grid.n_frames - 1)
        if abs(frame - round(frame)) < 1e-9:
            j = int(round(frame))
            return grid.J[con.deriv][j], grid.x0[con.deriv][j]
        J, x0 = self._maps_at(np.array([tau]), con.deriv)
        return J[0], x0[0]

    def _check_against_limits(self, con: Constraint, d: int, value: float, limits: FloatArray | None) -> None:
        if limits is None or con.kind != "position":
            return
        lo, hi = limits[d]
        if not lo - LIMIT_TOL <= value <= hi + LIMIT_TOL:
            raise PlanError(f"constraint {con.label}: {self.kernels.dof_names[d]} = {value:.6g} rad is outside "
                            f"its joint limits [{lo:.6g}, {hi:.6g}]", constraint=con.label)

    # ------------------------------------------------------------------ equality-only closed form
    def _closed_form(self, H: FloatArray, rows: _Rows, request: PlanRequest) -> FloatArray:
        if rows.A.shape[0] == 0:
            return np.zeros(self.n_var)
        key = (rows.key, request.objective, request.weights)
        gain = self._maps.get(key)
        if gain is None:
            gain = self._gain(H, rows)
            self._maps[key] = gain
            if len(self._maps) > _CACHE:
                self._maps.popitem(last=False)
        z = gain @ rows.b
        residual = rows.A @ z - rows.b
        if np.max(np.abs(residual)) > EQ_TOL * max(1.0, float(np.max(np.abs(rows.b)))):
            self._raise_unmeetable(rows, residual)
        return z

    def _gain(self, H: FloatArray, rows: _Rows) -> FloatArray:
        """The map b -> z minimising z'Hz subject to A z = b: H^-1 A' (A H^-1 A')^+ (pseudo-inverse, so that
        consistent redundant rows are fine and inconsistent ones show up as a residual)."""
        chol = scipy.linalg.cho_factor(H)
        HiAt = scipy.linalg.cho_solve(chol, rows.A.T)  # (n_var, m)
        S = rows.A @ HiAt
        return HiAt @ np.linalg.pinv(S, rcond=1e-10, hermitian=True)

    def _raise_unmeetable(self, rows: _Rows, residual: FloatArray) -> None:
        worst = int(np.argmax(np.abs(residual)))
        label, kind, frame, d = rows.labels[worst]
        rank = np.linalg.matrix_rank(rows.A)
        raise PlanError(
            f"the kernels cannot meet constraint {label}: {kind} of {self.kernels.dof_names[d]} at frame {frame:g} "
            f"misses by {abs(residual[worst]):.3g}; {rows.A.shape[0]} constrained values but only {rank} independent "
            f"ones are reachable with {self.kernels.n_postures} postures x {self.kernels.n_harmonics} harmonics "
            "(add harmonics, or drop or move constraints)", constraint=label)

    # ------------------------------------------------------------------ inequalities
    def _inequality_rows(self, grid: _Grid, request: PlanRequest, T: float, limits: FloatArray | None,
                         frames: NDArray[np.intp]) -> tuple[FloatArray, FloatArray, FloatArray, list[str]]:
        """(G, h_l, h_u, names) of joint limits at ``frames`` and velocity limits on every frame."""
        G, lo, hi, names = [], [], [], []
        if request.score_bounds:
            L, s_lo, s_hi = self.score_box
            G.append(L)
            lo.append(s_lo)
            hi.append(s_hi)
            names += [f"score bound of posture {k} harmonic {h}" for k in range(self.kernels.n_postures)
                      for h in range(self.kernels.n_harmonics)]
        if limits is not None and frames.size:
            G.append(grid.J[0][frames].reshape(-1, self.n_var))
            x0 = grid.x0[0][frames]
            lo.append((limits[:, 0] - x0).reshape(-1))
            hi.append((limits[:, 1] - x0).reshape(-1))
            names += [f"joint limit of {self.kernels.dof_names[d]} at frame {f}" for f in frames
                      for d in range(self.n_dof)]
        if request.velocity_limits is not None:
            vmax = np.asarray(request.velocity_limits, dtype=np.float64).reshape(-1)
            if vmax.shape != (self.n_dof,) or np.any(vmax <= 0):
                raise InputError(f"velocity_limits must be {self.n_dof} positive values (rad/s)",
                                 field="velocity_limits")
            G.append(grid.J[1].reshape(-1, self.n_var) / T)
            v0 = grid.x0[1] / T
            lo.append((-vmax - v0).reshape(-1))
            hi.append((vmax - v0).reshape(-1))
            names += [f"velocity limit of {self.kernels.dof_names[d]} at frame {f}" for f in range(grid.n_frames)
                      for d in range(self.n_dof)]
        if not G:
            return np.zeros((0, self.n_var)), np.zeros(0), np.zeros(0), []
        return np.vstack(G), np.concatenate(lo), np.concatenate(hi), names

    def _violated_frames(self, z: FloatArray, grid: _Grid, limits: FloatArray | None) -> NDArray[np.intp]:
        if limits is None:
            return np.zeros(0, dtype=np.intp)
        x = grid.x0[0] + grid.J[0] @ z
        bad = (x < limits[:, 0] - LIMIT_TOL) | (x > limits[:, 1] + LIMIT_TOL)
        return np.flatnonzero(bad.any(axis=1))

    def _inequalities_hold(self, z: FloatArray, grid: _Grid, request: PlanRequest, T: float,
                           limits: FloatArray | None) -> bool:
        if request.score_bounds:
            L, lo, hi = self.score_box
            w = L @ z
            if np.any(w < lo - 1e-12) or np.any(w > hi + 1e-12):
                return False
        if self._violated_frames(z, grid, limits).size:
            return False
        if request.velocity_limits is not None:
            G, lo_v, hi_v, _ = self._inequality_rows(grid, replace(request, score_bounds=False), T, None,
                                                     np.zeros(0, dtype=np.intp))
            v = G @ z
            if np.any(v < lo_v - LIMIT_TOL) or np.any(v > hi_v + LIMIT_TOL):
                return False
        return True

    def _solve_qp(self, H: FloatArray, rows: _Rows, grid: _Grid, request: PlanRequest, T: float,
                  limits: FloatArray | None) -> tuple[FloatArray, str, int, tuple[int, ...]]:
        """PIQP with the inequalities; joint limits on a growing frame set until every frame is met."""
        constrained = {int(round(f)) for _, _, f, _ in rows.labels}
        frames = np.array(sorted(set(range(0, grid.n_frames, request.limit_stride)) | constrained
                                 | {grid.n_frames - 1}), dtype=np.intp) if limits is not None else \
            np.zeros(0, dtype=np.intp)
        iterations = 0
        for _ in range(MAX_LIMIT_ROUNDS):
            G, h_l, h_u, names = self._inequality_rows(grid, request, T, limits, frames)
            z, status, iters = self._piqp(H, rows, G, h_l, h_u, request, frames)
            iterations += iters
            if status != "solved":
                self._raise_infeasible(rows, G, h_l, h_u, names, request, status)
            z = self._polish(z, rows)
            violated = self._violated_frames(z, grid, limits)
            if violated.size == 0:
                return z, status, iterations, tuple(int(f) for f in frames)
            frames = np.union1d(frames, violated)
        raise PlanError(f"joint limits still violated after {MAX_LIMIT_ROUNDS} rounds of adding frames "
                        f"(frames {violated[:10].tolist()})", constraint="joint_limits")

    def _piqp(self, H: FloatArray, rows: _Rows, G: FloatArray, h_l: FloatArray, h_u: FloatArray,
              request: PlanRequest, frames: NDArray[np.intp]) -> tuple[FloatArray, str, int]:
        key = (rows.key, request.objective, request.weights, request.score_bounds, G.shape, tuple(frames.tolist()),
               request.velocity_limits is not None)
        solver = self._solvers.get(key)
        A = rows.A if rows.A.shape[0] else None
        b = rows.b if rows.A.shape[0] else None
        Gm = G if G.shape[0] else None
        hl = h_l if G.shape[0] else None
        hu = h_u if G.shape[0] else None
        if solver is None:
            solver = piqp.DenseSolver()
            solver.settings.verbose = False
            solver.settings.eps_abs = 1e-10
            solver.settings.eps_rel = 1e-10
            solver.settings.max_iter = 200
            solver.setup(P=np.asfortranarray(H), c=np.zeros(self.n_var), A=_f(A), b=b, G=_f(Gm), h_l=hl, h_u=hu)
            self._solvers[key] = solver
            if len(self._solvers) > _CACHE:
                self._solvers.popitem(last=False)
        else:
            solver.update(b=b, h_l=hl, h_u=hu)
        status = solver.solve()
        info = solver.result.info
        if status != piqp.PIQP_SOLVED:
            self._solvers.pop(key, None)  # a failed solver is not reused (PIQP updates fail silently)
        name = "solved" if status == piqp.PIQP_SOLVED else str(status).rsplit(".", 1)[-1]
        return np.array(solver.result.x, copy=True), name, int(info.iter)

    def _polish(self, z: FloatArray, rows: _Rows) -> FloatArray:
        """Remove the interior-point method's last ~1e-10 of equality residual (minimal-norm correction)."""
        if rows.A.shape[0] == 0:
            return z
        r = rows.b - rows.A @ z
        return z + np.linalg.lstsq(rows.A, r, rcond=None)[0]

    def _raise_infeasible(self, rows: _Rows, G: FloatArray, h_l: FloatArray, h_u: FloatArray, names: list[str],
                          request: PlanRequest, status: str) -> None:
        """Solve with a slack on every inequality; the largest slack names what cannot be met."""
        n, m = self.n_var, G.shape[0]
        # variables [z, s (m)]: minimise the sum of slacks (+ a tiny ridge for uniqueness)
        P = np.zeros((n + m, n + m))
        P[np.diag_indices_from(P)] = 1e-8
        c = np.concatenate([np.zeros(n), np.ones(m)])
        Gs = np.block([[G, -np.eye(m)], [-G, -np.eye(m)]])
        hs_u = np.concatenate([h_u, -h_l])
        finite = np.isfinite(hs_u)
        solver = piqp.DenseSolver()
        solver.settings.verbose = False
        x_l = np.concatenate([np.full(n, -np.inf), np.zeros(m)])
        A_s = np.hstack([rows.A, np.zeros((rows.A.shape[0], m))])
        solver.setup(P=np.asfortranarray(P), c=c, A=_f(A_s) if rows.A.shape[0] else None,
                     b=rows.b if rows.A.shape[0] else None, G=_f(Gs[finite]), h_l=None, h_u=hs_u[finite], x_l=x_l,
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
    def _result(self, z: FloatArray, grid: _Grid, rows: _Rows, request: PlanRequest, T: float, H: FloatArray,
                method: str, status: str, iterations: int, limit_frames: tuple[int, ...],
                elapsed: float) -> PlanResult:
        x = grid.x0[0] + grid.J[0] @ z
        v = (grid.x0[1] + grid.J[1] @ z) / T
        a = (grid.x0[2] + grid.J[2] @ z) / T**2
        achieved = rows.A @ z - rows.b + rows.targets if rows.A.shape[0] else np.zeros(0)
        residuals = tuple(ConstraintResidual(label, kind, frame, self.kernels.dof_names[d], float(t), float(ach))
                          for (label, kind, frame, d), t, ach in zip(rows.labels, rows.targets, achieved, strict=True))
        w = (self.centroid.reshape(-1) + self.factor @ z).reshape(self.centroid.shape)
        return PlanResult(trajectory=x, velocities=v, accelerations=a, weights=w, objective=float(z @ H @ z),
                          method=method, status=status, iterations=iterations, solve_time_s=elapsed,
                          residuals=residuals, limit_frames=limit_frames, frame_rate=(request.n_frames - 1) / T,
                          dof_names=self.kernels.dof_names)

    def mean_trajectory(self, n_frames: int) -> FloatArray:
        """The class centroid's trajectory (no constraints), shape (n_frames, n_dof)."""
        return self.grid(n_frames).x0[0].copy()


def score_covariance(scores: FloatArray, shrinkage: float = 0.1) -> FloatArray:
    """Covariance of flattened scores (n_trials, K, L) -> (K*L, K*L), shrunk toward its diagonal.

    ``(1 - shrinkage) * C + shrinkage * diag(C)``, plus a floor of 1e-10 of the largest variance, so that
    it is positive definite even with fewer trials than scores.
    """
    if not 0.0 <= shrinkage <= 1.0:
        raise InputError(f"shrinkage must be in [0, 1], got {shrinkage}", field="shrinkage")
    flat = scores.reshape(scores.shape[0], -1)
    cov = np.cov(flat, rowvar=False, ddof=1) if flat.shape[0] > 1 else np.zeros((flat.shape[1],) * 2)
    cov = np.atleast_2d(cov)
    diag = np.diag(np.diag(cov))
    out = (1.0 - shrinkage) * cov + shrinkage * diag
    out[np.diag_indices_from(out)] += 1e-10 * max(float(np.max(np.diag(cov))), 1e-300)
    return np.asarray(out)


def score_prior(kernels: ClassKernels, shrinkage: float = 0.1, local_variance: float = 0.1) -> FloatArray:
    """Prior covariance of a class's flattened scores, shape (K*L, K*L).

    ``score_covariance(scores, shrinkage) + local_variance * s * C_local``, where ``C_local`` is the score
    covariance that independent, identically distributed B-spline coefficients would give
    (``H_k G G H_k'`` per posture, G the Gram matrix, H_k the harmonics) and ``s`` scales it to the same
    mean variance as the empirical part. The empirical covariance of a few dozen trials says the class
    never deviates locally from its modes, so meeting a velocity constraint at the start would bend the
    whole motion; the local term lets a constraint be met by a local change, as a Gaussian process prior
    would (measured on held-out Bandai raises: median SSE 0.05-0.09 of quintic's, against 0.07-0.23
    without it).
    """
    if local_variance < 0:
        raise InputError(f"local_variance must be >= 0, got {local_variance}", field="local_variance")
    base = score_covariance(kernels.scores, shrinkage)
    if local_variance == 0:
        return base
    gram = kernels.basis.gram
    local = scipy.linalg.block_diag(*[pk.harmonics @ gram @ gram @ pk.harmonics.T for pk in kernels.kernels])
    local *= np.mean(np.diag(base)) / max(float(np.mean(np.diag(local))), 1e-300)
    return np.asarray(base + local_variance * local)


def _f(a: FloatArray | None) -> FloatArray | None:
    return None if a is None else np.asfortranarray(a)
