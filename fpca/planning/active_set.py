"""Inequality rows of a plan request and the Goldfarb-Idnani dual active-set method that meets them.

The planner's QP is ``min z'Hz/2`` subject to ``A z = b`` and ``lo <= G z <= hi``. Everything that depends only
on the constraint structure (``H^-1 A'``, ``A H^-1 A'``, the score box's ``H^-1``) is computed once per structure
(:class:`InequalityRows`); a request then only supplies ``b``, ``lo`` and ``hi``. A limit row's ``H^-1 g`` is
computed from the Hessian's Cholesky factor when the row enters the working set (a plan activates a few of its
rows per frame and joint; precomputing all of them cost ``rows x n_var^2`` per structure). The iterations are compiled
with numba: each step is a few small dot products and one small Cholesky solve, so interpreted NumPy spent
most of its time in call overhead (measured ~60 us a step, against a few us compiled).
Each step rescans only the rows that were near their bounds (within NEAR of their span) at the last scan of
every row; every row is scanned again whenever those are all met, so the optimum is confirmed on every row (a
plan with joint limits at 2,400 frames has ~10^4 rows and takes ~10 steps: 2-3 full scans instead of 10).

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
    """Per structure, objective and inequality layout: everything the active-set loop needs (read-only).

    The products of the leading identity rows (the score box: ``H^-1`` itself, the same for every structure of a
    Hessian) are precomputed; those of the other rows (joint and velocity limits, a row per frame and joint, of
    which a plan activates a few) are computed by the kernel when a row enters the working set, from the
    Hessian's Cholesky factor: ``n_var^2`` a row that enters, instead of ``rows x n_var^2`` per structure."""

    factor: FloatArray  # (n, n) lower Cholesky factor of H
    S_e: FloatArray  # A H^-1 A'
    G: FloatArray  # (m_i, n_var) inequality rows
    A: FloatArray  # (m_e, n_var) equality rows
    AHG: FloatArray  # A H^-1 G' of the identity rows, (m_e, n_identity)
    names: tuple[str, ...]
    offset: FloatArray  # (m_i,) centroid's value of each inequality row
    kinds: IntArray  # (m_i,) 0 score box, 1 joint limit (joint index in ``joints``), 2 velocity limit
    joints: IntArray  # (m_i,)
    frames: IntArray  # (m_i,) frame of a limit row (score-box rows: their variable index)
    row_scale: FloatArray  # (n_identity,) |H^-1 g_i| |g_i| of the identity rows, for dependency tests
    HiG: FloatArray  # G H^-1 of the identity rows (rows of H^-1), (n_identity, n_var)
    HiA: FloatArray  # A H^-1, rows contiguous for the compiled kernel
    n_identity: int  # the first rows of G are identity rows (the score box): their products are lookups
    rows_of_kind: tuple[IntArray, IntArray, IntArray]  # indices of the rows of kinds 0, 1 and 2
    # The rows after the identity ones as products, when the caller has them: row i's value is
    # design[design_row[i]] . (curves @ z)[joint i :: n_dof] (basis (n_designs, n_basis), curves (n_basis n_dof,
    # n)): n_basis per row and n_basis n_dof n per scan instead of n per row (G itself: tens of MB at 10^4 frames)
    factored: tuple[FloatArray, IntArray, FloatArray]
    # (n_designs, 2): the columns [first, last) of each design row's nonzeros (a B-spline basis row has degree + 1
    # of them): a row's value sums only those, in the same order, so it is the full sum's to the bit
    spans: IntArray

    @classmethod
    def build(cls, H: FloatArray, A: FloatArray, G: FloatArray, *, offset: FloatArray, kinds: IntArray,
              joints: IntArray, frames: IntArray, names: tuple[str, ...], factor: FloatArray | None = None,
              inverse: FloatArray | None = None,
              factored: tuple[FloatArray, IntArray, FloatArray] | None = None) -> InequalityRows:
        """The cached products for objective Hessian H (n, n), equality rows A (m_e, n), inequality rows G;
        ``factor`` (H's lower Cholesky factor) and ``inverse`` (H^-1) when the caller has them cached;
        ``factored``: (design, design_row, curves) giving the non-identity rows as products (see the field)."""
        L = scipy.linalg.cholesky(H, lower=True) if factor is None else factor
        n_identity = _leading_identity_rows(G)
        HiA = scipy.linalg.cho_solve((L, True), A.T).T if A.shape[0] else np.zeros((0, H.shape[0]))
        if n_identity:
            Hi = scipy.linalg.cho_solve((L, True), np.eye(H.shape[0])) if inverse is None else inverse
            HiG = Hi[:n_identity]
        else:
            HiG = np.zeros((0, H.shape[0]))
        kinds = np.asarray(kinds, dtype=np.intp)
        # The products are computed here and held by no one else: frozen in place (copy=False), not copied.
        return cls(factor=read_only(L, np.float64), S_e=read_only(A @ HiA.T, copy=False),
                   G=read_only(np.array(G, dtype=np.float64, order="C"), copy=False),
                   A=read_only(np.array(A, dtype=np.float64, order="C"), copy=False),
                   AHG=read_only(np.ascontiguousarray(A @ HiG.T), copy=False), names=names,
                   offset=read_only(offset, np.float64), kinds=read_only(kinds, np.intp),
                   joints=read_only(joints, np.intp), frames=read_only(frames, np.intp),
                   row_scale=read_only(np.maximum(np.linalg.norm(HiG, axis=1), 1e-300), copy=False),
                   HiG=read_only(np.ascontiguousarray(HiG), np.float64), HiA=read_only(np.ascontiguousarray(HiA),
                                                                                      np.float64),
                   n_identity=n_identity,
                   rows_of_kind=(read_only(np.flatnonzero(kinds == 0)), read_only(np.flatnonzero(kinds == 1)),
                                 read_only(np.flatnonzero(kinds == 2))),
                   factored=(read_only(np.zeros((0, 0))), read_only(np.zeros(0, dtype=np.intp)),
                             read_only(np.zeros((0, 0)))) if factored is None else
                   (read_only(np.ascontiguousarray(factored[0]), np.float64), read_only(factored[1], np.intp),
                    read_only(np.ascontiguousarray(factored[2]), np.float64)),
                   spans=_spans(np.zeros((0, 0)) if factored is None else factored[0]))


