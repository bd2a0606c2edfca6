"""Preprocessing: length normalisation, segmentation, DTW alignment and outlier detection.

Synthetic signals test the math against known answers; the Bandai Namco raise-up-right-hand trials test
that the steps behave on real motion capture.
"""

from __future__ import annotations

from pathlib import Path

import numpy as np
import pytest

from fpca.arrays import FloatArray
from fpca.datasets.bandai import load_bandai
from fpca.errors import InputError
from fpca.motion import MotionSet, Trial
from fpca.preprocess import (
    align_by_class,
    align_to_reference,
    check_warping_path,
    detect_movement,
    detect_outliers,
    length_normalise,
    principal_posture,
    remove,
    resample,
    segment,
)
from fpca.preprocess.normalise import ResampleMethod

DOFS = ("a", "b", "c")


def _trial(data: np.ndarray, label: str = "x", name: str = "t", rate: float = 30.0) -> Trial:
    dofs = tuple(f"q{k}" for k in range(data.shape[1]))
    return Trial(data, dofs, ("rad",) * data.shape[1], rate, label=label, source=f"/synthetic/{name}.csv")


def _pairwise_rms(trials: np.ndarray) -> float:
    """Mean over pairs of the RMS difference, trials shape (n_trials, n_frames, n_dof)."""
    n = len(trials)
    return float(np.mean([np.sqrt(np.mean((trials[i] - trials[j]) ** 2))
                          for i in range(n) for j in range(i + 1, n)]))


# --- length normalisation -------------------------------------------------------------------------------


@pytest.mark.parametrize("method", ["cubic", "pchip"])
def test_length_normalise_of_a_linear_ramp_is_exact(method: ResampleMethod) -> None:
    t_old = np.linspace(0.0, 1.0, 37)
    ramp = np.column_stack([2.0 + 3.0 * t_old, -1.0 * t_old])
    trial = _trial(ramp, rate=30.0)
    out = length_normalise(trial, 101, method=method)
    t_new = np.linspace(0.0, 1.0, 101)
    np.testing.assert_allclose(out.data, np.column_stack([2.0 + 3.0 * t_new, -t_new]), atol=1e-12)
    # Duration is kept: 36 frames at 30 Hz = 1.2 s, now 100 intervals over 1.2 s.
    assert out.duration == pytest.approx(trial.duration, rel=1e-12)
    assert out.frame_rate == pytest.approx(100 / 1.2, rel=1e-12)
    assert out.meta["length_normalise"] == {"n_frames": 37, "frame_rate": 30.0, "method": method}


def test_resample_preserves_endpoints_and_reproduces_a_cubic() -> None:
    rng = np.random.default_rng(1)
    data = rng.normal(size=(23, 4))
    out = resample(data, 57)
    assert out.shape == (57, 4)
    np.testing.assert_array_equal(out[0], data[0])
    np.testing.assert_array_equal(out[-1], data[-1])
    t_old, t_new = np.linspace(0, 1, 23), np.linspace(0, 1, 57)

    def cubic(t: FloatArray) -> FloatArray:
        return 1 - 2 * t + 5 * t**2 - 4 * t**3

    np.testing.assert_allclose(resample(cubic(t_old), 57)[:, 0], cubic(t_new), atol=1e-12)


def test_length_normalise_returns_new_trials_and_keeps_meta() -> None:
    trials = MotionSet([_trial(np.random.default_rng(k).normal(size=(20 + 5 * k, 2)), name=f"t{k}") for k in range(3)])
    trials[0].meta["subject"] = 7
    before = [t.data.copy() for t in trials]
    out = length_normalise(trials, 50)
    assert isinstance(out, MotionSet) and {t.n_frames for t in out} == {50}
    assert out[0].meta["subject"] == 7
    for t, b in zip(trials, before, strict=True):
        np.testing.assert_array_equal(t.data, b)
    with pytest.raises(InputError, match="n_frames"):
        length_normalise(trials, 2)


