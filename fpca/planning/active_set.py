"""Inequality rows of a plan request and the Goldfarb-Idnani dual active-set method that meets them.

The planner's QP is ``min z'Hz/2`` subject to ``A z = b`` and ``lo <= G z <= hi``. Everything that depends only
on the constraint structure (``H^-1 A'``, ``A H^-1 A'``, ``H^-1 G'``) is computed once per structure
(:class:`InequalityRows`); a request then only supplies ``b``, ``lo`` and ``hi``. The iterations are compiled
with numba: each step is a few small dot products and one small Cholesky solve, so interpreted NumPy spent
most of its time in call overhead (measured ~60 us a step, against a few us compiled).

Thread safety: an :class:`InequalityRows` is immutable (read-only arrays), so one instance serves concurrent
plans. The compiled kernel keeps no state between calls: every work array (the working set's factor, its rows
and multipliers) is allocated per call, and it runs without the GIL (``nogil=True``), so concurrent plans
solve in parallel.
"""

from __future__ import annotations

from dataclasses import dataclass

import numba
import numpy as np
import scipy.linalg
from numpy.typing import NDArray

from fpca.arrays import read_only

FloatArray = NDArray[np.float64]
IntArray = NDArray[np.intp]
LIMIT_TOL = 1e-9  # inequality violation tolerated (rad, rad/s or whitened score units)
MAX_ACTIVE_SET_ITERATIONS = 200
DEPENDENT = 1e-12  # a row is taken as dependent on the working set below this share of its own curvature


@dataclass(frozen=True, eq=False)
class InequalityRows:
    """Per structure, objective and inequality layout: everything the active-set loop needs (read-only)."""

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
    row_scale: FloatArray  # (m_i,) |H^-1 g_i| |g_i|: the scale of a row's curvature, for dependency tests
    HiG: FloatArray  # (H^-1 G')' = G H^-1, rows contiguous for the compiled kernel
    HiA: FloatArray  # (H^-1 A')' = A H^-1, likewise
    n_identity: int  # the first rows of G are identity rows (the score box): their products are lookups
    rows_of_kind: tuple[IntArray, IntArray, IntArray]  # indices of the rows of kinds 0, 1 and 2

    @classmethod
    def build(cls, H: FloatArray, A: FloatArray, G: FloatArray, *, offset: FloatArray, kinds: IntArray,
              joints: IntArray, frames: IntArray, names: tuple[str, ...],
              inverse_factor: FloatArray | None = None) -> InequalityRows:
        """The cached products for objective Hessian H (n, n), equality rows A (m_e, n), inequality rows G;
        ``inverse_factor``: ``L^-1`` of H's Cholesky factor when the caller has it (``H^-1 = L^-T L^-1``)."""
        if inverse_factor is None:
            chol = scipy.linalg.cho_factor(H)
            HiGt = scipy.linalg.cho_solve(chol, G.T)
            HiAt = scipy.linalg.cho_solve(chol, A.T) if A.shape[0] else np.zeros((H.shape[0], 0))
        else:
            HiGt = inverse_factor.T @ (inverse_factor @ G.T)
            HiAt = inverse_factor.T @ (inverse_factor @ A.T) if A.shape[0] else np.zeros((H.shape[0], 0))
        kinds = np.asarray(kinds, dtype=np.intp)
        scale = np.maximum(np.linalg.norm(HiGt, axis=0) * np.linalg.norm(G, axis=1), 1e-300)
        # The products are computed here and held by no one else: frozen in place (copy=False), not copied.
        return cls(HiAt=read_only(HiAt, copy=False), S_e=read_only(A @ HiAt, copy=False),
                   G=read_only(np.array(G, dtype=np.float64, order="C"), copy=False),
                   HiGt=read_only(HiGt, copy=False), AHG=read_only(A @ HiGt, copy=False), names=names,
                   offset=read_only(offset, np.float64), kinds=read_only(kinds, np.intp),
                   joints=read_only(joints, np.intp), frames=read_only(frames, np.intp),
                   row_scale=read_only(scale, copy=False), HiG=read_only(np.ascontiguousarray(HiGt.T), copy=False),
                   HiA=read_only(np.ascontiguousarray(HiAt.T), copy=False),
                   n_identity=_leading_identity_rows(G),
                   rows_of_kind=(read_only(np.flatnonzero(kinds == 0)), read_only(np.flatnonzero(kinds == 1)),
                                 read_only(np.flatnonzero(kinds == 2))))


