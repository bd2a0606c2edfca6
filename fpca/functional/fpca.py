"""Functional principal component analysis of curves in a B-spline basis (exact L2 geometry).

With centred coefficients ``Cc`` (n_curves, n_basis) and the exact Gram matrix ``W = L L'`` of the
basis, the covariance operator in L2 becomes the ordinary matrix ``L' Cc' Cc L / (N - 1)``
(Ramsay & Silverman 2005, section 8.4.2). Its eigenvectors ``v_k`` give the harmonics'
coefficients ``L'^-1 v_k``, which are L2-orthonormal; the scores are ``Cc L v_k``. This is the same
computation as scikit-fda's ``FPCA`` on an ``FDataBasis`` (eigenvalues divided by N - 1, variance ratios
of the total variance), done with the Gram matrix and its Cholesky factor cached on the basis.

Sign convention: each harmonic is flipped so that its coefficient of largest absolute value is
positive (the first such coefficient on ties), so results are the same from run to run.
"""

from __future__ import annotations

from collections.abc import Mapping
from types import MappingProxyType
from typing import Any

import numpy as np
import scipy.linalg
from numpy.typing import ArrayLike
from sklearn.base import BaseEstimator, TransformerMixin

from fpca.arrays import FloatArray
from fpca.errors import InputError, NotFittedError
from fpca.functional.bspline import BSplineBasis
from fpca.functional.data import FunctionalData
from fpca.functional.smoothing import smoother_for
from fpca.params import Interval, validate_params


class FunctionalPCA(TransformerMixin, BaseEstimator):  # type: ignore[misc]  # scikit-learn is untyped: Any bases
    """Functional PCA estimator (scikit-learn's contract: a keyword-only parameter, validated in ``fit``).

    Parameters
    ----------
    n_components : int
        Number of harmonics to keep, at most ``min(n_curves, n_basis)``.

    Attributes (set by ``fit``)
    ---------------------------
    basis_ : BSplineBasis
    mean_ : array, shape (n_basis,)
        Coefficients of the mean curve.
    harmonics_ : array, shape (n_components, n_basis)
        Coefficients of the harmonics (eigenfunctions), L2-orthonormal: ``H W H' = I``.
    eigenvalues_ : array, shape (n_components,)
        Variance along each harmonic (divided by N - 1), in curve units squared times argument units.
    explained_variance_ratio_ : array, shape (n_components,)
        Eigenvalues over the total variance (all components, not just the kept ones).
    total_variance_ : float
        Sum of all eigenvalues.
    scores_ : array, shape (n_curves, n_components)
        ``<x_i - mean, xi_k>_L2`` of the training curves.
    """

    _parameter_constraints: Mapping[str, Any] = MappingProxyType({"n_components": Interval(int, 1, None)})

    def __init__(self, *, n_components: int = 3) -> None:
        self.n_components = n_components

    def fit(self, fd: FunctionalData, y: object = None) -> FunctionalPCA:
        """Learn mean, harmonics, eigenvalues and scores from curves ``fd``."""
        validate_params(self._parameter_constraints, self.get_params(), type(self).__name__)
        coefs = _check_fd(fd).coefs
        n_curves, n_basis = coefs.shape
        k = self._check_n_components(n_curves, n_basis)
        mean = coefs.mean(axis=0)
        chol = fd.basis.gram_cholesky
        whitened = (coefs - mean) @ chol
        u, s, vt = np.linalg.svd(whitened, full_matrices=False)
        harmonics = scipy.linalg.solve_triangular(chol.T, vt[:k].T, lower=False).T
        signs = _sign_convention(harmonics)
        eigenvalues = s**2 / (n_curves - 1)
        self.basis_ = fd.basis
        self.mean_ = mean
        self.harmonics_ = harmonics * signs[:, None]
        self.total_variance_ = float(np.sum(whitened * whitened) / (n_curves - 1))
        self.eigenvalues_ = eigenvalues[:k].copy()
        self.explained_variance_ratio_ = self.eigenvalues_ / self.total_variance_
        self.scores_ = u[:, :k] * (s[:k] * signs)
        return self

    def fit_transform(self, fd: FunctionalData, y: object = None, **_: object) -> FloatArray:
        """``fit(fd)`` and return ``scores_``, shape (n_curves, n_components)."""
        scores: FloatArray = self.fit(fd).scores_
        return scores

    def transform(self, fd: FunctionalData) -> FloatArray:
        """Scores ``<x_i - mean, xi_k>_L2`` of curves in the fitted basis, shape (n_curves, n_components)."""
        self._check_fitted()
        fd = _check_fd(fd)
        if fd.basis != self.basis_:
            raise InputError(f"curves are in {fd.basis}, but the FPCA was fitted in {self.basis_}")
        scores: FloatArray = (fd.coefs - self.mean_) @ self.basis_.gram @ self.harmonics_.T
        return scores

    def inverse_transform(self, scores: ArrayLike) -> FunctionalData:
        """Curves ``mean + sum_k scores[:, k] xi_k`` from scores, shape (n_curves, n_components)."""
        self._check_fitted()
        values = np.asarray(scores, dtype=np.float64)
        if values.ndim == 1:
            values = values[None, :]
        k = self.harmonics_.shape[0]
        if values.ndim != 2 or values.shape[1] != k:
            raise InputError(f"scores must have shape (n_curves, {k}), got {np.shape(scores)}", field="scores")
        return FunctionalData(self.basis_, self.mean_ + values @ self.harmonics_)

    def mean_function(self) -> FunctionalData:
        """The mean curve as a one-curve ``FunctionalData``."""
        self._check_fitted()
        return FunctionalData(self.basis_, self.mean_)

    def harmonic_functions(self) -> FunctionalData:
        """The harmonics as a ``FunctionalData`` of ``n_components`` curves."""
        self._check_fitted()
        return FunctionalData(self.basis_, self.harmonics_)

    def _check_n_components(self, n_curves: int, n_basis: int) -> int:
        k = self.n_components
        if n_curves < 2:
            raise InputError(f"FPCA needs at least 2 curves, got {n_curves}")
        if k > min(n_curves, n_basis):
            raise InputError(
                f"n_components ({k}) must not exceed the number of curves ({n_curves}) "
                f"or of basis functions ({n_basis})",
                field="n_components",
            )
        return int(k)

    def _check_fitted(self) -> None:
        if not hasattr(self, "harmonics_"):
            raise NotFittedError("this FunctionalPCA is not fitted yet: call fit first")


