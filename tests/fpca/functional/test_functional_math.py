"""Unit tests of the functional-data math on synthetic curves: bases, smoothing, GCV, FPCA, curve CSVs."""

from __future__ import annotations

from pathlib import Path
from typing import Any

import numpy as np
import pytest
from numpy.typing import NDArray

from fpca.arrays import FloatArray
from fpca.errors import InputError, NotFittedError
from fpca.functional import BSplineBasis, FunctionalData, FunctionalPCA, Smoother, smooth_curves
from fpca.io.curves_csv import read_curves_csv


def _dense_quadrature(basis: BSplineBasis, panels: int = 2048) -> tuple[np.ndarray, np.ndarray]:
    """Composite Simpson nodes and weights, ``panels`` per knot interval, shape (n_points,) each.

    Each knot interval gets its own nodes, the right end nudged inside by one ulp, so a derivative
    that jumps at a knot is integrated piece by piece.
    """
    simpson_w = np.ones(panels + 1)
    simpson_w[1:-1:2], simpson_w[2:-1:2] = 4.0, 2.0
    points, weights = [], []
    for left, right in zip(basis.breaks[:-1], basis.breaks[1:], strict=True):
        x = np.linspace(left, right, panels + 1)
        x[-1] = np.nextafter(right, left)
        points.append(x)
        weights.append(simpson_w * (right - left) / (3 * panels))
    return np.concatenate(points), np.concatenate(weights)


def _coefs_of(basis: BSplineBasis, f: FloatArray, t: FloatArray) -> NDArray[np.floating[Any]]:
    """Least-squares coefficients of samples f(t); exact when f lies in the spline space."""
    return np.linalg.lstsq(basis.design(t), f, rcond=None)[0]


def _random_curves(n_curves: int, basis: BSplineBasis, seed: int = 0) -> FunctionalData:
    rng = np.random.default_rng(seed)
    scales = 1.0 / (1.0 + np.arange(basis.n_basis))
    return FunctionalData(basis, rng.normal(size=(n_curves, basis.n_basis)) * scales)


# ---------------------------------------------------------------- bases


@pytest.mark.parametrize(
    ("n_basis", "domain", "order"), [(12, (0.0, 1.0), 4), (25, (0.0, 0.3), 4), (9, (-2.0, 3.0), 3)]
)
def test_gram_and_penalty_match_dense_quadrature(n_basis: int, domain: tuple[float, float], order: int) -> None:
    basis = BSplineBasis(n_basis, domain, order)
    x, w = _dense_quadrature(basis)
    for deriv, matrix in [(0, basis.gram), (1, basis.penalty_matrix(1)), (2, basis.penalty)]:
        values = basis.design(x, deriv)
        dense = values.T @ (w[:, None] * values)
        # Simpson with 2048 panels per piece is good to ~1e-13 of the largest entry; ours is exact.
        assert np.max(np.abs(matrix - dense)) <= 1e-11 * np.max(np.abs(dense)), deriv


def test_gram_of_partition_of_unity_integrates_to_domain_length() -> None:
    basis = BSplineBasis(17, (0.5, 2.0))
    ones = np.ones(basis.n_basis)  # B-splines sum to one
    assert ones @ basis.gram @ ones == pytest.approx(1.5, rel=1e-14)
    assert np.max(np.abs(basis.penalty @ ones)) <= 1e-9 * np.max(np.abs(basis.penalty))


def test_penalty_of_polynomials_equals_known_integrals() -> None:
    basis = BSplineBasis(10, (0.0, 2.0))
    t = np.linspace(0.0, 2.0, 41)
    cubic = _coefs_of(basis, t**3, t)  # t^3 lies in the cubic spline space
    assert cubic @ basis.penalty @ cubic == pytest.approx(36 * 8 / 3, rel=1e-12)  # int (6t)^2 dt
    assert cubic @ basis.penalty_matrix(1) @ cubic == pytest.approx(9 * 32 / 5, rel=1e-12)  # int (3t^2)^2
    assert cubic @ basis.gram @ cubic == pytest.approx(128 / 7, rel=1e-12)  # int t^6 dt
    assert cubic @ basis.penalty_matrix(3) @ cubic == pytest.approx(36 * 2, rel=1e-10)
    line = _coefs_of(basis, 1.0 - 3.0 * t, t)
    assert abs(line @ basis.penalty @ line) <= 1e-9