def _leading_identity_rows(G: FloatArray) -> int:
    n = min(G.shape)
    k = 0
    while k < n and G[k, k] == 1.0 and np.count_nonzero(G[k]) == 1:
        k += 1
    return k


def dual_active_set(active: InequalityRows, b: FloatArray, lo: FloatArray, hi: FloatArray, n_var: int
                    ) -> tuple[FloatArray, int] | None:
    """Goldfarb-Idnani dual active-set method on cached matrices; None if it does not converge.

    Starts at the equality-only optimum (dual feasible) and adds the most violated inequality row at a time,
    taking the largest step that keeps every multiplier >= 0 and dropping the row whose multiplier reaches
    zero first (Goldfarb & Idnani 1983). It ends at the QP's optimum when no row is violated; the last working
    set is solved once more so the equalities hold to round-off. Rows are written as
    ``s_j g_j z >= s_j bound_j`` (s = +1 at a lower bound, -1 at an upper one).
    """
    ok, z, steps = _dual_active_set(active.G, active.HiG, active.HiA, active.S_e, active.AHG, active.row_scale,
                                    np.ascontiguousarray(b), lo, hi, MAX_ACTIVE_SET_ITERATIONS, LIMIT_TOL, DEPENDENT,
                                    active.n_identity)
    return (z, int(steps)) if ok else None


def feasible(g: FloatArray, lo: FloatArray, hi: FloatArray) -> bool:
    return bool(np.all(g >= lo - LIMIT_TOL) and np.all(g <= hi + LIMIT_TOL))


def meets(active: InequalityRows, z: FloatArray, lo: FloatArray, hi: FloatArray) -> bool:
    """Whether ``z`` meets every inequality row (``feasible(active.G @ z, lo, hi)``; the leading identity rows
    read off z)."""
    k = active.n_identity
    g = z[:k] if k == active.G.shape[0] else np.concatenate([z[:k], active.G[k:] @ z])
    return feasible(g, lo, hi)


# ----------------------------------------------------------------------------------------- compiled kernel
# The working set's N = C H^-1 C' and Qt = C H^-1 (equality rows first, then the active inequality rows with
# their signs) live in preallocated buffers; ``size = m_e + k``. HiG = G H^-1 and HiA = A H^-1 by rows.


@numba.njit(cache=True, nogil=True)
def _row_dot(G: FloatArray, i: int, v: FloatArray, n_identity: int) -> float:  # pragma: no cover - compiled
    """g_i . v (a lookup for the leading identity rows)."""
    out: float = v[i] if i < n_identity else np.dot(G[i], v)
    return out


@numba.njit(cache=True, nogil=True)
def _column(p: int, s_p: float, AHG: FloatArray, G: FloatArray, HiG: FloatArray, rows: NDArray[np.int64],
            signs: FloatArray, k: int, m_e: int, n_identity: int) -> FloatArray:  # pragma: no cover - compiled
    """C H^-1 n_p for n_p = s_p g_p, shape (m_e + k,)."""
    out = np.empty(m_e + k)
    for i in range(m_e):
        out[i] = s_p * AHG[i, p]
    for j in range(k):
        out[m_e + j] = s_p * signs[j] * _row_dot(G, rows[j], HiG[p], n_identity)
    return out


@numba.njit(cache=True, nogil=True)
def _combine(Qt: FloatArray, size: int, coef: FloatArray) -> FloatArray:  # pragma: no cover - compiled
    """Qt[:size]' coef, shape (n,) (explicit loops: no temporary array per row)."""
    n = Qt.shape[1]
    out = np.zeros(n)
    for i in range(size):
        c = coef[i]
        for j in range(n):
            out[j] += c * Qt[i, j]
    return out


@numba.njit(cache=True, nogil=True)
def _direction(HiG: FloatArray, p: int, s_p: float, Qt: FloatArray, size: int, r: FloatArray
               ) -> FloatArray:  # pragma: no cover - compiled
    """The primal step direction ``s_p H^-1 g_p - Qt[:size]' r``, shape (n,)."""
    out = _combine(Qt, size, r)
    for j in range(out.size):
        out[j] = s_p * HiG[p, j] - out[j]
    return out


