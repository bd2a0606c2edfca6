"""Penalised least-squares smoothing of sampled curves onto a B-spline basis, with GCV for lambda.

For curves ``Y`` sampled at times ``t`` and the design matrix ``B = basis.design(t)`` the coefficients
minimise ``||Y - B C'||^2 + lam * trace(C R C')`` with ``R`` the exact Gram matrix of second
derivatives (Ramsay & Silverman 2005, eq. 5.8): ``C' = (B'B + lam R)^-1 B'Y``. The smoothing
parameter is given or chosen by generalised cross-validation as in R's ``fda::smooth.basis``:
``GCV(lam) = n * SSE / (n - df)^2`` with ``df`` the trace of the hat matrix ``B (B'B + lam R)^-1 B'``.

Thread safety: a :class:`Smoother` and the shared ones :func:`smoother_for` hands out serve concurrent calls.
Their matrices are read-only; the per-lambda coefficient maps and the shared smoothers sit in locked caches
(built outside the lock, the first value stored wins), so concurrent callers get the same objects and the same
numbers as a serial caller.
"""

from __future__ import annotations

import threading
from collections import OrderedDict

import numpy as np
import scipy.linalg
from numpy.typing import ArrayLike
from scipy.optimize import minimize_scalar

from fpca.arrays import FloatArray
from fpca.cache import LRU, nbytes_of
from fpca.errors import InputError
from fpca.functional.bspline import BSplineBasis
from fpca.functional.data import FunctionalData

# GCV grid, in decades relative to trace(B'B) / trace(R) (which makes the grid independent of the
# time scale and the number of samples): from almost interpolation to almost a straight line.
GCV_DECADES = (-12.0, 6.0)
GCV_GRID_POINTS = 55
_MAX_CACHED_LAMBDAS = 16


class Smoother:
    """Penalised least-squares smoother for curves sampled at fixed times, onto one basis.

    The design matrix, ``B'B`` and the penalty are computed once (read-only); the coefficient map
    ``(B'B + lam R)^-1 B'`` is computed once per lambda and kept for the last few lambdas, so
    smoothing new curves at the same times costs one matrix product. Safe to share between threads.

    Parameters
    ----------
    basis : BSplineBasis
    t : array, shape (n_samples,)
        Sample times inside ``basis.domain``.
    penalty_deriv : int
        Derivative whose squared L2 norm is penalised (2: curvature).
    """

    def __init__(self, basis: BSplineBasis, t: ArrayLike, penalty_deriv: int = 2) -> None:
        times = np.array(t, dtype=np.float64)
        if times.ndim != 1 or times.size < 2:
            raise InputError(f"sample times must be a 1-D array of at least 2 points, got shape {times.shape}")
        self.basis = basis
        self.t = times
        self.t.setflags(write=False)
        self.penalty_deriv = penalty_deriv
        self.design = basis.design(times)
        self.design.setflags(write=False)
        self._btb = self.design.T @ self.design
        self._btb.setflags(write=False)
        self._penalty = basis.penalty_matrix(penalty_deriv)
        self._maps: OrderedDict[float, tuple[FloatArray, float]] = OrderedDict()
        self._maps_lock = threading.Lock()

    @property
    def n_samples(self) -> int:
        """Number of sample times."""
        return int(self.t.size)

    @property
    def lambda_scale(self) -> float:
        """``trace(B'B) / trace(R)``: the lambda at which data fit and roughness weigh about equally."""
        return float(np.trace(self._btb) / np.trace(self._penalty))

    def _factor(self, lam: float) -> tuple[FloatArray, bool]:
        try:
            factor: tuple[FloatArray, bool] = scipy.linalg.cho_factor(self._btb + lam * self._penalty, lower=True,
                                                                      check_finite=False)
            return factor
        except np.linalg.LinAlgError as exc:
            raise InputError(
                f"the smoothing system is singular at lambda={lam:g} ({self.n_samples} samples for "
                f"{self.basis.n_basis} basis functions): use more samples, fewer basis functions or lambda > 0"
            ) from exc

    def coef_map(self, lam: float) -> tuple[FloatArray, float]:
        """The map from samples to coefficients at ``lam`` and its degrees of freedom.

        Returns
        -------
        S : array, shape (n_basis, n_samples)
            ``(B'B + lam R)^-1 B'``: coefficients of curves ``Y`` are ``(S @ Y).T``. Read-only.
        df : float
            ``trace(B S)``, the equivalent degrees of freedom.
        """
        lam = _check_lambda(lam)
        with self._maps_lock:
            hit = self._maps.get(lam)
            if hit is not None:
                self._maps.move_to_end(lam)
                return hit
        factor = self._factor(lam)  # outside the lock: other lambdas need not wait
        s_map = scipy.linalg.cho_solve(factor, self.design.T, check_finite=False)
        s_map.setflags(write=False)
        df = float(np.einsum("ij,ji->", self.design, s_map))
        with self._maps_lock:
            hit = self._maps.setdefault(lam, (s_map, df))  # a concurrent build of the same lambda: first wins
            self._maps.move_to_end(lam)
            if len(self._maps) > _MAX_CACHED_LAMBDAS:
                self._maps.popitem(last=False)
        return hit

    def smooth(self, Y: ArrayLike, lam: float | None = None) -> FunctionalData:
        """Smooth curves sampled at this smoother's times.

        Parameters
        ----------
        Y : array, shape (n_samples, n_curves) or (n_samples,)
            Curve values at ``t``, in the curves' units.
        lam : float >= 0 or None
            Smoothing parameter; None chooses it by GCV (``choose_lambda``).

        Returns
        -------
        FunctionalData with ``n_curves`` curves.
        """
        values = self._check_values(Y)
        if lam is None:
            lam = self.choose_lambda(values)
        s_map, df = self.coef_map(lam)
        coefs = s_map @ values
        residual = values - self.design @ coefs
        gcv = self._gcv(np.einsum("ij,ij->j", residual, residual), df)
        return FunctionalData(self.basis, coefs.T, lam=float(lam), df=df, gcv=gcv)

    def gcv(self, Y: ArrayLike, lam: float) -> FloatArray:
        """GCV criterion of each curve at ``lam``, shape (n_curves,)."""
        gcv = self.smooth(Y, lam).gcv
        assert gcv is not None  # smooth always computes it (only curves made elsewhere may lack it)
        return gcv

    def choose_lambda(self, Y: ArrayLike) -> float:
        """Lambda minimising the curves' summed GCV: a log grid, then a bounded refinement in log10.

        Returns the grid's end value when the minimum lies at an end of ``GCV_DECADES``.
        """
        values = self._check_values(Y)
        rhs = self.design.T @ values
        total_ss = float(np.sum(values * values))
        scale = self.lambda_scale

        def criterion(decade: float) -> float:
            return self._summed_gcv(scale * 10.0**decade, rhs, total_ss)

        grid = np.linspace(*GCV_DECADES, GCV_GRID_POINTS)
        scores = np.array([criterion(d) for d in grid])
        best = int(np.argmin(scores))
        if best in (0, grid.size - 1):
            return float(scale * 10.0 ** grid[best])
        result = minimize_scalar(
            criterion, bounds=(grid[best - 1], grid[best + 1]), method="bounded", options={"xatol": 1e-4}
        )
        decade = float(result.x) if result.fun <= scores[best] else float(grid[best])
        return float(scale * 10.0**decade)

    def _summed_gcv(self, lam: float, rhs: FloatArray, total_ss: float) -> float:
        try:
            factor = self._factor(lam)
        except InputError:
            return float("inf")
        coefs = scipy.linalg.cho_solve(factor, rhs, check_finite=False)
        df = float(np.trace(scipy.linalg.cho_solve(factor, self._btb, check_finite=False)))
        # SSE = y'y - 2 c'B'y + c'B'Bc, summed over curves, without forming the fitted values.
        sse = total_ss - 2.0 * float(np.sum(coefs * rhs)) + float(np.sum(coefs * (self._btb @ coefs)))
        return float(self._gcv(np.array([max(sse, 0.0)]), df)[0])

    def _gcv(self, sse: FloatArray, df: float) -> FloatArray:
        n = self.n_samples
        dof_left = n - df
        if dof_left <= 1e-8 * n:
            return np.full(sse.shape, np.inf)
        return n * sse / dof_left**2

    def _check_values(self, Y: ArrayLike) -> FloatArray:
        try:
            values = np.asarray(Y, dtype=np.float64)
        except (TypeError, ValueError) as exc:
            raise InputError("curve values must be numbers", field="Y") from exc
        if values.ndim == 1:
            values = values[:, None]
        if values.ndim != 2 or values.shape[0] != self.n_samples:
            raise InputError(
                f"curve values must have shape (n_samples={self.n_samples}, n_curves), got {np.shape(Y)}",
                field="Y",
            )
        if not np.all(np.isfinite(values)):
            raise InputError("curve values must be finite (no NaN or inf)", field="Y")
        return values