def test_design_derivatives_match_polynomial_derivatives() -> None:
    basis = BSplineBasis(8, (0.0, 1.0))
    t = np.linspace(0.0, 1.0, 23)
    c = _coefs_of(basis, 2 * t**3 - t, t)
    np.testing.assert_allclose(basis.design(t, 1) @ c, 6 * t**2 - 1, atol=1e-11)
    np.testing.assert_allclose(basis.design(t, 2) @ c, 12 * t, atol=1e-9)
    assert np.all(basis.design(t, 4) == 0.0)


def test_basis_matrices_are_computed_once() -> None:
    basis = BSplineBasis(15, (0.0, 1.0))
    assert basis.gram is basis.gram
    assert basis.penalty is basis.penalty_matrix(2)
    assert basis == BSplineBasis(15, (0, 1))  # equal bases share smoothers through the cache
    with pytest.raises(ValueError, match="read-only"):
        basis.gram[0, 0] = 1.0


@pytest.mark.parametrize(
    ("kwargs", "field"),
    [
        ({"n_basis": 3, "order": 4}, "n_basis"),
        ({"n_basis": 10, "domain": (1.0, 0.0)}, "domain"),
        ({"n_basis": 10, "domain": (0.0, np.inf)}, "domain"),
        ({"n_basis": 10, "order": 0}, "order"),
        ({"n_basis": 10.5}, "n_basis"),
    ],
)
def test_bad_basis_arguments_raise_input_error(kwargs: dict[str, object], field: str) -> None:
    with pytest.raises(InputError) as info:
        BSplineBasis(**kwargs)  # type: ignore[arg-type]
    assert info.value.field == field


def test_points_outside_the_domain_raise_input_error() -> None:
    basis = BSplineBasis(10, (0.0, 1.0))
    with pytest.raises(InputError, match="outside the domain"):
        basis.design([0.5, 1.2])
    with pytest.raises(InputError, match="derivative order"):
        basis.design([0.5], deriv=-1)


# ---------------------------------------------------------------- smoothing


def test_smoothing_with_tiny_lambda_reproduces_a_spline() -> None:
    basis = BSplineBasis(14, (0.0, 1.0))
    true = _random_curves(3, basis, seed=1)
    t = np.linspace(0.0, 1.0, 60)
    fd = smooth_curves(t, true.evaluate(t), basis, lam=0.0)
    np.testing.assert_allclose(fd.coefs, true.coefs, atol=1e-11)
    assert fd.df == pytest.approx(basis.n_basis, rel=1e-10)


def test_smoothing_with_as_many_samples_as_basis_functions_interpolates() -> None:
    basis = BSplineBasis(11, (0.0, 1.0))
    greville = np.convolve(basis.knots[1:-1], np.ones(3) / 3, mode="valid")  # Schoenberg-Whitney holds
    y = np.cos(5 * greville)
    fd = Smoother(basis, greville).smooth(y, lam=0.0)
    np.testing.assert_allclose(fd.evaluate(greville)[:, 0], y, atol=1e-12)
    assert fd.gcv is not None and np.isinf(fd.gcv[0])  # n - df = 0: GCV undefined


def test_any_lambda_keeps_straight_lines() -> None:
    basis = BSplineBasis(20, (0.0, 3.0))
    t = np.linspace(0.0, 3.0, 50)
    y = 2.0 - 0.7 * t
    smoother = Smoother(basis, t)
    for ratio in (1e-6, 1.0, 1e4):  # lambda relative to the scale where fit and roughness balance
        fd = smoother.smooth(y, ratio * smoother.lambda_scale)
        np.testing.assert_allclose(fd.evaluate(t)[:, 0], y, atol=1e-10)


def test_large_lambda_tends_to_the_least_squares_line() -> None:
    basis = BSplineBasis(20, (0.0, 1.0))
    t = np.linspace(0.0, 1.0, 80)
    y = np.sin(2 * np.pi * t)
    smoother = Smoother(basis, t)
    fd = smoother.smooth(y, 1e8 * smoother.lambda_scale)
    line = np.polyval(np.polyfit(t, y, 1), t)
    np.testing.assert_allclose(fd.evaluate(t)[:, 0], line, atol=1e-5)
    assert fd.df == pytest.approx(2.0, abs=1e-4)