# --- segmentation ---------------------------------------------------------------------------------------


def _rest_move_rest(n_frames: int = 150, onset: int = 30, offset: int = 90, noise: float = 1e-4) -> Trial:
    """A minimum-jerk move along a fixed joint-space direction between two rests, rad."""
    frames = np.arange(n_frames, dtype=float)
    tau = np.clip((frames - onset) / (offset - onset), 0.0, 1.0)
    s = 10 * tau**3 - 15 * tau**4 + 6 * tau**5
    direction = np.array([0.8, -0.5, 0.33])
    data = np.array([0.1, 0.2, -0.3]) + np.outer(s, direction)
    data += np.random.default_rng(3).normal(scale=noise, size=data.shape)
    return _trial(data, rate=100.0)


def _crossings(onset: int, offset: int, fraction: float) -> tuple[float, float]:
    """Frames where the minimum-jerk speed 30 tau^2 (1 - tau)^2 crosses ``fraction`` of its peak."""
    tau = 0.5 - np.sqrt(0.25 - np.sqrt(fraction / 16.0))  # solves 16 tau^2 (1 - tau)^2 = fraction
    length = offset - onset
    return onset + tau * length, offset - tau * length


@pytest.mark.parametrize("fraction", [0.05, 0.01])
def test_segmentation_of_rest_move_rest_finds_onset_and_offset_within_two_frames(fraction: float) -> None:
    trial = _rest_move_rest()
    found = detect_movement(trial, onset_fraction=fraction, offset_fraction=fraction)
    first, last = _crossings(30, 90, fraction)
    assert abs(found.start - first) <= 2.0
    assert abs((found.stop - 1) - last) <= 2.0
    assert abs(found.peak_frame - 60) <= 1
    # The peak speed of the minimum-jerk move is 1.875 * distance / duration (distance 1.0 here, 0.6 s).
    assert found.peak_speed == pytest.approx(1.875 * np.linalg.norm([0.8, -0.5, 0.33]) / 0.6, rel=0.02)


def test_segment_cuts_the_trial_and_records_the_range() -> None:
    trial = _rest_move_rest()
    found = detect_movement(trial, padding=5)
    cut = segment(trial, padding=5)
    assert cut.meta["segment"] == (found.start, found.stop) and cut.meta["segment_by"] == "posture speed"
    np.testing.assert_array_equal(cut.data, trial.data[found.start:found.stop])
    assert found.start == detect_movement(trial).start - 5
    manual = segment(trial, ranges=(10, 40))
    assert manual.n_frames == 30 and manual.meta["segment"] == (10, 40) and manual.meta["segment_by"] == "manual"
    assert trial.n_frames == 150  # input untouched


def test_segment_accepts_manual_ranges_by_name_and_a_set_level_posture() -> None:
    trials = MotionSet([_rest_move_rest(onset=20 + 10 * k, offset=80 + 10 * k) for k in range(3)])
    trials = MotionSet(Trial(t.data, t.dof_names, t.units, t.frame_rate, source=f"s/r{k}.csv")
                       for k, t in enumerate(trials))
    mean, posture = principal_posture(trials.stacked())
    out = segment(trials, ranges={"r1": (5, 25)}, posture=posture, mean=mean)
    assert out[1].meta["segment"] == (5, 25) and out[1].meta["segment_by"] == "manual"
    starts = [t.meta["segment"][0] for t in (out[0], out[2])]  # type: ignore[index]
    assert starts[1] - starts[0] == pytest.approx(20, abs=1)


def test_segment_rejects_bad_ranges_and_a_trial_without_movement() -> None:
    trial = _rest_move_rest()
    with pytest.raises(InputError, match="out of bounds"):
        segment(trial, ranges=(100, 151))
    with pytest.raises(InputError, match="not in the set"):
        segment(MotionSet([trial]), ranges={"nope": (0, 10)})
    with pytest.raises(InputError, match="no movement"):
        detect_movement(_trial(np.ones((50, 3))))
    with pytest.raises(InputError, match="no movement"):
        detect_movement(trial, min_peak_speed=100.0)


