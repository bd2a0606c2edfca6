"""B-spline bases with uniform knots, and their exact Gram and roughness-penalty matrices.

The knot convention is the one of R's ``fda::create.bspline.basis`` and scikit-fda's
``BSplineBasis(domain_range=, n_basis=, order=)``: ``n_basis - order + 2`` equally spaced break points
over the domain (ends included), each end repeated ``order - 1`` more times. Coefficients therefore
mean the same thing here as there, and results can be compared number for number.
"""

from __future__ import annotations

from dataclasses import dataclass, field
from functools import cached_property

import numpy as np
from numpy.typing import ArrayLike
from scipy.interpolate import BSpline

from fpca.arrays import FloatArray
from fpca.errors import InputError


@dataclass(frozen=True)
class BSplineBasis:
    """A B-spline basis of ``n_basis`` functions of a given order on uniform knots over ``domain``.

    Parameters
    ----------
    n_basis : int
        Number of basis functions, at least ``order``.
    domain : tuple of float (a, b), a < b
        Interval the functions live on, in the units of the curves' argument (e.g. s).
    order : int
        Polynomial order (degree + 1); 4 is cubic.

    The design, Gram and penalty matrices are computed once per basis object and then reused:
    keep one basis and pass it around rather than building equal ones.
    """

    n_basis: int
    domain: tuple[float, float] = (0.0, 1.0)
    order: int = 4
    _penalties: dict[int, FloatArray] = field(default_factory=dict, init=False, repr=False, compare=False, hash=False)

    def __post_init__(self) -> None:
        if isinstance(self.order, bool) or not isinstance(self.order, int | np.integer) or self.order < 1:
            raise InputError(f"order must be a positive integer, got {self.order!r}", field="order")
        if isinstance(self.n_basis, bool) or not isinstance(self.n_basis, int | np.integer):
            raise InputError(f"n_basis must be an integer, got {self.n_basis!r}", field="n_basis")
        if self.n_basis < self.order:
            raise InputError(f"n_basis ({self.n_basis}) must be at least the order ({self.order})", field="n_basis")
        try:
            a, b = (float(v) for v in self.domain)
        except (TypeError, ValueError) as exc:
            raise InputError(f"domain must be two numbers (a, b), got {self.domain!r}", field="domain") from exc
        if not (np.isfinite(a) and np.isfinite(b) and a < b):
            raise InputError(f"domain must be finite with a < b, got {self.domain!r}", field="domain")
        object.__setattr__(self, "domain", (a, b))
        object.__setattr__(self, "n_basis", int(self.n_basis))
        object.__setattr__(self, "order", int(self.order))

    @property
    def degree(self) -> int:
        """Polynomial degree of the pieces (``order - 1``)."""
        return self.order - 1

    @cached_property
    def breaks(self) -> FloatArray:
        """Distinct knots, shape ``(n_basis - order + 2,)``, ends included."""
        out = np.linspace(self.domain[0], self.domain[1], self.n_basis - self.order + 2)
        out.setflags(write=False)
        return out

    @cached_property
    def knots(self) -> FloatArray:
        """Full knot vector with repeated ends, shape ``(n_basis + order,)``."""
        d = self.degree
        out = np.concatenate([np.repeat(self.breaks[0], d), self.breaks, np.repeat(self.breaks[-1], d)])
        out.setflags(write=False)
        return out

    @cached_property
    def _spline(self) -> BSpline:
        return BSpline(self.knots, np.eye(self.n_basis), self.degree, extrapolate=False)

    def design(self, t: ArrayLike, deriv: int = 0) -> FloatArray:
        """Basis functions (or their ``deriv``-th derivatives) evaluated at ``t``.

        Parameters
        ----------
        t : array, shape (n_points,)
            Points inside ``domain`` (ends included).
        deriv : int
            Derivative order, 0 for the functions themselves.

        Returns
        -------
        array, shape (n_points, n_basis)
            Entry ``[j, i]`` is ``B_i^(deriv)(t_j)``, in units of 1 / argument-unit**deriv.
        """
        x = self._check_points(t)
        deriv = _check_deriv(deriv)
        if deriv == 0:
            return np.asarray(BSpline.design_matrix(x, self.knots, self.degree).toarray(), dtype=np.float64)
        if deriv > self.degree:
            return np.zeros((x.size, self.n_basis))
        return np.asarray(self._spline(x, nu=deriv), dtype=np.float64)

    def _check_points(self, t: ArrayLike) -> FloatArray:
        try:
            x = np.asarray(t, dtype=np.float64)
        except (TypeError, ValueError) as exc:
            raise InputError("evaluation points must be numbers", field="t") from exc
        if x.ndim != 1:
            raise InputError(f"evaluation points must be a 1-D array, got shape {x.shape}", field="t")
        if not np.all(np.isfinite(x)):
            raise InputError("evaluation points must be finite", field="t")
        a, b = self.domain
        if x.size and (x.min() < a or x.max() > b):
            raise InputError(
                f"evaluation points span [{x.min():g}, {x.max():g}], outside the domain [{a:g}, {b:g}]",
                field="t",
            )
        return x

    @cached_property
    def _quadrature(self) -> tuple[FloatArray, FloatArray]:
        # ``order`` Gauss-Legendre nodes per knot interval integrate polynomials up to degree
        # 2 * order - 1 exactly; a product of two pieces has degree at most 2 * order - 2.
        nodes, weights = np.polynomial.legendre.leggauss(self.order)
        left, right = self.breaks[:-1], self.breaks[1:]
        half = (right - left)[:, None] / 2.0
        points = (left[:, None] + half * (nodes[None, :] + 1.0)).ravel()
        return points, (half * weights[None, :]).ravel()

    def penalty_matrix(self, deriv: int = 2) -> FloatArray:
        """Exact matrix of L2 inner products of the ``deriv``-th derivatives of the basis functions.

        Returns
        -------
        array, shape (n_basis, n_basis)
            ``R[i, j] = integral over domain of B_i^(deriv)(t) B_j^(deriv)(t) dt``. Read-only; computed
            once per ``deriv`` and cached on the basis.
        """
        deriv = _check_deriv(deriv)
        cached = self._penalties.get(deriv)
        if cached is None:
            points, weights = self._quadrature
            values = self.design(points, deriv)
            cached = values.T @ (weights[:, None] * values)
            cached = (cached + cached.T) / 2.0
            cached.setflags(write=False)
            self._penalties[deriv] = cached
        return cached

    @property
    def gram(self) -> FloatArray:
        """Exact Gram matrix ``W[i, j] = <B_i, B_j>_L2``, shape (n_basis, n_basis), read-only."""
        return self.penalty_matrix(0)

    @property
    def penalty(self) -> FloatArray:
        """Exact roughness penalty on the second derivative, shape (n_basis, n_basis), read-only."""
        return self.penalty_matrix(2)

    @cached_property
    def gram_cholesky(self) -> FloatArray:
        """Lower Cholesky factor ``L`` of the Gram matrix (``W = L L'``), shape (n_basis, n_basis)."""
        out = np.asarray(np.linalg.cholesky(self.gram), dtype=np.float64)
        out.setflags(write=False)
        return out


def _check_deriv(deriv: int) -> int:
    if isinstance(deriv, bool) or not isinstance(deriv, int | np.integer) or deriv < 0:
        raise InputError(f"derivative order must be a non-negative integer, got {deriv!r}", field="deriv")
    return int(deriv)