@numba.njit(cache=True, nogil=True)
def _factor(N: FloatArray, L: FloatArray, size: int) -> bool:  # pragma: no cover - compiled
    """Cholesky factor of N[:size, :size] into L; False when not (numerically) positive definite."""
    for i in range(size):
        for j in range(i + 1):
            acc = N[i, j]
            for q in range(j):
                acc -= L[i, q] * L[j, q]
            if i == j:
                if acc <= 0.0:
                    return False
                L[i, i] = np.sqrt(acc)
            else:
                L[i, j] = acc / L[j, j]
    return _well_conditioned(L, size)


@numba.njit(cache=True, nogil=True)
def _well_conditioned(L: FloatArray, size: int) -> bool:  # pragma: no cover - compiled
    if size == 0:
        return True
    lo, hi = np.inf, 0.0
    for i in range(size):
        d = abs(L[i, i])
        lo, hi = min(lo, d), max(hi, d)
    return lo >= 1e-7 * hi


@numba.njit(cache=True, nogil=True)
def _extend(L: FloatArray, size: int, column: FloatArray, diagonal: float) -> bool:  # pragma: no cover
    """Append a row/column to the factor of N[:size, :size] (the new N entries: column, diagonal)."""
    acc = diagonal
    for i in range(size):
        v = column[i]
        for q in range(i):
            v -= L[i, q] * L[size, q]
        L[size, i] = v / L[i, i]
        acc -= L[size, i] * L[size, i]
    if acc <= 0.0:
        return False
    L[size, size] = np.sqrt(acc)
    return _well_conditioned(L, size + 1)


@numba.njit(cache=True, nogil=True)
def _solve(L: FloatArray, size: int, rhs: FloatArray) -> FloatArray:  # pragma: no cover - compiled
    """N^-1 rhs from the factor L of N[:size, :size]."""
    y = np.empty(size)
    for i in range(size):
        v = rhs[i]
        for q in range(i):
            v -= L[i, q] * y[q]
        y[i] = v / L[i, i]
    x = np.empty(size)
    for i in range(size - 1, -1, -1):
        v = y[i]
        for q in range(i + 1, size):
            v -= L[q, i] * x[q]
        x[i] = v / L[i, i]
    return x


@numba.njit(cache=True, nogil=True)
def _add(N: FloatArray, Qt: FloatArray, column: FloatArray, p: int, s_p: float, G: FloatArray, HiG: FloatArray,
         size: int, n_identity: int) -> None:  # pragma: no cover - compiled
    N[:size, size] = column
    N[size, :size] = column
    N[size, size] = _row_dot(G, p, HiG[p], n_identity)
    Qt[size] = s_p * HiG[p]


@numba.njit(cache=True, nogil=True)
def _drop(N: FloatArray, Qt: FloatArray, rows: NDArray[np.int64], signs: FloatArray, u: FloatArray, j: int,
          m_e: int, k: int) -> None:  # pragma: no cover - compiled
    size, pos = m_e + k, m_e + j
    for i in range(pos, size - 1):
        N[i, :size] = N[i + 1, :size]
        Qt[i] = Qt[i + 1]
    for i in range(pos, size - 1):
        N[:size - 1, i] = N[:size - 1, i + 1]
    for i in range(j, k - 1):
        rows[i], signs[i], u[i] = rows[i + 1], signs[i + 1], u[i + 1]


@numba.njit(cache=True, nogil=True)
def _bounds_of(rows: NDArray[np.int64], signs: FloatArray, k: int, lo: FloatArray, hi: FloatArray,
               b: FloatArray) -> FloatArray:  # pragma: no cover - compiled
    m_e = b.size
    rhs = np.empty(m_e + k)
    rhs[:m_e] = b
    for j in range(k):
        rhs[m_e + j] = signs[j] * (lo[rows[j]] if signs[j] > 0 else hi[rows[j]])
    return rhs