def test_min_frames_widens_a_short_phase_within_the_trial() -> None:
    trial = _rest_move_rest(n_frames=60, onset=50, offset=56)
    found = detect_movement(trial, min_frames=20)
    assert found.n_frames == 20 and found.stop <= 60


# --- DTW alignment --------------------------------------------------------------------------------------


def _shape(t: np.ndarray) -> np.ndarray:
    """A 3-DOF movement on [0, 1] with very different DOF scales (rad, then x100, then x0.01)."""
    return np.column_stack([np.sin(2 * np.pi * t) + t, 100 * np.exp(-((t - 0.4) / 0.12) ** 2), 0.01 * t**2])


def _warp(t: np.ndarray, amount: float) -> np.ndarray:
    warped: np.ndarray = t + amount * np.sin(np.pi * t) / np.pi  # monotone for |amount| < 1, fixes 0 and 1
    return warped


def test_dtw_aligns_a_time_warped_copy_to_the_original() -> None:
    t = np.linspace(0.0, 1.0, 120)
    original = _trial(_shape(t), name="original")
    warped = _trial(_shape(_warp(t, 0.35)), name="warped")
    result = align_to_reference(MotionSet([original, warped]), reference=0, window=0.2)
    scale = _shape(t).std(axis=0)
    before = np.sqrt(np.mean(((warped.data - original.data) / scale) ** 2))
    after = np.sqrt(np.mean(((result.aligned[1].data - original.data) / scale) ** 2))
    assert after < 0.1 * before, (before, after)  # measured ~0.03 of the unaligned error
    path = result.paths[1]
    check_warping_path(path, 120, 120)
    assert tuple(path[0]) == (0, 0) and tuple(path[-1]) == (119, 119)
    assert np.all(np.diff(path, axis=0) >= 0)
    # The path follows the true warp: reference time u is trial time gamma^-1(u).
    true_trial_frame = np.interp(t, _warp(t, 0.35), t) * 119
    assert np.mean(np.abs(path[:, 0] - true_trial_frame[path[:, 1]])) < 1.5
    # The reference warps onto itself unchanged, and original values (not standardised ones) are warped.
    np.testing.assert_allclose(result.aligned[0].data, original.data, atol=1e-12)
    assert result.distances[0] == pytest.approx(0.0, abs=1e-12)
    assert result.aligned[1].meta["align_reference"] == "original"


def test_medoid_reference_is_the_unwarped_middle_trial() -> None:
    t = np.linspace(0.0, 1.0, 80)
    amounts = [-0.4, -0.2, 0.0, 0.2, 0.4]
    trials = MotionSet(_trial(_shape(_warp(t, a)), name=f"w{k}") for k, a in enumerate(amounts))
    result = align_to_reference(trials, window=0.25)
    assert result.reference == 2
    np.testing.assert_array_equal(result.template, trials[2].data)  # no iterations: the reference trial itself


def test_iterative_template_is_the_average_shape_of_symmetric_warps() -> None:
    """Warps of -0.4..0.4 around the unwarped shape: the averaged (DBA) template comes back to the unwarped
    shape, in the trials' own units, and every trial lands on it."""
    t = np.linspace(0.0, 1.0, 80)
    amounts = [-0.4, -0.2, 0.0, 0.2, 0.4]
    trials = MotionSet(_trial(_shape(_warp(t, a)), name=f"w{k}") for k, a in enumerate(amounts))
    scale = _shape(t).std(axis=0)
    single = align_to_reference(trials, window=0.25)
    for n_iterations in (1, 2):
        iterative = align_to_reference(trials, window=0.25, n_iterations=n_iterations)
        assert iterative.template.shape == (80, 3) and not iterative.template.flags.writeable
        error = np.sqrt(np.mean(((iterative.template - _shape(t)) / scale) ** 2))
        assert error < 0.05, error
        assert np.mean(iterative.distances) <= 1.05 * np.mean(single.distances)
        spread_before = np.std([tr.data / scale for tr in trials], axis=0).mean()
        spread_after = np.std([tr.data / scale for tr in iterative.aligned], axis=0).mean()
        assert spread_after < 0.2 * spread_before, (spread_before, spread_after)
    for bad in (-1, 4):
        with pytest.raises(InputError, match="n_iterations must be 0-3"):
            align_to_reference(trials, n_iterations=bad)