def _spans(design: FloatArray) -> IntArray:
    """(n_rows, 2): the first column of each row's nonzeros and one past its last (0, 0 for a zero row)."""
    if design.size == 0:
        return read_only(np.zeros((design.shape[0], 2), dtype=np.intp), np.intp)
    nonzero = np.asarray(design) != 0
    any_nz = nonzero.any(axis=1)
    first = np.where(any_nz, np.argmax(nonzero, axis=1), 0)
    last = np.where(any_nz, design.shape[1] - np.argmax(nonzero[:, ::-1], axis=1), 0)
    return read_only(np.stack([first, last], axis=1).astype(np.intp), np.intp)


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
                                    active.n_identity, active.factor, active.A, *active.factored, active.spans,
                                    active.joints)
    return (z, int(steps)) if ok else None


def feasible(g: FloatArray, lo: FloatArray, hi: FloatArray) -> bool:
    return bool(np.all(g >= lo - LIMIT_TOL) and np.all(g <= hi + LIMIT_TOL))


def row_bounds(active: InequalityRows, box: tuple[FloatArray, FloatArray], limits: FloatArray | None,
               vmax: FloatArray | None) -> tuple[FloatArray, FloatArray]:
    """(lo, hi) of every row, each (m_i,): the score ``box`` (lower, upper) (n_var,) on its rows, joint ``limits``
    (n_dof, 2) and velocity limits ``vmax`` (n_dof,) less each row's centroid value (absent: unbounded)."""
    none = np.zeros(0)
    return _row_bounds(active.kinds, active.joints, active.frames, active.offset, box[0], box[1],
                       none.reshape(0, 2) if limits is None else np.ascontiguousarray(limits),
                       none if vmax is None else vmax)


