"""Landmark registration: monotone warps, landmarks of a progress signal, registered real raises."""

from __future__ import annotations

from pathlib import Path

import numpy as np
import pytest
from scipy.interpolate import PchipInterpolator

from fpca.datasets.bandai import load_bandai
from fpca.errors import InputError
from fpca.motion import MotionSet
from fpca.registration import PhaseModel, Warp, landmark_frames, landmark_times, register_class
from fpca.registration.landmarks import hand_positions
from fpca.registration.warp import monotone_slopes


@pytest.fixture(scope="module")
def normal_raises(data_root: Path) -> MotionSet:
    return load_bandai(data_root, "raise-up-right-hand", styles=("normal",))


def test_monotone_slopes_match_hand_computed_fritsch_carlson_values() -> None:
    # knots (0, 0), (0.5, 0.25), (1, 1): secants 0.5 and 1.5; equal spacing, so the interior derivative is
    # the harmonic mean 2 / (1/0.5 + 1/1.5) = 0.75; the ends take their segment's secant
    d = monotone_slopes(np.array([0.0, 0.5, 1.0]), np.array([0.0, 0.25, 1.0]))
    np.testing.assert_allclose(d, [0.5, 0.75, 1.5], rtol=1e-14)


@pytest.mark.parametrize("seed", range(10))
def test_monotone_slopes_inside_are_scipys_pchip_on_unequal_spacing(seed: int) -> None:
    # scipy's PCHIP (an independent implementation of Fritsch & Butland's weighted harmonic mean) gives the same
    # interior derivatives; on unequal spacing this tells the weights of the left and right interval apart
    # (equal spacing, as in the hand-computed case above, does not)
    rng = np.random.default_rng(seed)
    t = np.concatenate([[0.0], np.sort(rng.uniform(0.02, 0.98, 4)), [1.0]])
    s = np.concatenate([[0.0], np.sort(rng.uniform(0.02, 0.98, 4)), [1.0]])
    expected = PchipInterpolator(t, s).derivative()(t[1:-1])
    np.testing.assert_allclose(monotone_slopes(t, s)[1:-1], expected, rtol=1e-12)


def test_monotone_slope_weights_by_hand_on_unequal_spacing() -> None:
    # knots (0, 0), (0.25, 0.5), (1, 1): h = 0.25, 0.75, secants 2 and 2/3; w1 = 2 h1 + h0 = 1.75 weighs the
    # left secant, w2 = h1 + 2 h0 = 1.25 the right: d = 3 / (1.75 / 2 + 1.25 / (2/3)) = 3 / 2.75
    d = monotone_slopes(np.array([0.0, 0.25, 1.0]), np.array([0.0, 0.5, 1.0]))
    np.testing.assert_allclose(d, [2.0, 3.0 / 2.75, 2.0 / 3.0], rtol=1e-14)


@pytest.mark.parametrize("seed", range(20))
def test_warp_is_monotone_and_meets_its_knots(seed: int) -> None:
    rng = np.random.default_rng(seed)
    n = int(rng.integers(1, 5))
    real = np.sort(rng.uniform(0.02, 0.98, n))
    registered = np.sort(rng.uniform(0.02, 0.98, n))
    if np.any(np.diff(np.concatenate([[0], real, [1]])) < 0.01) or \
            np.any(np.diff(np.concatenate([[0], registered, [1]])) < 0.01):
        real, registered = np.linspace(0, 1, n + 2)[1:-1], np.linspace(0, 1, n + 2)[1:-1] ** 1.5
    warp = Warp(real, registered)
    t = np.linspace(0.0, 1.0, 20001)
    assert np.all(warp(t, 1) > 0)  # strictly increasing: the chain rule never divides time by zero
    assert np.all(np.diff(warp(t)) > 0)
    np.testing.assert_allclose(warp(np.concatenate([[0.0], real, [1.0]])),
                               np.concatenate([[0.0], registered, [1.0]]), atol=1e-15)
    s = np.linspace(0.0, 1.0, 101)
    np.testing.assert_allclose(warp(warp.inverse(s)), s, atol=1e-12)


def test_warp_derivative_is_the_slope_of_the_warp() -> None:
    warp = Warp(np.array([0.2, 0.7]), np.array([0.35, 0.6]))
    t = np.linspace(0.01, 0.99, 97)
    eps = 1e-6
    np.testing.assert_allclose(warp(t, 1), (warp(t + eps) - warp(t - eps)) / (2 * eps), rtol=1e-6, atol=1e-8)
    np.testing.assert_allclose(warp(t, 2), (warp(t + eps, 1) - warp(t - eps, 1)) / (2 * eps), rtol=1e-4, atol=1e-4)


def test_warp_refuses_knots_out_of_order() -> None:
    with pytest.raises(InputError, match="increase strictly"):
        Warp(np.array([0.6, 0.4]), np.array([0.3, 0.5]))


def test_landmarks_of_a_hand_made_signal() -> None:
    # rises 0 -> 10 over frames 0..10, plateau up to frame 30 with its top (10.5) at 20, falls 10 -> 2 over 30..38
    x = np.concatenate([np.arange(11.0), np.full(19, 10.0), [10.0], 10.0 - np.arange(1, 9.0), np.full(5, 2.0)])
    x[20] = 10.5
    rise, peak, fall = landmark_frames(x)
    assert peak == 20
    assert rise == pytest.approx(5.25)  # half-way from 0 to 10.5 is 5.25, reached a quarter past frame 5
    assert fall == pytest.approx(33.75)  # half-way from 10.5 down to 2 is 6.25: between 7 (frame 33) and 6 (34)


def test_registered_raises_have_their_rise_and_fall_at_the_class_means(normal_raises: MotionSet) -> None:
    n = 61
    registered, phase = register_class(normal_raises, n, knots=("rise", "fall"))
    assert len(registered) == len(normal_raises) and registered[0].n_frames == n
    expected = phase.registered * (n - 1)  # frames of the mean rise and fall
    spread_before = np.std(phase.times[:, [0, 2]] * (n - 1), axis=0)
    misses = []
    for original, trial in zip(normal_raises, registered, strict=True):
        hand = hand_positions(original, trial.data)  # registered DOF through the trial's own skeleton
        assert hand is not None
        frames = landmark_frames(hand[:, 1], ("rise", "fall"))
        misses.append(frames - expected)
    misses_arr = np.abs(np.array(misses))
    assert np.all(spread_before > 0.9)  # the raw trials disagree by one to two frames (sd)
    assert np.all(np.median(misses_arr, axis=0) < 0.05) and misses_arr.max() < 0.25  # registered: ~0.02 frames


def test_phase_model_conditions_on_the_via_and_keeps_landmarks_in_order(normal_raises: MotionSet) -> None:
    times = np.stack([landmark_times(t, ("rise", "peak", "fall")) for t in normal_raises])
    model = PhaseModel(("rise", "peak", "fall"), (0, 2), 1, times)
    mu, cov = times.mean(axis=0), np.cov(times, rowvar=False)
    via = mu[1] + 0.05
    expected = mu + cov[:, 1] / cov[1, 1] * 0.05  # conditional Gaussian mean, by hand
    np.testing.assert_allclose(model.most_likely_times(via), expected, atol=1e-12)
    for extreme in (0.02, 0.99):
        t = model.most_likely_times(extreme)
        assert t[1] == pytest.approx(extreme) and np.all(np.diff(np.concatenate([[0], t, [1]])) > 0)
    w = model.most_likely_warp(via)
    np.testing.assert_allclose(w(model.most_likely_times(via)[[0, 2]]), model.registered, atol=1e-14)