def test_align_by_class_keeps_order_and_aligns_each_class_to_its_own_reference() -> None:
    t = np.linspace(0.0, 1.0, 60)
    trials = []
    for k, amount in enumerate([0.0, 0.3, -0.3, 0.1]):
        label = "up" if k % 2 == 0 else "down"
        sign = 1.0 if label == "up" else -1.0
        trials.append(_trial(sign * _shape(_warp(t, amount)), label=label, name=f"{label}{k}"))
    out = align_by_class(MotionSet(trials), window=0.3)
    assert out.labels == ("up", "down", "up", "down")
    assert {out[0].meta["align_reference"], out[2].meta["align_reference"]} <= {"up0", "up2"}
    assert {out[1].meta["align_reference"], out[3].meta["align_reference"]} <= {"down1", "down3"}


def test_alignment_falls_back_to_pure_python_dtw_with_a_warning(monkeypatch: pytest.MonkeyPatch) -> None:
    from dtaidistance import dtw

    import fpca.preprocess.align as align_module

    t = np.linspace(0.0, 1.0, 50)
    trials = MotionSet(_trial(_shape(_warp(t, a)), name=f"w{k}") for k, a in enumerate([-0.3, 0.0, 0.3]))
    fast = align_to_reference(trials, window=0.2)
    monkeypatch.setattr(dtw, "dtw_cc", None)
    monkeypatch.setattr(align_module, "_C_WARNED", False)
    with pytest.warns(RuntimeWarning, match="pure-Python"):
        slow = align_to_reference(trials, window=0.2)
    assert slow.reference == fast.reference
    for a, b in zip(fast.paths, slow.paths, strict=True):
        np.testing.assert_array_equal(a, b)


@pytest.mark.parametrize("window", [0.0, -0.1, 1.5])
def test_a_dtw_window_outside_the_unit_interval_is_an_input_error(window: float) -> None:
    trials = MotionSet([_trial(np.sin(np.linspace(0, 3, 30))[:, None] * [1, 2, 3], name=n) for n in "ab"])
    with pytest.raises(InputError, match=f"window must be a fraction in \\(0, 1\\] or None, got {window}"):
        align_to_reference(trials, window=window)


@pytest.mark.parametrize("method", ["linear", "akima", "Cubic"])
def test_an_unknown_resampling_method_is_an_input_error(method: str) -> None:
    with pytest.raises(InputError, match=f"unknown resampling method '{method}'") as info:
        length_normalise(_trial(np.zeros((10, 2))), 20, method=method)  # type: ignore[call-overload]  # an unknown method, on purpose
    assert info.value.field == "method"


def test_alignment_requires_length_normalised_trials() -> None:
    a, b = _trial(np.random.default_rng(0).normal(size=(30, 3))), _trial(np.zeros((31, 3)))
    with pytest.raises(InputError, match="length-normalise"):
        align_by_class(MotionSet([a, b]))


# --- outliers ------------------------------------------------------------------------------------------