@numba.njit(cache=True, nogil=True)
def _row_bounds(kinds: IntArray, joints: IntArray, index: IntArray, offset: FloatArray, box_lo: FloatArray,
                box_hi: FloatArray, limits: FloatArray, vmax: FloatArray
                ) -> tuple[FloatArray, FloatArray]:  # pragma: no cover - compiled
    m = kinds.size
    lo, hi = np.full(m, -np.inf), np.full(m, np.inf)
    for i in range(m):
        if kinds[i] == 0:
            lo[i], hi[i] = box_lo[index[i]], box_hi[index[i]]
        elif kinds[i] == 1 and limits.shape[0]:
            lo[i], hi[i] = limits[joints[i], 0] - offset[i], limits[joints[i], 1] - offset[i]
        elif kinds[i] == 2 and vmax.size:
            lo[i], hi[i] = -vmax[joints[i]] - offset[i], vmax[joints[i]] - offset[i]
    return lo, hi


# ----------------------------------------------------------------------------------------- compiled kernel
# The working set's N = C H^-1 C' and Qt = C H^-1 (equality rows first, then the active inequality rows with
# their signs) live in preallocated buffers; ``size = m_e + k``. HiG = G H^-1 and HiA = A H^-1 by rows.


@numba.njit(cache=True, nogil=True)
def _row_dot(G: FloatArray, i: int, v: FloatArray, n_identity: int) -> float:  # pragma: no cover - compiled
    """g_i . v (a lookup for the leading identity rows)."""
    out: float = v[i] if i < n_identity else np.dot(G[i], v)
    return out


@numba.njit(cache=True, nogil=True, fastmath={"reassoc", "contract"})
def _hessian_solve(factor: FloatArray, g: FloatArray) -> FloatArray:  # pragma: no cover - compiled
    """H^-1 g from H's lower Cholesky factor: forward (dot form) then backward substitution (axpy form), both
    on contiguous rows of the factor."""
    n = g.size
    y = np.empty(n)
    for i in range(n):
        acc = g[i]
        for q in range(i):
            acc -= factor[i, q] * y[q]
        y[i] = acc / factor[i, i]
    for i in range(n - 1, -1, -1):
        y[i] /= factor[i, i]
        v = y[i]
        for q in range(i):
            y[q] -= factor[i, q] * v
    return y


@numba.njit(cache=True, nogil=True)
def _products(p: int, G: FloatArray, HiG: FloatArray, AHG: FloatArray, row_scale: FloatArray, n_identity: int,
              factor: FloatArray, A: FloatArray) -> tuple[FloatArray, FloatArray, float]:  # pragma: no cover
    """(H^-1 g_p, A H^-1 g_p, |H^-1 g_p| |g_p|) of row p: looked up for an identity row, computed for others."""
    if p < n_identity:
        return HiG[p].copy(), AHG[:, p].copy(), row_scale[p]
    h = _hessian_solve(factor, G[p])
    ah = np.empty(A.shape[0])
    for i in range(A.shape[0]):
        ah[i] = np.dot(A[i], h)
    scale: float = max(float(np.linalg.norm(h) * np.linalg.norm(G[p])), 1e-300)
    return h, ah, scale


