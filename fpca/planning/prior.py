"""The Gaussian prior over a class's scores that the planner's ``map`` objective uses."""

from __future__ import annotations

import numpy as np
import scipy.linalg
from numpy.typing import NDArray

from fpca.errors import InputError
from fpca.motion_kernels import ClassKernels

FloatArray = NDArray[np.float64]


def score_covariance(scores: FloatArray, shrinkage: float = 0.1) -> FloatArray:
    """Covariance of flattened scores (n_trials, K, L) -> (K*L, K*L), shrunk toward its diagonal.

    ``(1 - shrinkage) * C + shrinkage * diag(C)``, plus a floor of 1e-10 of the largest variance, so that
    it is positive definite even with fewer trials than scores.
    """
    if not 0.0 <= shrinkage <= 1.0:
        raise InputError(f"shrinkage must be in [0, 1], got {shrinkage}", field="shrinkage")
    flat = scores.reshape(scores.shape[0], -1)
    cov = np.cov(flat, rowvar=False, ddof=1) if flat.shape[0] > 1 else np.zeros((flat.shape[1],) * 2)
    cov = np.atleast_2d(cov)
    diag = np.diag(np.diag(cov))
    out = (1.0 - shrinkage) * cov + shrinkage * diag
    out[np.diag_indices_from(out)] += 1e-10 * max(float(np.max(np.diag(cov))), 1e-300)
    return np.asarray(out)


def score_prior(kernels: ClassKernels, shrinkage: float = 0.1, local_variance: float = 0.1) -> FloatArray:
    """Prior covariance of a class's flattened scores, shape (K*L, K*L).

    ``score_covariance(scores, shrinkage) + local_variance * s * C_local``, where ``C_local`` is the score
    covariance that independent, identically distributed B-spline coefficients would give
    (``H_k G G H_k'`` per posture, G the Gram matrix, H_k the harmonics) and ``s`` scales it to the same
    mean variance as the empirical part. The empirical covariance of a few dozen trials says the class
    never deviates locally from its modes, so meeting a velocity constraint at the start would bend the
    whole motion; the local term lets a constraint be met by a local change, as a Gaussian process prior
    would (measured on held-out Bandai raises: median SSE 0.05-0.09 of quintic's, against 0.07-0.23
    without it).
    """
    if local_variance < 0:
        raise InputError(f"local_variance must be >= 0, got {local_variance}", field="local_variance")
    base = score_covariance(kernels.scores, shrinkage)
    if local_variance == 0:
        return base
    gram = kernels.basis.gram
    local = scipy.linalg.block_diag(*[pk.harmonics @ gram @ gram @ pk.harmonics.T for pk in kernels.posture_kernels])
    local *= np.mean(np.diag(base)) / max(float(np.mean(np.diag(local))), 1e-300)
    return np.asarray(base + local_variance * local)