def _clean_scores(n_per_class: int, seed: int) -> tuple[np.ndarray, np.ndarray, list[str], list[str]]:
    rng = np.random.default_rng(seed)
    centres = {"A": np.array([0.0, 0.0, 0.0]), "B": np.array([8.0, -3.0, 1.0])}
    scales = np.array([3.0, 1.0, 0.3])  # FPC scores shrink with the harmonic index
    labels = [c for c in centres for _ in range(n_per_class)]
    scores = np.array([centres[c] + scales * rng.normal(size=3) for c in labels])
    residuals = np.abs(rng.normal(0.05, 0.01, size=len(labels)))
    names = [f"trial{k:03d}" for k in range(len(labels))]
    return scores, residuals, names, labels


def test_outliers_report_a_far_point_and_a_large_residual_with_the_right_reason() -> None:
    scores, residuals, names, labels = _clean_scores(40, seed=5)
    scores[3] += np.array([0.0, 8.0, 0.0])  # 8 SD off in the second score of class A
    residuals[50] = 0.3  # class B: ~25 SD above a residual of 0.05 +- 0.01
    report = detect_outliers(scores, residuals, names, labels)
    reasons = {f.name: " ".join(f.reasons) for f in report.flagged}
    assert "trial003" in reasons and "score distance" in reasons["trial003"]
    assert "trial050" in reasons and "residual 0.3 is" in reasons["trial050"]
    assert "MAD above median" in reasons["trial050"]
    assert not report.keep_mask[3] and not report.keep_mask[50]
    assert report.methods == {"A": "mcd", "B": "mcd"}
    assert report.distance_cutoff == pytest.approx(np.sqrt(9.348), abs=1e-3)  # chi2(3).ppf(0.975)
    assert "trial003 [A]" in report.summary()


def test_clean_gaussian_scores_give_few_false_positives() -> None:
    calibrated, raw = [], []
    for seed in range(5):
        scores, residuals, names, labels = _clean_scores(40, seed=seed)
        calibrated.append(len(detect_outliers(scores, residuals, names, labels).flagged) / len(names))
        raw.append(len(detect_outliers(scores, residuals, names, labels, calibrate=False).flagged) / len(names))
    # Nominal: 2.5% beyond the chi2(0.975) cutoff plus ~0.05% of residuals beyond 3.5 MAD. Measured over
    # these seeds: calibrated 0.030, raw MCD distances 0.11 (small classes have heavier tails).
    assert np.mean(calibrated) < 0.05, calibrated
    assert np.mean(raw) > np.mean(calibrated)


def test_small_classes_fall_back_to_median_and_mad() -> None:
    scores, residuals, names, labels = _clean_scores(6, seed=2)  # 6 < 2 * 3 + 2: too few for MCD
    scores[1] += np.array([30.0, 0.0, 0.0])
    report = detect_outliers(scores, residuals, names, labels)
    assert report.methods == {"A": "mad", "B": "mad"}
    assert "trial001" in report.flagged_names


def test_remove_drops_only_the_flagged_trials() -> None:
    scores, residuals, names, labels = _clean_scores(12, seed=4)
    residuals[7] = 5.0
    trials = MotionSet(_trial(np.zeros((5, 1)) + k, label=lab, name=n)
                       for k, (n, lab) in enumerate(zip(names, labels, strict=True)))
    report = detect_outliers(scores, residuals, names, labels)
    kept = remove(trials, report)
    assert "trial007" not in [t.name for t in kept]
    assert len(kept) == int(report.keep_mask.sum()) and len(trials) == 24
    with pytest.raises(InputError, match="do not match"):
        remove(trials.subset(range(1, 24)), report)


# --- real data: Bandai Namco raises -------------------------------------------------------------------

@pytest.fixture(scope="module")
def raises(data_root: Path) -> MotionSet:
    """The arm's 4 DOF (rad) of three styles of real raises, read by our BVH reader."""
    return load_bandai(data_root, "raise-up-right-hand", styles=("normal", "elderly", "active"))


