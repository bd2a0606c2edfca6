"""The analysis recorded to an .rrd file and read back: the tree, the curves and the points are the report's."""

from __future__ import annotations

import os
import shutil
import subprocess
import sys
from pathlib import Path
from typing import Any

import numpy as np
import pytest

pytest.importorskip("rerun")
pytest.importorskip("datafusion", reason="reading an .rrd back needs rerun-sdk[catalog]")

import rerun as rr  # noqa: E402
from rerun.chunk import ChunkStore, RrdReader  # noqa: E402

from fpca.analysis import AnalysisConfig, AnalysisReport, analyze, preprocess  # noqa: E402
from fpca.datasets.bandai import load_bandai  # noqa: E402
from fpca.errors import InputError  # noqa: E402
from fpca.motion import MotionSet  # noqa: E402
from service.recording import make_recording, record_analysis  # noqa: E402

RERUN_CLI = Path(sys.executable).parent / "rerun"  # the console script next to this interpreter
CONFIG = AnalysisConfig(repetitions=3)


@pytest.fixture(scope="module")
def analysed(data_root: Path) -> tuple[AnalysisReport, MotionSet]:
    ms = load_bandai(data_root, "raise-up-right-hand", styles=("normal", "elderly"))
    return analyze(ms, CONFIG), preprocess(ms, CONFIG)


@pytest.fixture(scope="module")
def rrd(analysed: tuple[AnalysisReport, MotionSet], tmp_path_factory: pytest.TempPathFactory) -> Path:
    report, prepared = analysed
    rec = make_recording(recording_id="test-analysis")
    rec.set_log_time_enabled(False)
    out = record_analysis(report, prepared, path=tmp_path_factory.mktemp("rrd") / "analysis.rrd", rec=rec)
    assert out is not None
    return out


@pytest.fixture(scope="module")
def store(rrd: Path) -> ChunkStore:
    return RrdReader(rrd).store().stream().collect()


def static_column(store: ChunkStore, entity: str, component: str) -> Any:
    """The static batch of ``entity:component`` as Python lists (tensors do not convert to pandas)."""
    table = store.reader(index=None, contents=entity).to_arrow_table()
    return table.column(f"{entity}:{component}").to_pylist()[0]


def static_tensor(store: ChunkStore, entity: str, component: str) -> np.ndarray:
    """A logged tensor (e.g. a bar chart's values) as a flat array."""
    return np.asarray(static_column(store, entity, component)[0]["buffer"])


def frame_series(store: ChunkStore, entity: str) -> np.ndarray:
    """Scalars of a wide entity as an array (n_frames, n_series), rows in frame order."""
    df = store.reader(index="frame", contents=entity).to_pandas().sort_values("frame")
    assert df["frame"].tolist() == list(range(len(df)))
    return np.stack([np.asarray(v, dtype=np.float64) for v in df[f"{entity}:Scalars:scalars"]])


def test_recording_mirrors_the_analysis_entity_tree(rrd: Path, analysed: tuple[AnalysisReport, MotionSet]) -> None:
    report, prepared = analysed
    paths = set(RrdReader(rrd).store().schema().entity_paths())
    n_postures = report.kernels.pooled_.n_postures
    expected = {"/analysis/pca/variance", "/analysis/pca/postures", "/analysis/scores", "/analysis/recovery_error",
                "/analysis/outliers", "/analysis/recognition"}
    expected |= {f"/analysis/trials/{c}" for c in prepared.classes}
    for k in range(n_postures):
        expected |= {f"/analysis/fpca/posture_{k}/mean", f"/analysis/fpca/posture_{k}/variance",
                     f"/analysis/pca/postures/posture_{k}"}
        expected |= {f"/analysis/fpca/posture_{k}/harmonic_{h}" for h in range(5)}
    assert expected <= paths, sorted(expected - paths)
    assert "/analysis/fpca/posture_0/harmonic_5" not in paths  # only the first five are shown
    assert RrdReader(rrd).blueprints(), "the default blueprint must be in the file"


def test_recorded_mean_functions_equal_the_pooled_kernels_on_the_grid(
        store: ChunkStore, analysed: tuple[AnalysisReport, MotionSet]) -> None:
    pooled, grid = analysed[0].kernels.pooled_, analysed[0].kernels.grid_
    zero = np.zeros((pooled.n_postures, pooled.n_harmonics))
    means = pooled.posture_curves(zero, grid)  # (n_frames, n_postures), an independent evaluation path
    for k in range(pooled.n_postures):
        logged = frame_series(store, f"/analysis/fpca/posture_{k}/mean")
        assert logged.shape == (grid.size, 1)
        np.testing.assert_allclose(logged[:, 0], means[:, k], rtol=0, atol=1e-6)


def test_recorded_harmonics_equal_the_pooled_kernels_on_the_grid(
        store: ChunkStore, analysed: tuple[AnalysisReport, MotionSet]) -> None:
    pooled, grid = analysed[0].kernels.pooled_, analysed[0].kernels.grid_
    zero = np.zeros((pooled.n_postures, pooled.n_harmonics))
    for k in range(pooled.n_postures):
        for h in range(5):
            unit = zero.copy()
            unit[k, h] = 1.0
            harmonic = pooled.posture_curves(unit, grid)[:, k] - pooled.posture_curves(zero, grid)[:, k]
            logged = frame_series(store, f"/analysis/fpca/posture_{k}/harmonic_{h}")
            np.testing.assert_allclose(logged[:, 0], harmonic, rtol=0, atol=1e-6)


