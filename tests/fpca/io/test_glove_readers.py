"""Glove readers on the real West CyberGlove recordings: CSV round trips, resampling, calibration, cells."""

from __future__ import annotations

from pathlib import Path

import numpy as np
import pytest
import scipy.io

from fpca.datasets.west import load_west, load_west_by_subject
from fpca.errors import InputError
from fpca.io.calibration import GloveCalibration
from fpca.io.glove_csv import read_glove_calibration, read_glove_csv
from fpca.io.resample import resample_uniform
from fpca.io.west_mat import WEST_DOF_NAMES, WEST_OBJECTS, read_west_cell
from fpca.motion import Trial


@pytest.fixture(scope="module")
def raw_cells(west_dir: Path) -> tuple[np.ndarray, np.ndarray]:
    X = scipy.io.loadmat(west_dir / "X_R2G_SUBJECTbyOBJECT_raw.mat")["X_R2G_SUBJECTbyOBJECT"]
    t = scipy.io.loadmat(west_dir / "t_R2G_SUBJECTbyOBJECT_raw.mat")["t_R2G_SUBJECTbyOBJECT"]
    return X, t


def first_repetition(
    raw_cells: tuple[np.ndarray, np.ndarray], s: int, o: int
) -> tuple[np.ndarray, np.ndarray]:
    """Times (n,) and samples (n, 23) of the first repetition of cell (s, o), 0-based, by the clock reset."""
    X, t = raw_cells
    times = t[s, o].ravel()
    stop = int(np.flatnonzero(np.diff(times) < 0)[0]) + 1
    return times[:stop], X[s, o][:stop]


def write_csv(path: Path, names: list[str], columns: np.ndarray) -> Path:
    lines = [",".join(names)] + [",".join(repr(float(v)) for v in row) for row in columns]
    path.write_text("\n".join(lines) + "\n")
    return path


# --- resampling -------------------------------------------------------------------------------------


def test_resample_uniform_is_exact_for_piecewise_linear_signals() -> None:
    rng = np.random.default_rng(0)
    t = np.cumsum(rng.uniform(0.005, 0.03, size=200))
    X = np.column_stack([3.0 * t - 1.0, -0.5 * t])
    t_new, X_new = resample_uniform(t, X, 100.0)
    assert t_new[0] == t[0] and t_new[-1] <= t[-1] < t_new[-1] + 0.01
    np.testing.assert_allclose(np.diff(t_new), 0.01, atol=1e-12)
    np.testing.assert_allclose(X_new, np.column_stack([3.0 * t_new - 1.0, -0.5 * t_new]), atol=1e-12)


def test_resample_uniform_matches_numpy_interp_on_a_real_glove_repetition(raw_cells) -> None:
    t, X = first_repetition(raw_cells, 0, 0)
    t_new, X_new = resample_uniform(t, X, 100.0)
    expected = np.column_stack([np.interp(t_new, t, X[:, j]) for j in range(X.shape[1])])
    np.testing.assert_allclose(X_new, expected, atol=1e-12)
    assert X_new.min() >= X.min() and X_new.max() <= X.max()  # linear: no overshoot


def test_resample_uniform_rejects_times_that_do_not_increase() -> None:
    with pytest.raises(InputError, match="strictly increasing"):
        resample_uniform([0.0, 0.1, 0.1, 0.2], np.zeros((4, 2)), 10.0)


# --- CSV -----------------------------------------------------------------------------------------------


def test_irregular_csv_round_trip_resamples_like_the_arrays(tmp_path: Path, raw_cells) -> None:
    t, X = first_repetition(raw_cells, 1, 2)
    path = write_csv(
        tmp_path / "subject2_screwdriver.csv", ["time", *WEST_DOF_NAMES], np.column_stack([t, X])
    )
    trial = read_glove_csv(path, frame_rate=100.0, dof_units="rad", label="screwdriver")
    _, expected = resample_uniform(t, X, 100.0)
    assert trial.dof_names == WEST_DOF_NAMES and trial.units == ("rad",) * 23
    assert trial.frame_rate == 100.0 and trial.meta["resampled"] is True and trial.meta["t0"] == t[0]
    np.testing.assert_allclose(trial.data, expected, atol=1e-12)  # repr() round-trips floats exactly
    assert trial.label == "screwdriver" and trial.source == str(path)