def test_segmentation_of_real_raises_contains_the_peak_and_fits_in_the_trial(raises: MotionSet) -> None:
    mean, posture = principal_posture(raises.stacked())
    for trial in raises:
        found = detect_movement(trial, posture=posture, mean=mean)
        # The pose furthest from the start pose (top of the raise) is inside the movement phase.
        top = int(np.argmax(np.linalg.norm(trial.data - trial.data[0], axis=1)))
        assert found.start <= top < found.stop, trial.name
        assert found.start <= found.peak_frame < found.stop <= trial.n_frames


def test_segmentation_of_real_raises_cuts_added_rest_back_off(raises: MotionSet) -> None:
    """The recordings are already trimmed to the movement, so hold their end poses for 20 frames."""
    rest = 20
    rng = np.random.default_rng(0)
    for trial in raises.trials[::4]:
        held = np.vstack([np.repeat(trial.data[:1], rest, 0), trial.data, np.repeat(trial.data[-1:], rest, 0)])
        held += rng.normal(scale=np.radians(0.05), size=held.shape)  # 0.05 deg of sensor noise
        padded = trial.with_data(held)
        found = detect_movement(padded)
        top = rest + int(np.argmax(np.linalg.norm(trial.data - trial.data[0], axis=1)))
        assert found.n_frames < padded.n_frames
        # The added rest is cut off to within 3 frames (half the smoothing window); the recording's own
        # first/last frames may be slower than the threshold too, so the phase may start later / end earlier.
        assert found.start >= rest - 3 and found.stop <= rest + trial.n_frames + 3, trial.name
        assert found.start <= top < found.stop, trial.name


@pytest.mark.parametrize("style", ["normal", "elderly"])
def test_dtw_within_a_style_reduces_the_pairwise_distance_of_real_raises(raises: MotionSet, style: str) -> None:
    trials = length_normalise(raises.of_class(style), 60)
    result = align_to_reference(trials, window=0.1)
    before, after = trials.as_array(), result.aligned.as_array()
    frames = trials.stacked()
    mean, scale = frames.mean(axis=0), frames.std(axis=0)
    standard_before = _pairwise_rms((before - mean) / scale)
    standard_after = _pairwise_rms((after - mean) / scale)
    # Measured: normal 0.548 -> 0.444, elderly 0.428 -> 0.342 (standardised); ~8.4 -> 6.4, 5.4 -> 4.2 deg.
    assert standard_after < 0.9 * standard_before
    assert _pairwise_rms(after) < 0.9 * _pairwise_rms(before)
    for path in result.paths:
        check_warping_path(path, 60, 60)


# --- mutation: align / normalise


def test_unequal_lengths_error_names_the_shortest_and_longest_trial() -> None:
    trials = MotionSet([_trial(np.zeros((n, 2)) + k, name=f"t{k}") for k, n in enumerate([35, 30, 31])])
    # Lengths {30, 31, 35}: three distinct lengths, ranging from 30 to 35 frames.
    with pytest.raises(InputError, match=r"got 3 lengths \(30-35 frames\)"):
        align_to_reference(trials)


def test_alignment_uses_the_c_dtw_when_the_c_library_is_available(monkeypatch: pytest.MonkeyPatch) -> None:
    from dtaidistance import dtw, dtw_ndim

    # the locked dtaidistance wheel ships its C library: missing, it is a broken install, not a reason to skip
    assert dtw.dtw_cc is not None, "dtaidistance's C library is missing (reinstall from requirements.lock)"
    calls: list[tuple[str, object]] = []
    for name in ("warping_path", "distance_matrix"):
        original = getattr(dtw_ndim, name)

        def spy(*args: object, _name: str = name, _original: object = original, **kwargs: object) -> object:
            calls.append((_name, kwargs.get("use_c")))
            return _original(*args, **kwargs)  # type: ignore[operator]

        monkeypatch.setattr(dtw_ndim, name, spy)
    t = np.linspace(0.0, 1.0, 40)
    trials = MotionSet(_trial(_shape(_warp(t, a)), name=f"w{k}") for k, a in enumerate([-0.3, 0.0, 0.3]))
    align_to_reference(trials, window=0.2)
    # The module promises the C implementation; the pure-Python one is only the fallback without it.
    assert {name for name, _ in calls} == {"warping_path", "distance_matrix"}
    assert all(use_c is True for _, use_c in calls), calls


