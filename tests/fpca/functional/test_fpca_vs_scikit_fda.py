"""Reference test: our B-splines, smoothing and FPCA agree with scikit-fda on R fda's reference data.

scikit-fda agrees with R's fda to machine precision, so agreement here means the analysis is right.
Same basis (uniform cubic B-splines), same penalty (2nd derivative) and lambda, same K, on
``pinch_N.csv`` and both gait CSVs.

Tolerances (all far above the ~1e-15 seen, far below any real mistake):
- Gram / penalty matrices and smoothed coefficients: 1e-10 of the largest entry.
- Explained-variance ratios and eigenvalues: 1e-10 relative.
- Harmonics: ``1 - |<xi_ours, xi_theirs>_L2| <= 1e-10`` for each *well-separated* component, i.e. one
  whose eigenvalue differs from its neighbours' by more than 1e-3 relative (nearly equal eigenvalues
  leave the eigenfunctions' rotation undetermined). Signs are arbitrary in both libraries.
- Scores: within 1e-9 of the component's score scale (max |score|) after aligning signs.
"""

from __future__ import annotations

from dataclasses import dataclass
from pathlib import Path

import numpy as np
import pytest
import skfda
from numpy.typing import NDArray
from skfda.misc.operators import LinearDifferentialOperator, gram_matrix
from skfda.misc.regularization import L2Regularization
from skfda.preprocessing.dim_reduction import FPCA
from skfda.preprocessing.smoothing import BasisSmoother
from skfda.representation.basis import BSplineBasis as SkBSplineBasis

from fpca.arrays import FloatArray
from fpca.fda_report import fda_report
from fpca.functional import BSplineBasis, FunctionalData, FunctionalPCA, smooth_curves
from fpca.io.curves_csv import read_curves_csv

N_COMPONENTS = 4
MATRIX_TOL = 1e-10
RATIO_TOL = 1e-10
HARMONIC_TOL = 1e-10
SCORE_TOL = 1e-9
SEPARATION = 1e-3


@dataclass(frozen=True)
class Case:
    """A reference set with a basis and lambda sensible for it (lambda near its GCV optimum)."""

    csv: str
    domain: tuple[float, float]
    n_basis: int
    lam: float


CASES = [
    Case("pinch_N.csv", (0.0, 0.3), 25, 1e-6),  # 151 samples over 0.3 s
    Case("gait_hip_deg.csv", (0.0, 1.0), 12, 1e-5),  # 20 samples over a (periodic) gait cycle
    Case("gait_knee_deg.csv", (0.0, 1.0), 12, 1e-6),
]


@dataclass(frozen=True)
class Reference:
    """Our results and scikit-fda's for one case."""

    case: Case
    t: np.ndarray
    Y: np.ndarray
    basis: BSplineBasis
    sk_basis: SkBSplineBasis
    ours: FunctionalData
    theirs: skfda.FDataBasis
    sk_fpca: FPCA


@pytest.fixture(scope="module", params=CASES, ids=[c.csv for c in CASES])
def reference(request: pytest.FixtureRequest, fda_dir: Path) -> Reference:
    case: Case = request.param
    t, Y, _ = read_curves_csv(fda_dir / case.csv)
    basis = BSplineBasis(case.n_basis, case.domain)
    sk_basis = SkBSplineBasis(domain_range=case.domain, n_basis=case.n_basis, order=4)
    smoother = BasisSmoother(
        sk_basis,
        smoothing_parameter=case.lam,
        regularization=L2Regularization(LinearDifferentialOperator(2)),
        return_basis=True,
    )
    theirs = smoother.fit_transform(skfda.FDataGrid(Y.T, t, domain_range=case.domain))
    sk_fpca = FPCA(n_components=N_COMPONENTS).fit(theirs)
    ours = smooth_curves(t, Y, basis, case.lam)
    return Reference(case, t, Y, basis, sk_basis, ours, theirs, sk_fpca)


def _max_rel(a: np.ndarray, b: np.ndarray) -> float:
    return float(np.max(np.abs(a - b)) / np.max(np.abs(b)))