def test_csv_without_frame_rate_uses_the_median_rate(tmp_path: Path, raw_cells) -> None:
    t, X = first_repetition(raw_cells, 0, 0)
    path = write_csv(tmp_path / "rep.csv", ["Time [s]", *WEST_DOF_NAMES], np.column_stack([t, X]))
    trial = read_glove_csv(path, dof_units="rad")
    rate = 1.0 / np.median(np.diff(t))
    assert trial.frame_rate == pytest.approx(rate, rel=1e-12)
    np.testing.assert_allclose(trial.data, resample_uniform(t, X, rate)[1], atol=1e-12)


def test_headerless_csv_detects_an_increasing_first_column_as_time(tmp_path: Path) -> None:
    t = np.arange(10) / 60.0
    path = write_csv(tmp_path / "raw.csv", [], np.column_stack([t, np.sin(t), np.cos(t)]))
    path.write_text(path.read_text().split("\n", 1)[1])  # drop the empty header line
    trial = read_glove_csv(path)
    assert trial.dof_names == ("sensor_0", "sensor_1")
    assert trial.frame_rate == pytest.approx(60.0) and trial.meta["resampled"] is False
    np.testing.assert_allclose(trial.data, np.column_stack([np.sin(t), np.cos(t)]), atol=1e-15)


def test_csv_with_regular_rows_needs_a_frame_rate_without_a_time_column(tmp_path: Path) -> None:
    path = tmp_path / "sensors.csv"
    path.write_text("thumb_mp;index_mp\n" + "".join(f"{v};{1 - v}\n" for v in np.linspace(0, 1, 8)))
    with pytest.raises(InputError, match="frame_rate") as err:
        read_glove_csv(path)
    assert "sensors.csv" in str(err.value)
    trial = read_glove_csv(path, frame_rate=60.0)
    assert trial.dof_names == ("thumb_mp", "index_mp") and trial.n_frames == 8 and trial.meta["t0"] == 0.0


def test_time_column_by_name_and_by_index_agree(tmp_path: Path, raw_cells) -> None:
    t, X = first_repetition(raw_cells, 3, 4)
    path = write_csv(tmp_path / "c.csv", ["stamp", *WEST_DOF_NAMES[:5]], np.column_stack([t, X[:, :5]]))
    by_name = read_glove_csv(path, time_column="stamp", frame_rate=50.0)
    by_index = read_glove_csv(path, time_column=0, frame_rate=50.0)
    np.testing.assert_array_equal(by_name.data, by_index.data)
    assert read_glove_csv(path, frame_rate=50.0).n_dof == 6  # "stamp" is not a time name: a sensor


# --- calibration --------------------------------------------------------------------------------------


def test_calibration_from_a_real_recording_maps_each_sensor_range_to_unit(raw_cells) -> None:
    t, X = first_repetition(raw_cells, 4, 0)
    _, data = resample_uniform(t, X, 100.0)
    keep = np.ptp(data, axis=0) > 0  # a few CyberGlove channels do not move in one reach
    names = tuple(n for n, k in zip(WEST_DOF_NAMES, keep, strict=True) if k)
    trial = Trial(data[:, keep], names, ("rad",) * len(names), 100.0, source="s5-scissors")
    calibration = GloveCalibration.from_recording(trial)
    scaled = calibration.apply(trial)
    assert scaled.units == ("unit",) * len(names)
    np.testing.assert_allclose(scaled.data.min(axis=0), 0.0, atol=1e-15)
    np.testing.assert_allclose(scaled.data.max(axis=0), 1.0, atol=1e-15)
    lo, hi = data[:, keep].min(axis=0), data[:, keep].max(axis=0)
    np.testing.assert_allclose(scaled.data, (data[:, keep] - lo) / (hi - lo), atol=1e-14)


def test_calibration_clips_values_outside_the_calibrated_range() -> None:
    calibration = GloveCalibration.from_minmax([10.0, -1.0], [20.0, 1.0], dof_names=("a", "b"))
    raw = np.array([[5.0, 0.0], [15.0, 0.5], [25.0, -2.0], [12.5, 1.0]])
    out = calibration.apply(Trial(raw, ("a", "b"), ("unit", "unit"), 60.0))
    np.testing.assert_allclose(out.data, [[0.0, 0.5], [0.5, 0.75], [1.0, 0.0], [0.25, 1.0]])