@numba.njit(cache=True, nogil=True)
def _dual_active_set(G: FloatArray, HiG: FloatArray, HiA: FloatArray, S_e: FloatArray, AHG: FloatArray,
                     row_scale: FloatArray, b: FloatArray, lo: FloatArray, hi: FloatArray, max_steps: int, tol: float,
                     dependent: float, n_identity: int) -> tuple[bool, FloatArray, int]:  # pragma: no cover - compiled
    """See :func:`dual_active_set`; returns (converged, z, steps)."""
    n, m_i, m_e = G.shape[1], G.shape[0], b.size
    cap = m_e + min(m_i, n) + 1
    N = np.empty((cap, cap))
    Qt = np.empty((cap, n))
    N[:m_e, :m_e] = S_e
    Qt[:m_e] = HiA
    L = np.empty((cap, cap))
    in_ws = np.zeros(m_i, dtype=np.bool_)
    rows = np.empty(cap, dtype=np.int64)
    signs = np.empty(cap)
    u = np.zeros(cap)
    k = 0
    fail = (False, np.zeros(n), 0)
    if not _factor(N, L, m_e):
        return fail
    z = _combine(Qt, m_e, _solve(L, m_e, b))
    steps = 0
    while steps < max_steps:
        g = np.empty(m_i)
        g[:n_identity] = z[:n_identity]
        if n_identity < m_i:
            g[n_identity:] = G[n_identity:] @ z
        p, worst = -1, tol
        for i in range(m_i):
            e = max(lo[i] - g[i], g[i] - hi[i])
            if e > worst and not in_ws[i]:
                p, worst = i, e
        if p < 0:
            lam = _solve(L, m_e + k, _bounds_of(rows, signs, k, lo, hi, b))
            return True, _combine(Qt, m_e + k, lam), steps
        s_p = 1.0 if g[p] < lo[p] else -1.0
        bound_p = lo[p] if s_p > 0 else hi[p]
        u_p = 0.0
        while True:
            steps += 1
            if steps > max_steps or m_e + k + 1 >= cap:
                return fail
            col = _column(p, s_p, AHG, G, HiG, rows, signs, k, m_e, n_identity)
            r = _solve(L, m_e + k, col)
            z_dir = _direction(HiG, p, s_p, Qt, m_e + k, r)
            t1, j1 = np.inf, -1
            for j in range(k):
                rj = r[m_e + j]
                if rj > 1e-12 and u[j] / rj < t1:
                    t1, j1 = u[j] / rj, j
            denom = s_p * _row_dot(G, p, z_dir, n_identity)
            if abs(denom) <= dependent * row_scale[p]:  # n_p depends on the working set: a dual-only step
                if j1 < 0:
                    return fail  # infeasible: left to PIQP and its diagnosis
                for j in range(k):
                    u[j] -= t1 * r[m_e + j]
                u_p += t1
                in_ws[rows[j1]] = False
                _drop(N, Qt, rows, signs, u, j1, m_e, k)
                k -= 1
                if not _factor(N, L, m_e + k):
                    return fail
                continue
            t2 = (s_p * bound_p - s_p * _row_dot(G, p, z, n_identity)) / denom
            t = min(t1, t2)
            for j in range(n):
                z[j] += t * z_dir[j]
            for j in range(k):
                u[j] -= t * r[m_e + j]
            u_p += t
            if t2 <= t1:
                _add(N, Qt, col, p, s_p, G, HiG, m_e + k, n_identity)
                if not _extend(L, m_e + k, col, N[m_e + k, m_e + k]):
                    return fail
                rows[k], signs[k], u[k] = p, s_p, u_p
                in_ws[p] = True
                k += 1
                break
            in_ws[rows[j1]] = False
            _drop(N, Qt, rows, signs, u, j1, m_e, k)
            k -= 1
            if not _factor(N, L, m_e + k):
                return fail
    return fail


def compile_kernel() -> None:
    """Compile (or load from numba's on-disk cache) the active-set kernel on a tiny problem, e.g. while
    building an image, so the first real plan does not pay the ~10 s compilation."""
    H = np.eye(2)
    rows = InequalityRows.build(H, np.ones((1, 2)), np.eye(2), offset=np.zeros(2), kinds=np.zeros(2, dtype=np.intp),
                                joints=np.zeros(2, dtype=np.intp), frames=np.arange(2), names=("a", "b"))
    dual_active_set(rows, np.array([1.0]), np.array([-np.inf, -np.inf]), np.array([0.25, np.inf]), 2)