def _smoother_bytes(smoother: Smoother) -> int:
    """A smoother's bytes as it may grow: its matrices now and up to _MAX_CACHED_LAMBDAS coefficient maps."""
    return nbytes_of(smoother) + _MAX_CACHED_LAMBDAS * smoother.design.nbytes


# counted in the process's cache budget (fpca.cache): a 100,000-frame trial's smoother holds 24 MB a matrix
_smoothers: LRU[Smoother] = LRU(size_of=_smoother_bytes)


def smoother_for(basis: BSplineBasis, t: ArrayLike) -> Smoother:
    """A ``Smoother`` for ``basis`` and times ``t``, shared across calls (and threads) with equal arguments.

    Kept in the process's byte-bounded cache (:mod:`fpca.cache`). Concurrent first calls may both build one;
    the first stored is the one every caller gets.
    """
    times = np.ascontiguousarray(t, dtype=np.float64)
    return _smoothers.get_or((basis, times.tobytes(), times.shape), lambda: Smoother(basis, times))


def smooth_curves(t: ArrayLike, Y: ArrayLike, basis: BSplineBasis, lam: float | None = None) -> FunctionalData:
    """Smooth curves ``Y`` sampled at ``t`` onto ``basis`` (penalty on the 2nd derivative).

    Parameters
    ----------
    t : array, shape (n_samples,)
        Sample times inside ``basis.domain``.
    Y : array, shape (n_samples, n_curves) or (n_samples,)
    basis : BSplineBasis
    lam : float >= 0 or None
        Smoothing parameter; None chooses it by GCV.

    Returns
    -------
    FunctionalData
        The smoothing factorisations are cached per (basis, t), so repeated calls are cheap.
    """
    return smoother_for(basis, t).smooth(Y, lam)


def _check_lambda(lam: float) -> float:
    try:
        value = float(lam)
    except (TypeError, ValueError) as exc:
        raise InputError(f"lambda must be a number, got {lam!r}", field="lam") from exc
    if not np.isfinite(value) or value < 0:
        raise InputError(f"lambda must be finite and >= 0, got {lam!r}", field="lam")
    return value
