"""Principal postures reproduce the published West & Hogan synergies, and behave as a PCA estimator should."""

from __future__ import annotations

from pathlib import Path

import numpy as np
import pytest

from fpca.datasets.west import WestReference, load_west, load_west_by_subject
from fpca.errors import InputError, NotFittedError
from fpca.postures import PrincipalPostures, format_variance_table, variance_table

VAF_TOLERANCE = 1e-4  # the mission's bar; measured max error is ~1e-15
SEPARATION = 0.05  # relative eigenvalue gap to both neighbours for a direction to be well defined


@pytest.fixture(scope="module")
def reference(west_dir: Path) -> WestReference:
    return load_west_by_subject(west_dir)


@pytest.fixture(scope="module")
def fitted(reference: WestReference) -> list[PrincipalPostures]:
    return [PrincipalPostures(n_postures=23).fit(reference.X[:, :, s]) for s in range(7)]


def test_variance_ratios_reproduce_published_vaf_for_all_subjects(reference, fitted) -> None:
    assert reference.VAF.shape == (23, 7)
    errors = np.array([np.abs(pp.all_variance_ratio_ - reference.VAF[:, s]) for s, pp in enumerate(fitted)])
    assert errors.shape == (7, 23)
    assert errors.max() < VAF_TOLERANCE, f"max |VAF error| {errors.max():.3g}"
    np.testing.assert_allclose(fitted[0].explained_variance_ratio_, reference.VAF[:, 0], atol=VAF_TOLERANCE)


def test_published_first_four_ratios_of_subjects_one_and_two(fitted) -> None:
    np.testing.assert_allclose(fitted[0].all_variance_ratio_[:4], [0.3765, 0.2174, 0.1914, 0.0637], atol=5e-5)
    np.testing.assert_allclose(fitted[1].all_variance_ratio_[:4], [0.4720, 0.2124, 0.1399, 0.0614], atol=5e-5)


def test_postures_match_published_synergies_up_to_sign_where_well_separated(reference, fitted) -> None:
    checked = 0
    for s, pp in enumerate(fitted):
        eig = pp.explained_variance_
        for k in range(23):
            gaps = [abs(eig[k] - eig[j]) / eig[k] for j in (k - 1, k + 1) if 0 <= j < 23]
            if min(gaps) < SEPARATION:
                continue
            cosine = abs(float(pp.postures_[k] @ reference.V[:, k, s]))
            assert cosine > 1 - 1e-8, f"subject {s + 1} posture {k + 1}: |cos| {cosine}"
            checked += 1
    assert checked == 7 * 23  # every gap exceeds 5 % in these data, so every posture is compared


def test_default_keeps_postures_until_over_ninety_percent(reference) -> None:
    for s in range(7):
        pp = PrincipalPostures().fit(reference.X[:, :, s])
        cumulative = np.cumsum(pp.all_variance_ratio_)
        k = pp.n_postures_
        assert cumulative[k - 1] >= 0.9 and (k == 1 or cumulative[k - 2] < 0.9)
        assert pp.postures_.shape == (k, 23) and pp.explained_variance_ratio_.sum() == pytest.approx(
            cumulative[k - 1]
        )


def test_postures_are_orthonormal_with_largest_entry_positive(fitted) -> None:
    for pp in fitted:
        np.testing.assert_allclose(pp.postures_ @ pp.postures_.T, np.eye(23), atol=1e-12)
        largest = pp.postures_[np.arange(23), np.argmax(np.abs(pp.postures_), axis=1)]
        assert (largest > 0).all()


def test_projections_have_the_explained_variance_and_invert_exactly(reference, fitted) -> None:
    X = reference.X[:, :, 2]
    pp = fitted[2]
    Y = pp.transform(X)
    assert Y.shape == (4000, 23)
    np.testing.assert_allclose(Y.var(axis=0, ddof=1), pp.explained_variance_, rtol=1e-10)
    np.testing.assert_allclose(Y.mean(axis=0), 0.0, atol=1e-12)
    np.testing.assert_allclose(pp.inverse_transform(Y), X, atol=1e-12)
    np.testing.assert_allclose(pp.mean_posture_, X.mean(axis=0), atol=1e-15)


def test_fewer_postures_reconstruct_with_the_unexplained_variance(reference) -> None:
    X = reference.X[:, :, 0]
    pp = PrincipalPostures(n_postures=4).fit(X)
    residual = X - pp.inverse_transform(pp.transform(X))
    unexplained = 1.0 - pp.explained_variance_ratio_.sum()
    total = ((X - X.mean(axis=0)) ** 2).sum()
    assert (residual**2).sum() / total == pytest.approx(unexplained, rel=1e-10)


def test_fitting_a_motion_set_equals_fitting_its_stacked_frames(west_dir) -> None:
    motions = load_west(west_dir, subjects=1)
    from_set = PrincipalPostures(n_postures=5).fit(motions)
    from_array = PrincipalPostures(n_postures=5).fit(motions.stacked())
    np.testing.assert_array_equal(from_set.postures_, from_array.postures_)
    assert from_set.dof_names_ == motions.dof_names and from_array.dof_names_ is None


def test_synthetic_covariance_is_recovered() -> None:
    rng = np.random.default_rng(3)
    axes = np.linalg.qr(rng.normal(size=(3, 3)))[0]
    X = (rng.normal(size=(20000, 3)) * [3.0, 1.0, 0.2]) @ axes.T + [1.0, -2.0, 0.5]
    pp = PrincipalPostures(n_postures=3).fit(X)
    np.testing.assert_allclose(pp.explained_variance_, [9.0, 1.0, 0.04], rtol=0.05)
    np.testing.assert_allclose(np.abs(pp.postures_ @ axes), np.eye(3), atol=0.02)


def test_variance_table_rows_are_cumulative_percentages(fitted) -> None:
    rows = variance_table(fitted[0])
    assert [r.posture for r in rows] == list(range(1, 24))
    assert rows[0].variance_ratio == pytest.approx(0.3765, abs=5e-5)
    assert rows[3].cumulative == pytest.approx(0.3765 + 0.2174 + 0.1914 + 0.0637, abs=2e-4)
    assert rows[-1].cumulative == pytest.approx(1.0, abs=1e-12)
    text = format_variance_table(variance_table(fitted[0], n_rows=4))
    assert text.splitlines()[1].split() == ["1", "37.65", "37.65"] and len(text.splitlines()) == 5


def test_bad_input_is_rejected_with_clear_messages() -> None:
    with pytest.raises(InputError, match="2-D"):
        PrincipalPostures().fit(np.zeros(5))
    with pytest.raises(InputError, match="non-finite"):
        PrincipalPostures().fit(np.array([[0.0, 1.0], [np.nan, 2.0], [1.0, 1.0]]))
    with pytest.raises(InputError, match="n_postures must be"):
        PrincipalPostures(n_postures=3).fit(np.random.default_rng(0).normal(size=(10, 2)))
    with pytest.raises(InputError, match="no variance"):
        PrincipalPostures().fit(np.ones((5, 3)))
    with pytest.raises(NotFittedError, match="not fitted"):
        PrincipalPostures().transform(np.zeros((2, 2)))
    pp = PrincipalPostures(n_postures=1).fit(np.random.default_rng(0).normal(size=(10, 2)))
    with pytest.raises(InputError, match="3 DOF"):
        pp.transform(np.zeros((4, 3)))
