"""Edges of the functional-data core that the cross-checks against scikit-fda do not reach: the default
penalty, the GCV search against a brute-force search, its end of range, wide bases, read-only caches."""

from __future__ import annotations

import numpy as np
import pytest
from skfda.misc.operators import LinearDifferentialOperator, gram_matrix
from skfda.representation.basis import BSplineBasis as SkBSplineBasis

from fpca.cache import PROCESS_BUDGET, set_process_budget
from fpca.errors import InputError
from fpca.functional import BSplineBasis, FunctionalData, Smoother, smooth_curves, smoother_for
from fpca.functional.smoothing import GCV_DECADES


def test_the_default_penalty_is_the_squared_curvature() -> None:
    """f(t) = t^2 on [0, 2] is a cubic spline exactly: integral of f''^2 = 4 * 2 = 8 (of f'^2: 32/3)."""
    basis = BSplineBasis(12, domain=(0.0, 2.0))
    t = np.linspace(0, 2, 400)
    coefs = np.linalg.lstsq(basis.design(t), t**2, rcond=None)[0]
    assert coefs @ basis.penalty_matrix() @ coefs == pytest.approx(8.0, rel=1e-9)
    assert coefs @ basis.penalty_matrix(1) @ coefs == pytest.approx(32.0 / 3.0, rel=1e-9)
    assert not basis.penalty_matrix().flags.writeable


def test_gcv_lambda_is_the_minimum_of_a_brute_force_search() -> None:
    rng = np.random.default_rng(4)
    t = np.linspace(0, 1, 60)
    Y = np.column_stack([np.sin(2 * np.pi * t * f) + rng.normal(0, 0.2, t.size) for f in (1.0, 1.5, 2.0)])
    smoother = Smoother(BSplineBasis(20), t)
    lam = smoother.choose_lambda(Y)
    decades = np.linspace(-6, 2, 4001)
    summed = [float(np.sum(smoother.gcv(Y, smoother.lambda_scale * 10.0**d))) for d in decades]
    best = smoother.lambda_scale * 10.0 ** decades[int(np.argmin(summed))]
    assert abs(np.log10(lam / best)) < 0.005  # the bounded refinement reaches the minimum, not a grid point
    assert float(np.sum(smoother.gcv(Y, lam))) <= min(summed) * (1 + 1e-6)


def test_gcv_of_straight_lines_takes_the_smoothest_end_of_the_range() -> None:
    """A line has no curvature: the more penalty the fewer degrees of freedom at no cost, so GCV runs to the top
    of its range, ``lambda_scale * 10 ** 6``."""
    rng = np.random.default_rng(1)
    t = np.linspace(0, 1, 40)
    Y = np.column_stack([0.3 + 2.0 * t + rng.normal(0, 0.05, t.size), -1.0 * t + rng.normal(0, 0.05, t.size)])
    smoother = Smoother(BSplineBasis(15), t)
    assert GCV_DECADES == (-12.0, 6.0)
    assert smoother.choose_lambda(Y) == pytest.approx(smoother.lambda_scale * 1e6, rel=1e-12)


def test_wide_bases_hold_their_coefficients() -> None:
    basis = BSplineBasis(300)
    fd = FunctionalData(basis, np.zeros((2, 300)))
    assert fd.coefs.shape == (2, 300)
    with pytest.raises(InputError, match=r"coefs must have shape \(n_curves, 300\)"):
        FunctionalData(basis, np.zeros((2, 299)))


def test_coefficients_of_more_than_two_dimensions_are_an_input_error() -> None:
    """The docstring's shape is (n_curves, n_basis): a 3-D array is wrong even when its 2nd axis is n_basis."""
    basis = BSplineBasis(8)
    with pytest.raises(InputError, match=r"coefs must have shape \(n_curves, 8\)"):
        FunctionalData(basis, np.zeros((2, 8, 1)))


