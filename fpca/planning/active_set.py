"""Inequality rows of a plan request and the Goldfarb-Idnani dual active-set method that meets them.

The planner's QP is ``min z'Hz/2`` subject to ``A z = b`` and ``lo <= G z <= hi``. Everything that depends only
on the constraint structure (``H^-1 A'``, ``A H^-1 A'``, ``H^-1 G'``, ``G H^-1 G'``) is computed once per
structure (:class:`InequalityRows`); a request then only supplies ``b``, ``lo`` and ``hi``.
"""

from __future__ import annotations

from dataclasses import dataclass, field

import numpy as np
import scipy.linalg
import scipy.linalg.lapack
from numpy.typing import NDArray

FloatArray = NDArray[np.float64]
IntArray = NDArray[np.intp]
LIMIT_TOL = 1e-9  # inequality violation tolerated (rad, rad/s or whitened score units)
MAX_ACTIVE_SET_ITERATIONS = 200
GHG_MAX_ROWS = 800  # keep G H^-1 G' (8 * rows^2 bytes) per structure up to this many inequality rows


@dataclass(frozen=True, eq=False)
class InequalityRows:
    """Per structure, objective and inequality layout: everything the active-set loop needs."""

    HiAt: FloatArray  # H^-1 A'
    S_e: FloatArray  # A H^-1 A'
    G: FloatArray  # (m_i, n_var) inequality rows
    HiGt: FloatArray  # H^-1 G'
    AHG: FloatArray  # A H^-1 G'
    names: tuple[str, ...]
    offset: FloatArray  # (m_i,) centroid's value of each inequality row
    kinds: IntArray  # (m_i,) 0 score box, 1 joint limit (joint index in ``joints``), 2 velocity limit
    joints: IntArray  # (m_i,)
    frames: IntArray  # (m_i,) frame of a limit row (score-box rows: their variable index)
    GHG: FloatArray | None  # G H^-1 G' when small enough to keep (<= GHG_MAX_ROWS rows), else None
    row_scale: FloatArray  # (m_i,) |H^-1 g_i| |g_i|: the scale of a row's curvature, for dependency tests
    last: list[tuple[int, float]] = field(default_factory=list)  # the previous request's active rows

    @classmethod
    def build(cls, H: FloatArray, A: FloatArray, G: FloatArray, *, offset: FloatArray, kinds: IntArray,
              joints: IntArray, frames: IntArray, names: tuple[str, ...]) -> InequalityRows:
        """The cached products for objective Hessian H (n, n), equality rows A (m_e, n), inequality rows G."""
        chol = scipy.linalg.cho_factor(H)
        HiGt = scipy.linalg.cho_solve(chol, G.T)
        HiAt = scipy.linalg.cho_solve(chol, A.T) if A.shape[0] else np.zeros((H.shape[0], 0))
        return cls(HiAt=HiAt, S_e=A @ HiAt, G=G, HiGt=HiGt, AHG=A @ HiGt, names=names, offset=offset, kinds=kinds,
                   joints=joints, frames=frames, GHG=G @ HiGt if G.shape[0] <= GHG_MAX_ROWS else None,
                   row_scale=np.maximum(np.linalg.norm(HiGt, axis=0) * np.linalg.norm(G, axis=1), 1e-300))

    def GHG_of(self, rows: IntArray, p: int) -> FloatArray:
        """(G H^-1 G')[rows, p]."""
        if self.GHG is not None:
            return np.asarray(self.GHG[rows, p])
        return np.asarray(self.G[rows] @ self.HiGt[:, p])


class _WorkingSet:
    """The working set of the dual active-set method, with ``N = C H^-1 C'`` and ``Q = H^-1 C'`` of its rows
    (equality rows first) kept in preallocated buffers and updated in place as rows come and go."""

    def __init__(self, active: InequalityRows, m_e: int, n_var: int) -> None:
        self.active, self.m_e = active, m_e
        capacity = m_e + min(active.G.shape[0], n_var) + 1
        self.N = np.empty((capacity, capacity))
        self.Q = np.empty((n_var, capacity))
        self.N[:m_e, :m_e] = active.S_e
        self.Q[:, :m_e] = active.HiAt
        self.size = m_e
        self.rows: list[int] = []
        self.signs: list[float] = []
        self.u: list[float] = []

    def column(self, p: int, s_p: float) -> FloatArray:
        """C H^-1 n_p for n_p = s_p g_p, shape (size,)."""
        out = np.empty(self.size)
        out[:self.m_e] = self.active.AHG[:, p]
        if self.rows:
            out[self.m_e:] = self.active.GHG_of(np.array(self.rows, dtype=np.intp), p) * np.array(self.signs)
        return s_p * out

    def solve(self, rhs: FloatArray) -> FloatArray | None:
        """N^-1 rhs (N is positive definite while the rows are independent); None when it is not."""
        if self.size == 0:
            return rhs
        _, x, info = scipy.linalg.lapack.dposv(self.N[:self.size, :self.size], rhs)
        return None if info != 0 else np.asarray(x)

    def point(self, b: FloatArray, lo: FloatArray, hi: FloatArray) -> FloatArray | None:
        """z of the equality-constrained problem with every working-set row at its bound."""
        bounds = [s * (lo[p] if s > 0 else hi[p]) for p, s in zip(self.rows, self.signs, strict=True)]
        lam = self.solve(np.concatenate([b, bounds]))
        return None if lam is None else np.asarray(self.Q[:, :self.size] @ lam)

    def step_multipliers(self, t: float, r_w: FloatArray) -> None:
        self.u = [uj - t * rj for uj, rj in zip(self.u, r_w.tolist(), strict=True)]

    def add(self, p: int, s_p: float, u_p: float, column: FloatArray) -> None:
        k = self.size
        self.N[:k, k] = column
        self.N[k, :k] = column
        self.N[k, k] = self.active.GHG_of(np.array([p], dtype=np.intp), p)[0]
        self.Q[:, k] = s_p * self.active.HiGt[:, p]
        self.size += 1
        self.rows.append(p)
        self.signs.append(s_p)
        self.u.append(u_p)

    def drop(self, j: int) -> None:
        k, pos = self.size, self.m_e + j
        self.N[pos:k - 1, :k] = self.N[pos + 1:k, :k]
        self.N[:k - 1, pos:k - 1] = self.N[:k - 1, pos + 1:k]
        self.Q[:, pos:k - 1] = self.Q[:, pos + 1:k]
        self.size -= 1
        del self.rows[j], self.signs[j], self.u[j]


