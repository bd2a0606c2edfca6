"""The compiled dual active-set method against PIQP on random strictly convex QPs (synthetic: solver math)."""

from __future__ import annotations

import numpy as np
import piqp
import pytest

from fpca.planning.active_set import InequalityRows, _dual_active_set, dual_active_set


def _piqp(H: np.ndarray, A: np.ndarray, b: np.ndarray, G: np.ndarray, lo: np.ndarray, hi: np.ndarray) -> np.ndarray:
    s = piqp.DenseSolver()
    s.settings.verbose = False
    s.settings.eps_abs = s.settings.eps_rel = 1e-11
    s.setup(P=np.asfortranarray(H), c=np.zeros(H.shape[0]), A=np.asfortranarray(A), b=b, G=np.asfortranarray(G),
            h_l=lo, h_u=hi)
    assert s.solve() == piqp.PIQP_SOLVED
    return np.array(s.result.x)


@pytest.mark.parametrize("seed", range(20))
def test_dual_active_set_matches_piqp_on_random_qps(seed: int) -> None:
    rng = np.random.default_rng(seed)
    n, m_e, m_i = int(rng.integers(5, 40)), int(rng.integers(0, 4)), int(rng.integers(5, 60))
    M = rng.normal(size=(n, n))
    H = M @ M.T + 0.1 * np.eye(n)
    A = rng.normal(size=(m_e, n))
    b = rng.normal(size=m_e)
    box = rng.random() < 0.5
    G = np.vstack([np.eye(n), rng.normal(size=(m_i, n))]) if box else rng.normal(size=(m_i, n))
    z_free = np.linalg.lstsq(A, b, rcond=None)[0] if m_e else np.zeros(n)
    g_free = G @ z_free
    width = rng.uniform(0.1, 1.0, size=G.shape[0])
    lo, hi = g_free - width, g_free + width  # feasible: z_free satisfies them
    lo[rng.random(G.shape[0]) < 0.3] = -np.inf
    rows = InequalityRows.build(H, A, G, offset=np.zeros(G.shape[0]), kinds=np.zeros(G.shape[0], dtype=np.intp),
                                joints=np.zeros(G.shape[0], dtype=np.intp), frames=np.arange(G.shape[0]),
                                names=tuple(str(i) for i in range(G.shape[0])))
    solved = dual_active_set(rows, b, lo, hi, n)
    assert solved is not None
    z, _ = solved
    np.testing.assert_allclose(A @ z, b, atol=1e-9)
    assert np.all(G @ z >= lo - 1e-9) and np.all(G @ z <= hi + 1e-9)
    np.testing.assert_allclose(z, _piqp(H, A, b, G, lo, hi), atol=1e-6 * max(1.0, np.abs(z).max()))
    assert rows.n_identity == (n if box else 0)


def test_inequality_rows_are_read_only_and_the_kernel_runs_without_the_gil() -> None:
    """One InequalityRows serves concurrent plans: its arrays are frozen copies (the caller's stay writable),
    and the compiled kernel releases the GIL so those plans solve in parallel."""
    G, kinds = np.vstack([np.eye(3), np.ones((1, 3))]), np.zeros(4, dtype=np.intp)
    rows = InequalityRows.build(np.eye(3), np.ones((1, 3)), G, offset=np.zeros(4), kinds=kinds, joints=kinds,
                                frames=np.arange(4), names=("a", "b", "c", "d"))
    arrays = [v for v in vars(rows).values() if isinstance(v, np.ndarray)]
    assert len(arrays) == 13 and not any(a.flags.writeable for a in arrays)
    assert G.flags.writeable and kinds.flags.writeable
    assert _dual_active_set.targetoptions["nogil"]


def test_limit_rows_sum_only_their_nonzero_span_and_match_the_full_product_to_the_bit() -> None:
    """A limit row's value is summed over its design row's nonzero columns only (a B-spline row has degree + 1):
    the same terms in the same order as the full product, so the same float."""
    from scipy.interpolate import BSpline

    from fpca.planning.active_set import _row_values, _spans

    knots = np.concatenate([np.zeros(3), np.linspace(0, 1, 9), np.ones(3)])
    design = np.asarray(BSpline(knots, np.eye(11), 3, extrapolate=False)(np.linspace(0, 1, 40)))
    spans = _spans(design)
    assert np.all(spans[:, 1] - spans[:, 0] <= 4)
    nonzero = np.flatnonzero(design[17])
    assert (spans[17, 0], spans[17, 1]) == (nonzero[0], nonzero[-1] + 1)
    rng = np.random.default_rng(0)
    n_dof, n = 2, 5
    curves = rng.normal(size=(11 * n_dof, n))
    rows = np.repeat(np.arange(40), n_dof)
    joints = np.tile(np.arange(n_dof), 40)
    z = rng.normal(size=n)
    c = curves @ z
    full = np.array([sum(design[r, q] * c[q * n_dof + d] for q in range(11))
                     for r, d in zip(rows, joints, strict=True)])
    got = _row_values(np.zeros((rows.size, n)), z, 0, design, rows.astype(np.intp), curves, spans,
                      joints.astype(np.intp))
    assert np.array_equal(got, full)


def test_a_row_far_from_its_bounds_that_a_step_violates_is_still_met() -> None:
    """Rows are rescanned every step only near their bounds; one far from them when scanned (here z0 + z1, 0.2 of
    its 0.7 span inside) that the step onto z0 >= 1 pushes past its bound is found by the scan of every row
    that confirms the optimum: min |z|^2 with z0 >= 1, z0 + z1 <= 0.5 is (1, -0.5)."""
    G = np.array([[1.0, 0.0], [1.0, 1.0]])
    kinds = np.ones(2, dtype=np.intp)
    rows = InequalityRows.build(np.eye(2), np.zeros((0, 2)), G, offset=np.zeros(2), kinds=kinds, joints=kinds,
                                frames=np.arange(2), names=("a", "b"))
    solved = dual_active_set(rows, np.zeros(0), np.array([1.0, -0.2]), np.array([2.0, 0.5]), 2)
    assert solved is not None
    np.testing.assert_allclose(solved[0], [1.0, -0.5], atol=1e-12)