def test_gram_and_penalty_matrices_agree_with_scikit_fda(reference: Reference) -> None:
    assert _max_rel(reference.basis.gram, reference.sk_basis.gram_matrix()) <= MATRIX_TOL
    sk_penalty = gram_matrix(LinearDifferentialOperator(2), reference.sk_basis)
    assert _max_rel(reference.basis.penalty, sk_penalty) <= MATRIX_TOL
    t = reference.t
    assert _max_rel(reference.basis.design(t), reference.sk_basis(t)[..., 0].T) <= MATRIX_TOL


def test_smoothed_coefficients_agree_with_scikit_fda_basis_smoother(reference: Reference) -> None:
    assert _max_rel(reference.ours.coefs, reference.theirs.coefficients) <= MATRIX_TOL


def test_smoother_degrees_of_freedom_and_gcv_agree_with_scikit_fda_hat_matrix(reference: Reference) -> None:
    case, t, Y = reference.case, reference.t, reference.Y
    smoother = BasisSmoother(
        reference.sk_basis,
        smoothing_parameter=case.lam,
        regularization=L2Regularization(LinearDifferentialOperator(2)),
    ).fit(skfda.FDataGrid(Y.T, t, domain_range=case.domain))
    hat = smoother.hat_matrix()
    n = t.size
    df = float(np.trace(hat))
    sse = np.sum((Y - hat @ Y) ** 2, axis=0)
    assert reference.ours.df == pytest.approx(df, rel=RATIO_TOL)
    np.testing.assert_allclose(reference.ours.gcv, n * sse / (n - df) ** 2, rtol=1e-9)  # type: ignore[arg-type]


def _well_separated(eigenvalues: FloatArray, k: int) -> NDArray[np.bool_]:
    """Whether each of the first k eigenvalues differs from its neighbours by > SEPARATION relative."""
    lam = eigenvalues[: k + 1]
    gaps = np.abs(np.diff(lam))
    left = np.concatenate([[np.inf], gaps[: k - 1]])
    right = gaps[:k]
    separated: NDArray[np.bool_] = np.minimum(left, right) / lam[:k] > SEPARATION
    return separated


def _check_fpca_agreement(
    ours: FunctionalPCA, sk_fpca: FPCA, theirs: skfda.FDataBasis, all_eigenvalues: np.ndarray
) -> None:
    np.testing.assert_allclose(ours.explained_variance_ratio_, sk_fpca.explained_variance_ratio_, rtol=RATIO_TOL)
    np.testing.assert_allclose(ours.eigenvalues_, sk_fpca.explained_variance_, rtol=RATIO_TOL)
    separated = _well_separated(all_eigenvalues, N_COMPONENTS)
    assert separated.all()  # on these data every kept component is well separated: all are checked
    inner = ours.harmonics_ @ ours.basis_.gram @ sk_fpca.components_.coefficients.T
    alignment = np.diag(inner)
    assert np.all(1.0 - np.abs(alignment[separated]) <= HARMONIC_TOL), alignment
    signs = np.sign(alignment)
    sk_scores = sk_fpca.transform(theirs) * signs
    scale = np.max(np.abs(sk_scores), axis=0)
    assert np.all(np.max(np.abs(ours.scores_ - sk_scores), axis=0) <= SCORE_TOL * scale)
    np.testing.assert_allclose(ours.mean_, sk_fpca.mean_.coefficients[0], atol=MATRIX_TOL * np.max(np.abs(ours.mean_)))


def test_fpca_of_the_same_coefficients_agrees_with_scikit_fda(reference: Reference) -> None:
    same = FunctionalData(reference.basis, reference.theirs.coefficients)
    ours = FunctionalPCA(n_components=N_COMPONENTS).fit(same)
    all_eigenvalues = FunctionalPCA(n_components=min(same.n_curves, reference.basis.n_basis)).fit(same).eigenvalues_
    _check_fpca_agreement(ours, reference.sk_fpca, reference.theirs, all_eigenvalues)