def test_gcv_lambda_refines_to_the_right_of_the_best_grid_point() -> None:
    """scikit-fda's basis and penalty give an independent GCV curve; for this data its minimum lies ~0.11 decade
    above the best grid point (a third of a decade apart), so a search left of that point alone would miss it."""
    rng = np.random.default_rng(3)
    t = np.linspace(0, 1, 50)
    Y = np.column_stack([np.sin(2 * np.pi * t * f) + rng.normal(0, 0.3, t.size) for f in (1.0, 2.0)])
    sk_basis = SkBSplineBasis(domain_range=(0.0, 1.0), n_basis=15, order=4)
    b = sk_basis(t)[..., 0].T
    r = gram_matrix(LinearDifferentialOperator(2), sk_basis)

    def summed_gcv(lam: float) -> float:
        hat = b @ np.linalg.solve(b.T @ b + lam * r, b.T)
        return float(t.size * np.sum((Y - hat @ Y) ** 2) / (t.size - np.trace(hat)) ** 2)

    decades = np.linspace(-6.0, -2.0, 4001)  # 0.001-decade steps around the optimum (~1.7e-4)
    best = 10.0 ** decades[int(np.argmin([summed_gcv(10.0**d) for d in decades]))]
    lam = Smoother(BSplineBasis(15), t).choose_lambda(Y)
    assert abs(np.log10(lam / best)) < 0.005  # the dense grid's resolution, far below the 0.11 decade at stake


def test_an_ill_conditioned_interpolation_still_has_undefined_gcv() -> None:
    """n == n_basis and lambda = 0 interpolate, so n - df = 0 exactly and GCV is 0/0 (reported inf); samples
    pushed near the ends of their Schoenberg-Whitney ranges (cond(B) ~ 3.5e4) leave n - df ~ 1.5e-7 of rounding
    here, which must still count as zero (the code's tolerance is 1e-8 * n = 1.2e-6 for 120 samples)."""
    basis = BSplineBasis(120)
    greville = np.convolve(basis.knots[1:-1], np.ones(3) / 3, mode="valid")
    t = np.clip(greville + 0.49997 / 117 * np.where(np.arange(120) % 2 == 0, 1.0, -1.0), 0.0, 1.0)
    y = np.cos(5 * t)
    fd = Smoother(basis, t).smooth(y, lam=0.0)
    np.testing.assert_allclose(fd.evaluate(t)[:, 0], y, atol=1e-9)  # it does interpolate
    assert fd.gcv is not None and np.isinf(fd.gcv[0])


def test_shared_smoothers_are_reused_for_equal_arguments() -> None:
    basis, t = BSplineBasis(9), np.linspace(0.0, 1.0, 23)
    first = smoother_for(basis, t)
    assert smoother_for(basis, t.copy()) is first  # equal basis and times: the cached one, not a new build


def test_shared_smoothers_are_kept_within_the_cache_budget() -> None:
    """Smoothers count against the process's byte budget (fpca.cache), least recently used first: with a 40 MB
    budget, 40 smoothers of 20,000-20,039 samples (each counted as 16 MB: its 1 MB design matrix and up to 15
    coefficient maps as big) do not all stay, the newest does, and the budget is never passed."""
    before = PROCESS_BUDGET.limit
    set_process_budget(40 * 1024 * 1024)
    try:
        basis = BSplineBasis(6)
        times = [np.linspace(0.0, 1.0, 20_000 + k) for k in range(40)]  # sizes no other test uses
        built = [smoother_for(basis, t) for t in times]
        assert PROCESS_BUDGET.used <= PROCESS_BUDGET.limit
        assert smoother_for(basis, times[-1]) is built[-1]
        assert smoother_for(basis, times[0]) is not built[0]
    finally:
        set_process_budget(before)


def test_cached_smoothing_matrices_are_read_only() -> None:
    smoother = Smoother(BSplineBasis(10), np.linspace(0, 1, 30))
    for a in (smoother.t, smoother.design, smoother._btb, smoother._penalty):
        assert not a.flags.writeable


@pytest.mark.parametrize("lam", ["abc", [1, 2], None, float("nan"), -1.0])
def test_a_bad_lambda_is_an_input_error(lam: object) -> None:
    t = np.linspace(0, 1, 20)
    if lam is None:  # None means: choose by GCV
        assert smooth_curves(t, np.sin(t), BSplineBasis(8), lam=None).lam is not None
        return
    with pytest.raises(InputError, match="lambda must be"):
        smooth_curves(t, np.sin(t), BSplineBasis(8), lam=lam)  # type: ignore[arg-type]
