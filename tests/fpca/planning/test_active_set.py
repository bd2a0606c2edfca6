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
    assert len(arrays) == 12 and not any(a.flags.writeable for a in arrays)
    assert G.flags.writeable and kinds.flags.writeable
    assert _dual_active_set.targetoptions["nogil"]
