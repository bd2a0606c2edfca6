"""Humanlike motion kernels: functional PCA of recorded motion and humanlike trajectory planning.

The package reads as the pipeline it implements:
``io`` (recordings) -> ``preprocess`` (segment, normalise, align, outliers) -> ``functional``
(B-splines, smoothing, FPCA) -> ``motion_kernels`` (principal postures + FPCA per posture) -> ``classify``
-> ``planning``. The names a user needs are importable from here::

    from fpca import KernelSet, MotionKernels, Planner, PlanRequest, Preprocessor, load_bandai, position

Submodules load on first use (``import fpca`` stays fast; the planner's compiled kernel loads with it).
"""

from __future__ import annotations

import importlib
import importlib.metadata
from typing import TYPE_CHECKING, Any

from fpca.errors import DataNotFoundError, FpcaError, InputError, NotFittedError
from fpca.motion import MotionSet, Trial

if TYPE_CHECKING:
    from fpca.datasets.bandai import load_bandai
    from fpca.datasets.west import load_west
    from fpca.kernel_set import KernelSet
    from fpca.motion_kernels import ClassKernels, MotionKernels
    from fpca.planning import Constraint, PlanError, Planner, PlanRequest, PlanResult, acceleration, position, velocity
    from fpca.preprocess import Preprocessor

_LAZY = {
    "load_bandai": "fpca.datasets.bandai",
    "load_west": "fpca.datasets.west",
    "KernelSet": "fpca.kernel_set",
    "ClassKernels": "fpca.motion_kernels",
    "MotionKernels": "fpca.motion_kernels",
    "Preprocessor": "fpca.preprocess",
    **{name: "fpca.planning" for name in ("Constraint", "Planner", "PlanError", "PlanRequest", "PlanResult",
                                          "acceleration", "position", "velocity")},
}

__all__ = [
    "ClassKernels",
    "Constraint",
    "DataNotFoundError",
    "FpcaError",
    "InputError",
    "KernelSet",
    "MotionKernels",
    "MotionSet",
    "NotFittedError",
    "PlanError",
    "PlanRequest",
    "PlanResult",
    "Planner",
    "Preprocessor",
    "Trial",
    "acceleration",
    "load_bandai",
    "load_west",
    "position",
    "velocity",
]
try:
    __version__ = importlib.metadata.version("fpca-kernels")
except importlib.metadata.PackageNotFoundError:  # pragma: no cover - running from a source tree
    __version__ = "0.0.0+source"


def __getattr__(name: str) -> Any:
    module = _LAZY.get(name)
    if module is None:
        raise AttributeError(f"module 'fpca' has no attribute {name!r}")
    value = getattr(importlib.import_module(module), name)
    globals()[name] = value
    return value


def __dir__() -> list[str]:
    return sorted(set(globals()) | set(__all__))