def _warm_start(ws: _WorkingSet, b: FloatArray, lo: FloatArray, hi: FloatArray,
                previous: list[tuple[int, float]]) -> FloatArray | None:
    """The optimum with the previous request's active rows as equalities, after dropping every row whose
    multiplier comes out negative: a dual-feasible start for the dual method (the equality-only optimum
    when there is no previous request)."""
    for p, s_p in previous:
        ws.add(p, s_p, 0.0, ws.column(p, s_p))
    while True:
        bounds = [s * (lo[p] if s > 0 else hi[p]) for p, s in zip(ws.rows, ws.signs, strict=True)]
        lam = ws.solve(np.concatenate([b, bounds]))
        if lam is None:
            if not ws.rows:
                return None
            while ws.rows:  # dependent rows: start from the equality-only optimum instead
                ws.drop(len(ws.rows) - 1)
            continue
        lam_w = lam[ws.m_e:]
        if lam_w.size == 0 or lam_w.min() >= 0.0:
            ws.u = lam_w.tolist()
            return np.asarray(ws.Q[:, :ws.size] @ lam)
        ws.drop(int(np.argmin(lam_w)))


def dual_active_set(active: InequalityRows, b: FloatArray, lo: FloatArray, hi: FloatArray, n_var: int
                    ) -> tuple[FloatArray, int] | None:
    """Goldfarb-Idnani dual active-set method on cached matrices; None if it does not converge.

    Starts at the equality-constrained optimum (dual feasible) and adds the most violated inequality
    row at a time, taking the largest step that keeps every multiplier >= 0 and dropping the row whose
    multiplier reaches zero first (Goldfarb & Idnani 1983). It ends at the QP's optimum when no row is
    violated; the last working set is then solved once more so the equalities hold to round-off.
    Inequality rows are written as ``s_j g_j z >= s_j bound_j`` (s = +1 at a lower bound, -1 at upper).
    """
    m_e = b.size
    ws = _WorkingSet(active, m_e, n_var)
    start = _warm_start(ws, b, lo, hi, active.last)
    if start is None:
        return None
    z = start
    steps = 0
    while steps < MAX_ACTIVE_SET_ITERATIONS:
        g = active.G @ z
        excess = np.maximum(lo - g, g - hi)
        excess[ws.rows] = -np.inf
        p = int(np.argmax(excess))
        if excess[p] <= LIMIT_TOL:
            final = ws.point(b, lo, hi)  # re-solved once so the equalities hold to round-off
            active.last[:] = list(zip(ws.rows, ws.signs, strict=True))
            return None if final is None else (final, steps)
        s_p = 1.0 if g[p] < lo[p] else -1.0
        bound_p = lo[p] if s_p > 0 else hi[p]
        u_p = 0.0
        column = ws.column(p, s_p)  # C_A H^-1 n_p
        while True:
            steps += 1
            if steps > MAX_ACTIVE_SET_ITERATIONS:
                return None
            r = ws.solve(column)
            if r is None:
                return None
            z_dir = s_p * active.HiGt[:, p] - ws.Q[:, :ws.size] @ r
            r_w = r[m_e:]
            t1, j1 = np.inf, -1
            for j, rj in enumerate(r_w.tolist()):
                if rj > 1e-12 and ws.u[j] / rj < t1:
                    t1, j1 = ws.u[j] / rj, j
            denom = s_p * float(active.G[p] @ z_dir)
            if abs(denom) <= 1e-12 * active.row_scale[p]:  # n_p depends on the working set: dual-only step
                if j1 < 0:
                    return None  # infeasible: leave it to PIQP and its diagnosis
                ws.step_multipliers(t1, r_w)
                u_p += t1
                ws.drop(j1)
                column = ws.column(p, s_p)
                continue
            t2 = (s_p * bound_p - s_p * float(active.G[p] @ z)) / denom
            t = min(t1, t2)
            z = z + t * z_dir
            ws.step_multipliers(t, r_w)
            u_p += t
            if t2 <= t1:
                ws.add(p, s_p, u_p, column)
                break
            ws.drop(j1)
            column = ws.column(p, s_p)
    return None



def feasible(g: FloatArray, lo: FloatArray, hi: FloatArray) -> bool:
    return bool(np.all(g >= lo - LIMIT_TOL) and np.all(g <= hi + LIMIT_TOL))
