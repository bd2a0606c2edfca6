"""Fixtures of the planner's tests: the real 'normal' raises of the Bandai data and their kernels."""

from __future__ import annotations

from pathlib import Path

import numpy as np
import pytest

from fpca.datasets.bandai import load_bandai
from fpca.motion_kernels import ClassKernels, MotionKernels
from fpca.planning.planner import Planner
from fpca.preprocess import length_normalise


@pytest.fixture(scope="module")
def trials(data_root: Path) -> np.ndarray:
    """The 67 real 'normal' raises at 75 frames, (n_trials, 75, 4) rad."""
    ms = load_bandai(data_root, "raise-up-right-hand", styles=("normal",))
    return np.stack([t.data for t in length_normalise(ms, 75)])


@pytest.fixture(scope="module")
def kernels(data_root: Path) -> ClassKernels:
    ms = load_bandai(data_root, "raise-up-right-hand", styles=("normal",))
    return MotionKernels(n_harmonics=20, n_basis=30, n_frames=75).fit(length_normalise(ms, 75)).classes_["normal"]


@pytest.fixture(scope="module")
def planner(kernels: ClassKernels) -> Planner:
    return Planner(kernels)