@numba.njit(cache=True, nogil=True)
def _column(s_p: float, ah: FloatArray, G: FloatArray, h: FloatArray, rows: NDArray[np.int64],
            signs: FloatArray, k: int, m_e: int, n_identity: int) -> FloatArray:  # pragma: no cover - compiled
    """C H^-1 n_p for n_p = s_p g_p (``h = H^-1 g_p``, ``ah = A h``), shape (m_e + k,)."""
    out = np.empty(m_e + k)
    for i in range(m_e):
        out[i] = s_p * ah[i]
    for j in range(k):
        out[m_e + j] = s_p * signs[j] * _row_dot(G, rows[j], h, n_identity)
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
def _direction(h: FloatArray, s_p: float, Qt: FloatArray, size: int, r: FloatArray
               ) -> FloatArray:  # pragma: no cover - compiled
    """The primal step direction ``s_p H^-1 g_p - Qt[:size]' r`` (``h = H^-1 g_p``), shape (n,)."""
    out = _combine(Qt, size, r)
    for j in range(out.size):
        out[j] = s_p * h[j] - out[j]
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
def _add(N: FloatArray, Qt: FloatArray, column: FloatArray, p: int, s_p: float, G: FloatArray, h: FloatArray,
         size: int, n_identity: int) -> None:  # pragma: no cover - compiled
    N[:size, size] = column
    N[size, :size] = column
    N[size, size] = _row_dot(G, p, h, n_identity)
    Qt[size] = s_p * h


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
def _meets_all(A: FloatArray, z: FloatArray, b: FloatArray, g: FloatArray, lo: FloatArray, hi: FloatArray,
               tol: float) -> bool:  # pragma: no cover - compiled
    """Whether z meets every row (``g``: the inequality rows' values): equalities to ``tol`` relative to
    max(1, |b|), inequalities to ``tol``."""
    scale = 1.0
    for i in range(b.size):
        scale = max(scale, abs(b[i]))
    for i in range(b.size):
        if abs(np.dot(A[i], z) - b[i]) > tol * scale:
            return False
    return bool(np.all(g >= lo - tol) and np.all(g <= hi + tol))


@numba.njit(cache=True, nogil=True)
def _row_values(G: FloatArray, z: FloatArray, n_identity: int, design: FloatArray, design_row: IntArray,
                curves: FloatArray, spans: IntArray, joints: IntArray) -> FloatArray:  # pragma: no cover - compiled
    """G z, shape (m_i,): the identity rows read off z, the others as products when ``design`` has rows (each
    over its row's nonzero ``spans`` only)."""
    m_i = G.shape[0]
    g = np.empty(m_i)
    g[:n_identity] = z[:n_identity]
    if n_identity == m_i:
        return g
    if design.shape[0] == 0:
        g[n_identity:] = G[n_identity:] @ z
        return g
    c = curves @ z  # (n_basis n_dof,)
    n_dof = c.size // design.shape[1]
    for i in range(n_identity, m_i):
        r, d = design_row[i], joints[i]
        acc = 0.0
        for q in range(spans[r, 0], spans[r, 1]):
            acc += design[r, q] * c[q * n_dof + d]
        g[i] = acc
    return g


NEAR = 0.05  # a row is rescanned every step while within this share of its bounds' span of them


@numba.njit(cache=True, nogil=True)
def _near_rows(g: FloatArray, lo: FloatArray, hi: FloatArray, out: NDArray[np.int64]
               ) -> int:  # pragma: no cover - compiled
    """Write into ``out`` the rows within NEAR of their bounds' span of a bound (or past one); their count. Every
    violated row is among them."""
    n = 0
    for i in range(g.size):
        e = max(lo[i] - g[i], g[i] - hi[i])
        width = hi[i] - lo[i]
        if (e > -NEAR * width) if np.isfinite(width) else np.isfinite(e):
            out[n] = i
            n += 1
    return n


@numba.njit(cache=True, nogil=True)
def _most_violated(g: FloatArray, lo: FloatArray, hi: FloatArray, in_ws: NDArray[np.bool_],
                   rows: NDArray[np.int64], n_rows: int, tol: float) -> int:  # pragma: no cover - compiled
    """The most violated of ``rows[:n_rows]`` outside the working set (by more than ``tol``; the first of equals);
    -1 if none."""
    p, worst = -1, tol
    for j in range(n_rows):
        i = rows[j]
        e = max(lo[i] - g[i], g[i] - hi[i])
        if e > worst and not in_ws[i]:
            p, worst = i, e
    return p