def test_calibration_rejects_a_trial_with_other_sensors() -> None:
    calibration = GloveCalibration.from_minmax([0.0, 0.0], [1.0, 1.0], dof_names=("a", "b"))
    with pytest.raises(InputError, match="differ"):
        calibration.apply(Trial(np.zeros((4, 2)), ("a", "c"), ("unit", "unit"), 60.0))
    with pytest.raises(InputError, match="2 sensors, the trial 3"):
        calibration.apply(Trial(np.zeros((4, 3)), ("a", "b", "c"), ("unit",) * 3, 60.0))


def test_csv_calibration_workflow(tmp_path: Path) -> None:
    t = np.arange(20) / 60.0
    opening = np.column_stack([t, 100 + 400 * np.abs(np.sin(3 * t)), 50 + 10 * t])
    cal_path = write_csv(tmp_path / "calibration.csv", ["t", "thumb", "index"], opening)
    calibration = read_glove_calibration(cal_path)
    np.testing.assert_allclose(calibration.mins, opening[:, 1:].min(axis=0))
    trial = read_glove_csv(
        write_csv(tmp_path / "grasp.csv", ["t", "thumb", "index"], opening), calibration=calibration
    )
    assert trial.units == ("unit", "unit") and trial.data.min() == 0.0 and trial.data.max() == 1.0


# --- West .mat cells ----------------------------------------------------------------------------------


def test_preprocessed_cells_are_the_blocks_of_the_published_by_subject_matrix(west_dir: Path) -> None:
    trials = read_west_cell(west_dir / "X_R2G_SUBJECTbyOBJECT.mat")
    X = load_west_by_subject(west_dir).X
    assert len(trials) == 7 * 5 * 4
    for trial in trials:
        s, o, r = (int(trial.meta[k]) for k in ("subject", "object", "repetition"))  # type: ignore[call-overload]
        block = (r - 1) * 5 + (o - 1)  # X_R2G_bySubject interleaves objects within each repetition
        np.testing.assert_array_equal(trial.data, X[200 * block : 200 * (block + 1), :, s - 1])
        assert trial.label == WEST_OBJECTS[o - 1] and trial.source.endswith(f"#{s},{o},{r}")


def test_raw_cells_split_at_clock_resets_and_resample(west_dir: Path, raw_cells) -> None:
    trials = read_west_cell(
        west_dir / "X_R2G_SUBJECTbyOBJECT_raw.mat",
        west_dir / "t_R2G_SUBJECTbyOBJECT_raw.mat",
        subject=2,
        obj=[1, 3],
        frame_rate=50.0,
    )
    assert [(t.meta["object"], t.meta["repetition"]) for t in trials] == [
        (1, 1),
        (1, 2),
        (1, 3),
        (1, 4),
        (3, 1),
        (3, 2),
        (3, 3),
        (3, 4),
    ]
    t, X = first_repetition(raw_cells, 1, 0)
    np.testing.assert_allclose(trials[0].data, resample_uniform(t, X, 50.0)[1], atol=1e-12)
    assert trials[0].frame_rate == 50.0 and trials[0].units == ("rad",) * 23
    assert trials[0].duration == pytest.approx(t[-1] - t[0], abs=0.02)


def test_load_west_gives_labelled_motion_sets(west_dir: Path, data_root: Path) -> None:
    motions = load_west(data_root)
    assert len(motions) == 140 and motions.classes == WEST_OBJECTS and motions.dof_names == WEST_DOF_NAMES
    two = load_west(west_dir, subjects=[3, 7])
    assert len(two) == 40 and {t.meta["subject"] for t in two} == {3, 7}
    raw = load_west(west_dir, variant="raw", subjects=1)
    assert len(raw) == 20 and all(t.frame_rate == 100.0 for t in raw)
    with pytest.raises(InputError, match="unknown variant"):
        load_west(west_dir, variant="cooked")  # type: ignore[arg-type]
    with pytest.raises(InputError, match="subject 8 out of range"):
        load_west(west_dir, subjects=8)


def test_a_clock_whose_last_sample_lies_far_ahead_is_refused_before_gridding(tmp_path: Path) -> None:
    t = np.r_[np.arange(10) * 0.01, 1e5]  # 100 Hz (the median spacing), then a last stamp 1e5 s later
    path = write_csv(tmp_path / "lying.csv", ["time", "a", "b"], np.column_stack([t, np.sin(t), np.cos(t)]))
    with pytest.raises(InputError, match=r"100000 s at 100 Hz would make 1e\+07 frames; at most 1000000") as info:
        read_glove_csv(path)
    assert info.value.field == "time" and "lying.csv" in str(info.value)