def test_gcv_picks_a_lambda_that_recovers_a_noisy_sine() -> None:
    rng = np.random.default_rng(7)
    basis = BSplineBasis(40, (0.0, 1.0))
    t = np.linspace(0.0, 1.0, 201)
    truth = np.sin(2 * np.pi * t)[:, None] * np.array([1.0, 0.5, 2.0])
    y = truth + rng.normal(scale=0.2, size=truth.shape)
    smoother = Smoother(basis, t)
    chosen = smoother.smooth(y)
    assert chosen.lam is not None and chosen.df is not None
    rms = np.sqrt(np.mean((chosen.evaluate(t) - truth) ** 2))
    assert rms < 0.06  # noise is 0.2; a good smoother removes most of it
    assert 4.0 < chosen.df < 15.0  # a sine needs a few degrees of freedom, not 40
    for factor in (1e-3, 1e3):  # much rougher or much smoother is worse, by GCV and by true error
        other = smoother.smooth(y, chosen.lam * factor)
        assert np.sum(other.gcv) > np.sum(chosen.gcv)  # type: ignore[arg-type]
        assert np.sqrt(np.mean((other.evaluate(t) - truth) ** 2)) > rms


def test_gcv_value_follows_its_definition() -> None:
    rng = np.random.default_rng(3)
    basis = BSplineBasis(12, (0.0, 1.0))
    t = np.sort(rng.uniform(0.0, 1.0, 30))
    y = rng.normal(size=(30, 2))
    fd = smooth_curves(t, y, basis, 1e-3)
    b = basis.design(t)
    hat = b @ np.linalg.solve(b.T @ b + 1e-3 * basis.penalty, b.T)
    df = np.trace(hat)
    sse = np.sum((y - hat @ y) ** 2, axis=0)
    assert fd.df == pytest.approx(df, rel=1e-12)
    np.testing.assert_allclose(fd.gcv, 30 * sse / (30 - df) ** 2, rtol=1e-10)  # type: ignore[arg-type]


def test_bad_smoothing_input_raises_input_error() -> None:
    basis = BSplineBasis(10, (0.0, 1.0))
    t = np.linspace(0.0, 1.0, 20)
    with pytest.raises(InputError, match="shape"):
        smooth_curves(t, np.zeros((19, 2)), basis, 1.0)
    with pytest.raises(InputError, match="finite"):
        smooth_curves(t, np.full(20, np.nan), basis, 1.0)
    with pytest.raises(InputError, match="lambda"):
        smooth_curves(t, np.zeros(20), basis, -1.0)
    with pytest.raises(InputError, match="singular"):
        smooth_curves(t[:5], np.zeros(5), basis, 0.0)


# ---------------------------------------------------------------- FPCA


def _dense_inner(a: FunctionalData, b: FunctionalData) -> np.ndarray:
    """L2 inner products by dense Simpson quadrature, shape (a.n_curves, b.n_curves)."""
    x, w = _dense_quadrature(a.basis)
    inner: np.ndarray = a.evaluate(x).T @ (w[:, None] * b.evaluate(x))
    return inner


def test_harmonics_are_orthonormal_in_l2() -> None:
    fd = _random_curves(30, BSplineBasis(18, (0.0, 2.0)), seed=2)
    fpca = FunctionalPCA(n_components=6).fit(fd)
    h = fpca.harmonic_functions()
    np.testing.assert_allclose(fpca.harmonics_ @ fd.basis.gram @ fpca.harmonics_.T, np.eye(6), atol=1e-12)
    np.testing.assert_allclose(_dense_inner(h, h), np.eye(6), atol=1e-9)


def test_scores_are_inner_products_with_the_harmonics() -> None:
    fd = _random_curves(25, BSplineBasis(15, (0.0, 1.0)), seed=4)
    fpca = FunctionalPCA(n_components=4).fit(fd)
    centred = FunctionalData(fd.basis, fd.coefs - fpca.mean_)
    np.testing.assert_allclose(fpca.scores_, _dense_inner(centred, fpca.harmonic_functions()), atol=1e-9)
    np.testing.assert_allclose(fpca.transform(fd), fpca.scores_, atol=1e-12)
    np.testing.assert_allclose(fpca.scores_.mean(axis=0), 0.0, atol=1e-12)
    np.testing.assert_allclose(np.var(fpca.scores_, axis=0, ddof=1), fpca.eigenvalues_, rtol=1e-12)


def test_reconstruction_with_all_components_is_exact() -> None:
    fd = _random_curves(12, BSplineBasis(20, (0.0, 1.0)), seed=5)
    fpca = FunctionalPCA(n_components=11).fit(fd)  # 12 centred curves span 11 dimensions
    back = fpca.inverse_transform(fpca.scores_)
    np.testing.assert_allclose(back.coefs, fd.coefs, atol=1e-12)
    assert np.sum(fpca.explained_variance_ratio_) == pytest.approx(1.0, rel=1e-12)