@numba.njit(cache=True, nogil=True)
def _update_rows(g: FloatArray, rows: NDArray[np.int64], n_rows: int, G: FloatArray, z: FloatArray,
                 n_identity: int, design: FloatArray, design_row: IntArray, curves: FloatArray, spans: IntArray,
                 joints: IntArray) -> None:  # pragma: no cover - compiled
    """g[rows[:n_rows]] = their values at z, each computed as :func:`_row_values` computes it (the same floats)."""
    factored = design.shape[0] > 0
    c = curves @ z if factored else np.zeros(0)
    n_dof = c.size // design.shape[1] if factored else 0
    for j in range(n_rows):
        i = rows[j]
        if i < n_identity:
            g[i] = z[i]
        elif not factored:
            g[i] = np.dot(G[i], z)
        else:
            r, d = design_row[i], joints[i]
            acc = 0.0
            for q in range(spans[r, 0], spans[r, 1]):
                acc += design[r, q] * c[q * n_dof + d]
            g[i] = acc


@numba.njit(cache=True, nogil=True)
def _dual_active_set(G: FloatArray, HiG: FloatArray, HiA: FloatArray, S_e: FloatArray, AHG: FloatArray,
                     row_scale: FloatArray, b: FloatArray, lo: FloatArray, hi: FloatArray, max_steps: int, tol: float,
                     dependent: float, n_identity: int, factor: FloatArray, A: FloatArray, design: FloatArray,
                     design_row: IntArray, curves: FloatArray, spans: IntArray, joints: IntArray
                     ) -> tuple[bool, FloatArray, int]:  # pragma: no cover - compiled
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
    near = np.empty(m_i, dtype=np.int64)  # rows near or past their bounds at the last scan of every row
    n_near = -1  # none yet: scan every row
    g = np.empty(m_i)
    while steps < max_steps:
        p = -1
        if n_near >= 0:  # the rows near their bounds first; every row only once these are all met
            _update_rows(g, near, n_near, G, z, n_identity, design, design_row, curves, spans, joints)
            p = _most_violated(g, lo, hi, in_ws, near, n_near, tol)
        if p < 0:
            g = _row_values(G, z, n_identity, design, design_row, curves, spans, joints)
            n_near = _near_rows(g, lo, hi, near)
            p = _most_violated(g, lo, hi, in_ws, near, n_near, tol)
        if p < 0:
            lam = _solve(L, m_e + k, _bounds_of(rows, signs, k, lo, hi, b))
            z = _combine(Qt, m_e + k, lam)
            g = _row_values(G, z, n_identity, design, design_row, curves, spans, joints)
            if not _meets_all(A, z, b, g, lo, hi, tol):  # an ill-conditioned working set's solve
                return fail
            return True, z, steps
        s_p = 1.0 if g[p] < lo[p] else -1.0
        bound_p = lo[p] if s_p > 0 else hi[p]
        h_p, ah_p, scale_p = _products(p, G, HiG, AHG, row_scale, n_identity, factor, A)
        u_p = 0.0
        while True:
            steps += 1
            if steps > max_steps or m_e + k + 1 >= cap:
                return fail
            col = _column(s_p, ah_p, G, h_p, rows, signs, k, m_e, n_identity)
            r = _solve(L, m_e + k, col)
            z_dir = _direction(h_p, s_p, Qt, m_e + k, r)
            t1, j1 = np.inf, -1
            for j in range(k):
                rj = r[m_e + j]
                if rj > 1e-12 and u[j] / rj < t1:
                    t1, j1 = u[j] / rj, j
            denom = s_p * _row_dot(G, p, z_dir, n_identity)
            if abs(denom) <= dependent * scale_p:  # n_p depends on the working set: a dual-only step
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
                _add(N, Qt, col, p, s_p, G, h_p, m_e + k, n_identity)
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