def test_resample_accepts_a_numpy_integer_frame_count() -> None:
    t_old = np.linspace(0.0, 1.0, 21)
    out = resample(np.column_stack([1.0 - 2.0 * t_old, 4.0 * t_old]), np.int64(57))  # type: ignore[arg-type]
    # np.int64(57) is an integer >= 2; both methods reproduce a linear ramp exactly (module docstring).
    t_new = np.linspace(0.0, 1.0, 57)
    np.testing.assert_allclose(out, np.column_stack([1.0 - 2.0 * t_new, 4.0 * t_new]), atol=1e-12)

# --- mutation: segment


def _step(n_frames: int = 30, last_rest: int = 10, rate: float = 50.0, name: str = "t") -> Trial:
    """Rest at frames 0..last_rest, then a unit step along the unit direction (0.6, 0.8, 0) to the end, rad."""
    s = (np.arange(n_frames) > last_rest).astype(float)
    return _trial(np.array([0.1, 0.2, -0.3]) + np.outer(s, [0.6, 0.8, 0.0]), name=name, rate=rate)


def test_an_even_smoothing_window_is_made_odd() -> None:
    # smooth_frames=4 becomes a 3-frame quadratic Savitzky-Golay derivative, which is the central difference
    # (s[i+1] - s[i-1]) / 2: speed 0.5 * 50 Hz = 25 rad/s at frames 10 and 11 only (exact to 1e-9).
    found = detect_movement(_step(), smooth_frames=4, min_frames=1)
    assert (found.start, found.stop, found.peak_frame) == (10, 12, 10)
    assert found.peak_speed == pytest.approx(25.0, abs=1e-9)


def test_min_frames_puts_the_extra_frame_of_an_odd_shortfall_before_the_phase() -> None:
    # With smooth_frames=1 the speed is np.gradient: nonzero on frames 10, 11 only, so the phase is (10, 12).
    # Shortfall 0: kept. Shortfall 2: one frame each side. Shortfall 3: ceil(3/2) = 2 before, 1 after.
    widened = [detect_movement(_step(), smooth_frames=1, min_frames=m) for m in (1, 2, 4, 5)]
    assert [(w.start, w.stop) for w in widened] == [(10, 12), (10, 12), (9, 13), (8, 13)]


def test_segment_takes_a_list_with_one_range_or_none_per_trial() -> None:
    trials = MotionSet([_step(name="a"), _step(name="b")])
    out = segment(trials, ranges=[(2, 8), None], smooth_frames=1)
    assert out[0].meta["segment"] == (2, 8) and out[0].meta["segment_by"] == "manual"
    # Detected phase (10, 12) (np.gradient of the step), widened one frame each side to the default 4 frames.
    assert out[1].meta["segment"] == (9, 13) and out[1].meta["segment_by"] == "posture speed"
    with pytest.raises(InputError, match="1 ranges for 2 trials"):
        segment(trials, ranges=[(2, 8)])
    with pytest.raises(InputError, match="3 ranges for 2 trials"):
        segment(trials, ranges=[(2, 8), None, (1, 3)])


@pytest.mark.parametrize("bad", [("a", 5), (1, 2, 3), (None, 5), (4,)])
def test_a_malformed_frame_range_is_an_input_error(bad: tuple[object, ...]) -> None:
    # int("a") and unpacking 3 or 1 values raise ValueError, int(None) TypeError: all must become InputError.
    with pytest.raises(InputError, match=r"must be \(start, stop\)"):
        segment(MotionSet([_step()]), ranges=[bad])  # type: ignore[list-item]  # a malformed range, on purpose