def test_reconstruction_error_falls_with_more_components() -> None:
    fd = _random_curves(20, BSplineBasis(16, (0.0, 1.0)), seed=6)
    errors = []
    for k in range(1, 10):
        fpca = FunctionalPCA(n_components=k).fit(fd)
        residual = fd.coefs - fpca.inverse_transform(fpca.scores_).coefs
        errors.append(np.einsum("ij,jk,ik->", residual, fd.basis.gram, residual))
        # the residual's L2 energy is exactly the variance left in the discarded components
        assert errors[-1] / 19 == pytest.approx(fpca.total_variance_ - np.sum(fpca.eigenvalues_), rel=1e-9)
    assert np.all(np.diff(errors) < 0)


def test_sign_convention_makes_the_largest_coefficient_positive() -> None:
    fd = _random_curves(15, BSplineBasis(12, (0.0, 1.0)), seed=8)
    first = FunctionalPCA(n_components=5).fit(fd)
    flipped = FunctionalPCA(n_components=5).fit(FunctionalData(fd.basis, -fd.coefs))
    h = first.harmonics_
    assert np.all(h[np.arange(5), np.argmax(np.abs(h), axis=1)] > 0)
    np.testing.assert_allclose(flipped.harmonics_, h, atol=1e-12)  # same harmonics for negated data
    np.testing.assert_allclose(flipped.scores_, -first.scores_, atol=1e-12)


def test_bad_fpca_input_raises_input_error() -> None:
    fd = _random_curves(5, BSplineBasis(8, (0.0, 1.0)))
    with pytest.raises(InputError, match="n_components"):
        FunctionalPCA(n_components=6).fit(fd)
    with pytest.raises(NotFittedError, match="not fitted"):
        FunctionalPCA(n_components=2).transform(fd)
    fpca = FunctionalPCA(n_components=2).fit(fd)
    with pytest.raises(InputError, match="fitted in"):
        fpca.transform(_random_curves(5, BSplineBasis(9, (0.0, 1.0))))
    with pytest.raises(InputError, match="scores"):
        fpca.inverse_transform(np.zeros((3, 4)))


# ---------------------------------------------------------------- reading curves


def _write(tmp_path: Path, text: str) -> Path:
    path = tmp_path / "curves.csv"
    path.write_text(text)
    return path


def test_curves_csv_reads_times_values_and_names(tmp_path: Path) -> None:
    t, y, names = read_curves_csv(_write(tmp_path, "t,a,b\n0,1,2\n0.5,3,4\n1,5,6\n"))
    np.testing.assert_array_equal(t, [0.0, 0.5, 1.0])
    np.testing.assert_array_equal(y, [[1, 2], [3, 4], [5, 6]])
    assert names == ("a", "b")


@pytest.mark.parametrize(
    ("text", "message", "line"),
    [
        ("", "empty file", None),
        ("t\n0\n1\n", "at least 2 columns", 1),
        ("t,a,b\n0,1,2\n1,3\n", "ragged row", 3),
        ("t,a,b\n0,1,2\n1,3,x\n", "non-numeric cell 'x' in column 3", 3),
        ("t,a\n0,1\n0.5,2\n0.5,3\n", "strictly increase", 4),
        ("t,a\n0,1\n", "at least 2 sample rows", None),
    ],
)
def test_malformed_curves_csv_raises_input_error_naming_the_place(
    tmp_path: Path, text: str, message: str, line: int | None
) -> None:
    path = _write(tmp_path, text)
    with pytest.raises(InputError, match=message) as info:
        read_curves_csv(path)
    assert info.value.source == str(path)
    assert info.value.line == line


def test_fda_report_rejects_conflicting_or_impossible_settings(tmp_path: Path) -> None:
    from fpca.fda_report import fda_report

    path = _write(tmp_path, "t,a,b,c\n" + "".join(f"{x},{x},{x * x},{1 - x}\n" for x in np.linspace(0, 1, 12)))
    with pytest.raises(InputError, match="not both"):
        fda_report(path, (0.0, 1.0), 8, lam=1e-3, gcv=True, components=2)
    with pytest.raises(InputError, match="outside the domain"):
        fda_report(path, (0.0, 0.5), 8, lam=1e-3, components=2)
    with pytest.raises(InputError, match="grid"):
        fda_report(path, (0.0, 1.0), 8, lam=1e-3, components=2, grid=1)
    report = fda_report(path, (0.0, 1.0), 8, lam=1e-3, components=2, grid=7)
    assert len(report["grid"]) == 7 and np.shape(report["harmonics"]) == (2, 7) and np.shape(report["scores"]) == (3, 2)