def fit_fpca_from_samples(
    t: ArrayLike,
    Y: ArrayLike,
    basis: BSplineBasis,
    lam: float | None,
    n_components: int,
) -> tuple[FunctionalPCA, FunctionalData]:
    """Smooth sampled curves onto ``basis`` and fit an FPCA: the hot path.

    The design, penalty, Gram and Cholesky matrices and the smoothing map at ``lam`` are cached per
    basis and per (basis, t), so a repeated call costs a few small matrix products and one SVD
    (~0.1-0.3 ms for 20-75 curves of 20-150 samples). These matrices are small: run with one BLAS
    thread (``OPENBLAS_NUM_THREADS=1`` or ``threadpoolctl.threadpool_limits(1)``); with several
    threads on a busy 2-core machine each call was measured at ~8 ms instead.

    Parameters
    ----------
    t : array, shape (n_samples,)
        Sample times inside ``basis.domain``.
    Y : array, shape (n_samples, n_curves)
    basis : BSplineBasis
    lam : float >= 0 or None
        Smoothing parameter; None chooses it by GCV.
    n_components : int

    Returns
    -------
    (FunctionalPCA, FunctionalData)
        The fitted estimator and the smoothed curves.
    """
    fd = smoother_for(basis, t).smooth(Y, lam)
    return FunctionalPCA(n_components=n_components).fit(fd), fd


def _sign_convention(harmonics: FloatArray) -> FloatArray:
    """+1 or -1 per row so that each row's largest-|value| entry becomes positive, shape (n_rows,)."""
    peak = np.argmax(np.abs(harmonics), axis=1)
    signs: FloatArray = np.sign(harmonics[np.arange(harmonics.shape[0]), peak])
    signs[signs == 0] = 1.0
    return signs


def _check_fd(fd: FunctionalData) -> FunctionalData:
    if not isinstance(fd, FunctionalData):
        raise InputError(f"expected FunctionalData, got {type(fd).__name__}")
    return fd
