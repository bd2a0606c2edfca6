"""The phase model's edges, on synthetic landmark times (no data needed): the smallest class it accepts, the
via landmark's range, and where given and spread times are clipped (inside (0, 1), never past 1)."""

from __future__ import annotations

import numpy as np
import pytest

from fpca.errors import InputError
from fpca.registration.phase import PhaseModel, _spread
from fpca.registration.warp import MIN_GAP

NAMES = ("rise", "peak", "fall")


def times(n_trials: int, seed: int = 0) -> np.ndarray:
    """Landmark times of ``n_trials`` made-up trials around rise 0.2, peak 0.4, fall 0.7, shape (n, 3)."""
    rng = np.random.default_rng(seed)
    return np.asarray(np.array([0.2, 0.4, 0.7]) + rng.normal(0.0, 0.02, (n_trials, 3)), dtype=np.float64)


def test_two_trials_make_a_phase_model_and_one_does_not() -> None:
    model = PhaseModel(NAMES, (0, 2), 1, times(2))  # the documented minimum: n_trials >= 2
    np.testing.assert_allclose(model.mean, times(2).mean(axis=0))
    with pytest.raises(InputError, match="n_trials >= 2"):
        PhaseModel(NAMES, (0, 2), 1, times(1))


@pytest.mark.parametrize("via", [-1, 3])
def test_a_via_landmark_outside_the_landmarks_is_refused(via: int) -> None:
    with pytest.raises(InputError, match="bad landmarks"):
        PhaseModel(NAMES, (0, 2), via, times(8))


def test_a_given_time_at_or_past_the_end_is_clipped_inside() -> None:
    model = PhaseModel(NAMES, (0, 2), 1, times(8))
    t = model.conditional_times({1: 1.0})
    assert t[1] == 1.0 - MIN_GAP  # MIN_GAP from the end, not past it
    t = model.conditional_times({1: 0.0})
    assert t[1] == MIN_GAP


def test_spread_times_stay_inside_their_gap_from_the_end() -> None:
    gap = 2 * MIN_GAP
    out = _spread(np.array([0.999, 0.9995]))
    # clipped to 1 - gap * n = 0.996, then each at least gap after the one before: 0.996, 0.998 (< 1)
    np.testing.assert_allclose(out, [1.0 - 2 * gap, 1.0 - gap], rtol=0, atol=1e-15)
