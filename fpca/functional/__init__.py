"""Functional data: B-spline bases, penalised smoothing (GCV) and functional PCA."""

from fpca.functional.bspline import BSplineBasis
from fpca.functional.data import FunctionalData
from fpca.functional.fpca import FunctionalPCA, fit_fpca_from_samples
from fpca.functional.smoothing import Smoother, smooth_curves, smoother_for

__all__ = [
    "BSplineBasis",
    "FunctionalData",
    "FunctionalPCA",
    "Smoother",
    "fit_fpca_from_samples",
    "smooth_curves",
    "smoother_for",
]
