"""The score prior of the ``map`` objective against small cases computed by hand."""

from __future__ import annotations

from types import SimpleNamespace

import numpy as np
import pytest

from fpca.errors import InputError
from fpca.planning.prior import score_covariance, score_prior

# Three trials, one posture, two harmonics (flattened: [s_00, s_01]):
#   means (3, 2); deviations (-2, 0), (0, -2), (2, 2); with ddof 1: var 8/2 = 4 and 4, covariance 4/2 = 2.
SCORES = np.array([[[1.0, 2.0]], [[3.0, 0.0]], [[5.0, 4.0]]])
FLOOR = 1e-10 * 4.0  # 1e-10 of the largest variance, on the diagonal


def test_covariance_is_shrunk_toward_its_diagonal() -> None:
    np.testing.assert_allclose(score_covariance(SCORES, 0.0), [[4 + FLOOR, 2], [2, 4 + FLOOR]], rtol=0, atol=1e-15)
    # (1 - 0.1) * 2 = 1.8 off the diagonal; the diagonal stays 4
    np.testing.assert_allclose(score_covariance(SCORES), [[4 + FLOOR, 1.8], [1.8, 4 + FLOOR]], rtol=0, atol=1e-15)
    np.testing.assert_allclose(score_covariance(SCORES, 0.25), [[4 + FLOOR, 1.5], [1.5, 4 + FLOOR]], rtol=0,
                               atol=1e-15)
    np.testing.assert_allclose(score_covariance(SCORES, 1.0), np.diag([4 + FLOOR] * 2), rtol=0, atol=1e-15)


def test_the_floor_makes_a_rank_deficient_covariance_positive_definite() -> None:
    same = np.array([[[1.0, 2.0]], [[3.0, 4.0]]])  # two trials: rank 1 (variances 2 and 2, covariance 2)
    cov = score_covariance(same, 0.0)
    np.testing.assert_allclose(cov, [[2 + 2e-10, 2], [2, 2 + 2e-10]], rtol=0, atol=1e-15)
    assert np.all(np.linalg.eigvalsh(cov) > 0)
    one = score_covariance(SCORES[:1], 0.1)  # a single trial: no spread at all, only the floor
    assert one.shape == (2, 2) and np.all(np.diag(one) > 0) and one[0, 1] == 0.0


@pytest.mark.parametrize("shrinkage", [-0.1, 1.5])
def test_shrinkage_outside_0_1_is_an_input_error(shrinkage: float) -> None:
    with pytest.raises(InputError, match=r"shrinkage must be in \[0, 1\]"):
        score_covariance(SCORES, shrinkage)


def _kernels() -> SimpleNamespace:
    """Two postures, one harmonic each, two basis functions, Gram [[2, 1], [1, 2]].

    Scores (flattened [posture 0, posture 1]) as SCORES: empirical covariance shrunk [[4, 1.8], [1.8, 4]].
    G G = [[5, 4], [4, 5]]; posture 0's harmonic (1, 0) gives 5, posture 1's (0, 2) gives 4 * 5 = 20, and the
    local term is block diagonal (no coupling between postures): diag(5, 20), mean 12.5, scaled to the
    empirical mean variance 4: diag(1.6, 6.4).
    """
    return SimpleNamespace(scores=SCORES.reshape(3, 2, 1), basis=SimpleNamespace(gram=np.array([[2.0, 1.0],
                                                                                                [1.0, 2.0]])),
                           posture_kernels=(SimpleNamespace(harmonics=np.array([[1.0, 0.0]])),
                                            SimpleNamespace(harmonics=np.array([[0.0, 2.0]]))))


def test_prior_adds_scaled_local_variance_per_posture() -> None:
    prior = score_prior(_kernels())  # type: ignore[arg-type]
    np.testing.assert_allclose(prior, [[4 + FLOOR + 0.16, 1.8], [1.8, 4 + FLOOR + 0.64]], rtol=0, atol=1e-9)
    half = score_prior(_kernels(), shrinkage=0.5, local_variance=1.0)  # type: ignore[arg-type]
    np.testing.assert_allclose(half, [[4 + FLOOR + 1.6, 1.0], [1.0, 4 + FLOOR + 6.4]], rtol=0, atol=1e-9)


def test_prior_without_local_variance_is_the_shrunk_covariance() -> None:
    prior = score_prior(_kernels(), shrinkage=0.1, local_variance=0.0)  # type: ignore[arg-type]
    np.testing.assert_allclose(prior, [[4 + FLOOR, 1.8], [1.8, 4 + FLOOR]], rtol=0, atol=1e-15)
    with pytest.raises(InputError, match="local_variance must be >= 0"):
        score_prior(_kernels(), local_variance=-1.0)  # type: ignore[arg-type]