def test_segment_ranges_is_keyword_only() -> None:
    # The signature has `*` before ranges: a range passed positionally is a TypeError, by keyword it is used.
    trial = _step()
    with pytest.raises(TypeError):
        segment(trial, (2, 8))  # type: ignore[call-overload]  # ranges passed positionally, on purpose
    assert segment(trials=trial, ranges=(2, 8)).meta["segment"] == (2, 8)
# --- mutation: outliers


def test_residual_reason_quotes_the_median_of_the_trials_own_class() -> None:
    # Hand-computed medians: class A residuals sort to 0.9 .. 1.0 (middle) .. 10, class B to 0.19 .. 0.2 .. 3.
    residuals = np.array([1.0, 1.1, 0.9, 1.0, 1.05, 0.95, 10.0, 0.2, 0.21, 0.19, 0.2, 0.205, 0.195, 3.0])
    labels = ["A"] * 7 + ["B"] * 7
    scores = np.tile(np.arange(7.0), 2)[:, None]
    names = [f"t{k}" for k in range(14)]
    report = detect_outliers(scores, residuals, names, labels, calibrate=False)
    residual_reason = {f.name: f.reasons[-1] for f in report.flagged}  # the residual reason comes last
    assert residual_reason["t6"].endswith("above median 1")
    assert residual_reason["t13"].endswith("above median 0.2")


def test_remove_refuses_a_report_that_flags_every_trial() -> None:
    # Two scores: median is the midpoint, MAD the half gap, so both are 1/1.4826 = 0.674 from the centre,
    # beyond sqrt(chi2(1).ppf(0.25)) = 0.319; both trials are flagged.
    trials = MotionSet([_trial(np.zeros((5, 1)), name="a"), _trial(np.ones((5, 1)), name="b")])
    report = detect_outliers(np.array([[0.0], [2.0]]), np.array([0.1, 0.3]), ["a", "b"],
                             distance_quantile=0.25, calibrate=False)
    assert report.flagged_names == ("a", "b")
    with pytest.raises(InputError, match="every trial was flagged"):
        remove(trials, report)


def test_mcd_is_used_from_two_scores_per_dimension_plus_two_trials() -> None:
    # The documented threshold n >= 2 p + 2 (p = 3): 8 trials use MCD, 7 fall back to median/MAD.
    scores = np.random.default_rng(0).normal(size=(8, 3))
    names = [f"t{k}" for k in range(8)]
    assert detect_outliers(scores, np.full(8, 0.1), names).methods == {"": "mcd"}
    assert detect_outliers(scores[:7], np.full(7, 0.1), names[:7]).methods == {"": "mad"}


def test_a_residual_stands_out_when_most_residuals_coincide() -> None:
    # MAD is 0, so the scale is sqrt(pi/2) * mean |deviation| (normal: E|X - mu| = sigma sqrt(2/pi)):
    # deviations (0, 0, 0, 0, 1) have mean 0.2, so z = 1 / (0.2 sqrt(pi/2)) = 3.989 (rel 1e-4: 1.2533 rounded).
    report = detect_outliers(np.arange(5.0)[:, None], np.array([1.0, 1.0, 1.0, 1.0, 2.0]), list("abcde"))
    assert report.residual_z == pytest.approx([0, 0, 0, 0, 1 / (0.2 * np.sqrt(np.pi / 2))], rel=1e-4)
    assert report.flagged_names == ("e",)


def test_identical_residuals_have_zero_z_scores() -> None:
    # No spread at all: every residual equals the median, so each z-score is 0 (not 0 / 0).
    report = detect_outliers(np.arange(5.0)[:, None], np.full(5, 0.2), list("abcde"))
    assert np.array_equal(report.residual_z, np.zeros(5))


def test_scores_without_columns_are_an_input_error() -> None:
    # A (3, 0) score array has no FPC scores to measure distances in.
    with pytest.raises(InputError, match="scores must have shape"):
        detect_outliers(np.zeros((3, 0)), np.zeros(3), ["a", "b", "c"])
