"""Functional data: curves represented by their coefficients in a B-spline basis (the representation every
step after smoothing works on; cf. scikit-fda's ``FDataBasis``)."""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np
from numpy.typing import ArrayLike

from fpca.arrays import FloatArray
from fpca.errors import InputError
from fpca.functional.bspline import BSplineBasis


@dataclass(frozen=True, eq=False)
class FunctionalData:
    """Curves represented in a B-spline basis.

    Attributes
    ----------
    basis : BSplineBasis
    coefs : array, shape (n_curves, n_basis)
        Basis coefficients, one row per curve, in the curves' units. Read-only.
    lam : float or None
        Smoothing parameter used (None when the curves did not come from smoothing).
    df : float or None
        Equivalent degrees of freedom of the smoother (trace of the hat matrix).
    gcv : array, shape (n_curves,), or None
        Generalised cross-validation criterion of each curve, ``n * SSE_i / (n - df)^2``.
    """

    basis: BSplineBasis
    coefs: FloatArray
    lam: float | None = None
    df: float | None = None
    gcv: FloatArray | None = None

    def __post_init__(self) -> None:
        coefs = np.array(self.coefs, dtype=np.float64)
        if coefs.ndim == 1:
            coefs = coefs[None, :]
        if coefs.ndim != 2 or coefs.shape[1] != self.basis.n_basis:
            raise InputError(
                f"coefs must have shape (n_curves, {self.basis.n_basis}), got {np.shape(self.coefs)}",
                field="coefs",
            )
        coefs.setflags(write=False)
        object.__setattr__(self, "coefs", coefs)
        if self.gcv is not None:
            gcv = np.array(self.gcv, dtype=np.float64)
            gcv.setflags(write=False)
            object.__setattr__(self, "gcv", gcv)

    @property
    def n_curves(self) -> int:
        """Number of curves."""
        return int(self.coefs.shape[0])

    def __len__(self) -> int:
        return self.n_curves

    def evaluate(self, t: ArrayLike, deriv: int = 0) -> FloatArray:
        """Curve values (or ``deriv``-th derivatives) at ``t``.

        Parameters
        ----------
        t : array, shape (n_points,)
            Points in the basis domain.
        deriv : int
            Derivative order.

        Returns
        -------
        array, shape (n_points, n_curves)
        """
        return self.basis.design(t, deriv) @ self.coefs.T

    def mean(self) -> FunctionalData:
        """The pointwise mean curve, as a one-curve ``FunctionalData``."""
        return FunctionalData(self.basis, self.coefs.mean(axis=0, keepdims=True))

    def inner_products(self, other: FunctionalData) -> FloatArray:
        """Exact L2 inner products ``<x_i, y_j>``, shape (n_curves, other.n_curves)."""
        if other.basis != self.basis:
            raise InputError(f"inner products need the same basis, got {self.basis} and {other.basis}")
        return self.coefs @ self.basis.gram @ other.coefs.T