def test_trials_are_one_wide_entity_per_class_with_names_logged_once(
        store: ChunkStore, analysed: tuple[AnalysisReport, MotionSet]) -> None:
    _, prepared = analysed
    for label in prepared.classes:
        members = [t for t in prepared if t.label == label]
        entity = f"/analysis/trials/{label}"
        logged = frame_series(store, entity)  # (n_frames, n_members * n_dof)
        expected = np.concatenate([t.data for t in members], axis=1)
        np.testing.assert_allclose(logged, expected, rtol=0, atol=1e-12)
        names = static_column(store, entity, "SeriesLines:names")
        assert names == [f"{t.name}/{d}" for t in members for d in prepared.dof_names]


def test_one_score_point_per_trial_at_its_first_three_posture_0_scores(
        store: ChunkStore, analysed: tuple[AnalysisReport, MotionSet]) -> None:
    kernels = analysed[0].kernels
    positions = np.array(static_column(store, "/analysis/scores", "Points3D:positions"))
    assert positions.shape == (len(kernels.trial_names_), 3)
    scores = kernels.scores_[:, 0, :3]
    np.testing.assert_allclose(positions, scores, rtol=0, atol=1e-6 * np.abs(scores).max())  # float32 positions
    assert static_column(store, "/analysis/scores", "Points3D:labels") == list(kernels.trial_names_)
    class_ids = np.array(static_column(store, "/analysis/scores", "Points3D:class_ids"))
    labels = np.array(kernels.labels_)
    for cid in np.unique(class_ids):  # one class per id, one id per class
        assert len(set(labels[class_ids == cid])) == 1
    assert len(np.unique(class_ids)) == len(set(labels))


def test_bar_charts_hold_the_variance_ratios_and_recovery_error(
        store: ChunkStore, analysed: tuple[AnalysisReport, MotionSet]) -> None:
    report = analysed[0]
    variance = static_tensor(store, "/analysis/pca/variance", "BarChart:values")
    np.testing.assert_allclose(variance, [r.variance_ratio for r in report.posture_table], rtol=0, atol=1e-12)
    fpc = static_tensor(store, "/analysis/fpca/posture_0/variance", "BarChart:values")
    np.testing.assert_allclose(fpc, report.fpc_variance()[0], rtol=0, atol=1e-12)
    error = static_tensor(store, "/analysis/recovery_error", "BarChart:values")
    np.testing.assert_allclose(error, report.recovery_error, rtol=0, atol=1e-12)
    assert np.all(np.diff(error) < 0), "recovery error must fall with every harmonic added"


def test_outliers_are_logged_one_entry_per_flagged_trial_with_reasons(
        store: ChunkStore, analysed: tuple[AnalysisReport, MotionSet]) -> None:
    flagged = analysed[0].outliers.flagged
    assert flagged, "this data set has outliers; an empty log would test nothing"
    df = store.reader(index="trial", contents="/analysis/outliers").to_pandas().sort_values("trial")
    assert df["trial"].tolist() == sorted(f.index for f in flagged)
    texts = [v[0] for v in df["/analysis/outliers:TextLog:text"]]
    by_index = {f.index: f for f in flagged}
    for index, text in zip(df["trial"], texts, strict=True):
        f = by_index[index]
        assert text.startswith(f.name) and all(r in text for r in f.reasons)


def test_recognition_table_is_a_text_document(store: ChunkStore, analysed: tuple[AnalysisReport, MotionSet]) -> None:
    text = static_column(store, "/analysis/recognition", "TextDocument:text")[0]
    assert analysed[0].recognition_text() in text
    assert "fPC scores" in text


def test_rerun_cli_verifies_the_file(rrd: Path, tmp_path: Path) -> None:
    cli = RERUN_CLI if RERUN_CLI.exists() else shutil.which("rerun")
    if cli is None:
        pytest.skip("rerun CLI not installed")
    # A fresh config dir: a first session sends no usage data, and the user's settings stay untouched.
    env = {**os.environ, "XDG_CONFIG_HOME": str(tmp_path / "config"), "XDG_DATA_HOME": str(tmp_path / "data")}
    done = subprocess.run([str(cli), "rrd", "verify", str(rrd)], capture_output=True, text=True, timeout=60, env=env)
    assert done.returncode == 0, done.stderr
    assert "verified without error" in done.stdout + done.stderr


def test_recording_into_a_given_stream_without_a_file(analysed: tuple[AnalysisReport, MotionSet]) -> None:
    rec = make_recording(recording_id="in-memory")
    memory = rec.memory_recording()
    assert record_analysis(analysed[0], rec=rec) is None
    rec.flush()
    assert len(memory.drain_as_bytes()) > 10_000


def test_recording_needs_a_file_or_a_stream(analysed: tuple[AnalysisReport, MotionSet]) -> None:
    with pytest.raises(InputError, match="file path or a recording stream"):
        record_analysis(analysed[0])


def test_recording_all_371_trials_has_one_score_point_per_trial(data_root: Path, tmp_path: Path) -> None:
    """Speed is measured in bench/bench_recording.py, not asserted here."""
    ms = load_bandai(data_root, "raise-up-right-hand")
    config = AnalysisConfig(recognition=False)
    report = analyze(ms, config)
    prepared = preprocess(ms, config)
    assert len(prepared) == 371
    rec = make_recording(recording_id="timing")
    rec.set_log_time_enabled(False)
    record_analysis(report, prepared, path=tmp_path / "all.rrd", rec=rec)
    assert len(np.array(static_column(RrdReader(tmp_path / "all.rrd").store().stream().collect(), "/analysis/scores",
                                      "Points3D:positions"))) == 371


def test_make_recording_is_not_the_global_stream() -> None:
    rec = make_recording("fpca-test", "rid-1")
    assert rec.get_recording_id() == "rid-1"
    assert rr.get_global_data_recording() is not rec