def test_fpca_of_our_smoothing_agrees_with_scikit_fda(reference: Reference) -> None:
    ours = FunctionalPCA(n_components=N_COMPONENTS).fit(reference.ours)
    n_all = min(reference.ours.n_curves, reference.basis.n_basis)
    all_eigenvalues = FunctionalPCA(n_components=n_all).fit(reference.ours)
    _check_fpca_agreement(ours, reference.sk_fpca, reference.theirs, all_eigenvalues.eigenvalues_)


def test_fda_report_agrees_with_scikit_fda(reference: Reference, fda_dir: Path) -> None:
    case = reference.case
    report = fda_report(fda_dir / case.csv, case.domain, case.n_basis, lam=case.lam, components=N_COMPONENTS, grid=51)
    grid = np.asarray(report["grid"])
    assert grid.shape == (51,) and grid[0] == case.domain[0] and grid[-1] == case.domain[1]
    np.testing.assert_allclose(
        report["explained_variance_ratio"], reference.sk_fpca.explained_variance_ratio_, rtol=RATIO_TOL
    )
    sk_mean = reference.sk_fpca.mean_(grid)[0, :, 0]
    np.testing.assert_allclose(report["mean"], sk_mean, atol=MATRIX_TOL * np.max(np.abs(sk_mean)))
    sk_harmonics = reference.sk_fpca.components_(grid)[..., 0]
    harmonics = np.asarray(report["harmonics"])
    assert harmonics.shape == (N_COMPONENTS, 51)
    signs = np.sign(np.sum(harmonics * sk_harmonics, axis=1))
    np.testing.assert_allclose(harmonics, sk_harmonics * signs[:, None], atol=MATRIX_TOL * np.max(np.abs(sk_harmonics)))
    scores = np.asarray(report["scores"])
    assert scores.shape == (reference.Y.shape[1], N_COMPONENTS)
    sk_scores = reference.sk_fpca.transform(reference.theirs) * signs
    assert np.all(np.abs(scores - sk_scores) <= SCORE_TOL * np.max(np.abs(sk_scores), axis=0))
    assert report["lam"] == case.lam and report["n_basis"] == case.n_basis and report["order"] == 4


def test_gcv_lambda_fpca_agrees_with_scikit_fda_at_that_lambda(reference: Reference, fda_dir: Path) -> None:
    case = reference.case
    report = fda_report(fda_dir / case.csv, case.domain, case.n_basis, gcv=True, components=N_COMPONENTS)
    assert report["lam_by_gcv"] and 0.0 < report["lam"] < 1.0
    smoother = BasisSmoother(
        reference.sk_basis,
        smoothing_parameter=report["lam"],
        regularization=L2Regularization(LinearDifferentialOperator(2)),
        return_basis=True,
    )
    theirs = smoother.fit_transform(skfda.FDataGrid(reference.Y.T, reference.t, domain_range=case.domain))
    sk_fpca = FPCA(n_components=N_COMPONENTS).fit(theirs)
    np.testing.assert_allclose(report["explained_variance_ratio"], sk_fpca.explained_variance_ratio_, rtol=RATIO_TOL)
    np.testing.assert_allclose(report["eigenvalues"], sk_fpca.explained_variance_, rtol=RATIO_TOL)


@pytest.mark.parametrize(
    ("csv", "shape", "first", "last"),
    [
        ("pinch_N.csv", (151, 20), 0.0, 0.3),
        ("gait_hip_deg.csv", (20, 39), 0.025, 0.975),
        ("gait_knee_deg.csv", (20, 39), 0.025, 0.975),
    ],
)
def test_curves_csv_reads_the_reference_sets(
    fda_dir: Path, csv: str, shape: tuple[int, int], first: float, last: float
) -> None:
    t, Y, names = read_curves_csv(fda_dir / csv)
    assert Y.shape == shape and t.shape == (shape[0],) and len(names) == shape[1]
    assert t[0] == pytest.approx(first) and t[-1] == pytest.approx(last)
    assert np.all(np.diff(t) > 0)
