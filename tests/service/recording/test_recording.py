"""The analysis recorded to an .rrd file and read back: the tree, the curves and the points are the report's."""

from __future__ import annotations

import os
import shutil
import subprocess
import sys
from pathlib import Path
from typing import Any

import datafusion  # noqa: F401,E402  (rerun-sdk[catalog]: RrdReader reads the .rrd back)
import numpy as np
import pytest
import rerun as rr  # noqa: E402
import rerun.blueprint as rrb  # noqa: E402
from rerun.chunk import ChunkStore, RrdReader  # noqa: E402

from fpca.analysis import AnalysisConfig, AnalysisReport, analyze, preprocess  # noqa: E402
from fpca.datasets.bandai import load_bandai  # noqa: E402
from fpca.errors import InputError  # noqa: E402
from fpca.kernel_set import KernelSet  # noqa: E402
from fpca.motion import MotionSet  # noqa: E402
from service.recording import analysis_blueprint, make_recording, record_analysis  # noqa: E402

RERUN_CLI = Path(sys.executable).parent / "rerun"  # the console script next to this interpreter
CONFIG = AnalysisConfig(repetitions=3)


@pytest.fixture(scope="module")
def analysed(data_root: Path) -> tuple[AnalysisReport, MotionSet, MotionSet]:
    ms = load_bandai(data_root, "raise-up-right-hand", styles=("normal", "elderly"))
    return analyze(ms, CONFIG), preprocess(ms, CONFIG), ms


@pytest.fixture(scope="module")
def rrd(analysed: tuple[AnalysisReport, MotionSet, MotionSet], tmp_path_factory: pytest.TempPathFactory) -> Path:
    report, prepared, raw = analysed
    rec = make_recording(recording_id="test-analysis")
    rec.set_log_time_enabled(False)
    out = record_analysis(report, prepared, raw=raw, path=tmp_path_factory.mktemp("rrd") / "analysis.rrd", rec=rec)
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


def test_recording_has_an_entity_per_step_class_and_posture(
        rrd: Path, analysed: tuple[AnalysisReport, MotionSet, MotionSet]) -> None:
    report, prepared, _ = analysed
    paths = set(RrdReader(rrd).store().schema().entity_paths())
    n_postures = report.kernels.pooled_.n_postures
    expected = {"/analysis/pca/variance", "/analysis/pca/postures", "/analysis/scores", "/analysis/recovery_error",
                "/analysis/outliers", "/analysis/data/outliers", "/analysis/recognition", "/analysis/data/legend",
                "/analysis/data/axes",
                "/analysis/clusters/by_class", "/analysis/clusters/kmeans", "/analysis/clusters/taxonomy"}
    expected |= {f"/analysis/data/{stage}/{c}" for c in prepared.classes
                 for stage in ("raw", "segmented", "normalised")}
    expected |= {f"/analysis/clusters/k_{k}" for k in range(2, 9)}
    expected |= {f"/analysis/recognition/{f}/{p}" for f in ("fPC\\ scores", "final-pose\\ PCA")
                 for p in ("seen_class", "unseen_class", "kfold")}
    expected |= {f"/analysis/kernels/recovery/{d}" for d in prepared.dof_names}
    for k in range(n_postures):
        expected |= {f"/analysis/pca/postures/posture_{k}", f"/analysis/pca/skeleton/posture_{k}/mean",
                     f"/analysis/pca/skeleton/posture_{k}/plus", f"/analysis/pca/skeleton/posture_{k}/minus"}
        for group in ("pooled", *prepared.classes):
            expected |= {f"/analysis/fpca/{group}/posture_{k}/variance"}
            expected |= {f"/analysis/fpca/{group}/posture_{k}/harmonic_{h}" for h in range(5)}
    assert expected <= paths, sorted(expected - paths)
    assert "/analysis/fpca/pooled/posture_0/harmonic_5" not in paths  # only the first five are shown
    assert RrdReader(rrd).blueprints(), "the default blueprint must be in the file"


def test_harmonic_bands_are_the_kernel_sets_mean_plus_minus_two_sd_of_the_harmonic(
        store: ChunkStore, analysed: tuple[AnalysisReport, MotionSet, MotionSet]) -> None:
    report = analysed[0]
    pooled = KernelSet.from_bytes(report.kernel_set.to_bytes())["*"]  # the stored kernel set, read back
    grid = np.linspace(0.0, 1.0, report.kernels.n_frames_)
    zero = np.zeros((pooled.n_postures, pooled.n_harmonics))
    for k in range(pooled.n_postures):
        mean = pooled.posture_curves(zero, grid)[:, k]
        for h in range(5):
            unit = zero.copy()
            unit[k, h] = 1.0
            harmonic = pooled.posture_curves(unit, grid)[:, k] - mean
            logged = frame_series(store, f"/analysis/fpca/pooled/posture_{k}/harmonic_{h}")
            assert logged.shape == (grid.size, 3)
            sd = np.sqrt(pooled.posture_kernels[k].eigenvalues[h])
            np.testing.assert_allclose(logged[:, 0], mean, rtol=0, atol=1e-9)
            np.testing.assert_allclose((logged[:, 1] - logged[:, 0]) / (2 * sd), harmonic, rtol=0, atol=1e-6)
            np.testing.assert_allclose((logged[:, 0] - logged[:, 2]) / (2 * sd), harmonic, rtol=0, atol=1e-6)
    names = static_column(store, "/analysis/fpca/pooled/posture_0/harmonic_0", "SeriesLines:names")
    assert names == ["mean", "+2 sd of harmonic 1", "-2 sd of harmonic 1"]


def test_class_harmonics_are_each_classs_own(store: ChunkStore,
                                            analysed: tuple[AnalysisReport, MotionSet, MotionSet]) -> None:
    report = analysed[0]
    kernels = report.kernel_set["elderly"]
    grid = report.kernels.grid_
    zero = np.zeros((kernels.n_postures, kernels.n_harmonics))
    logged = frame_series(store, "/analysis/fpca/elderly/posture_1/harmonic_0")
    np.testing.assert_allclose(logged[:, 0], kernels.posture_curves(zero, grid)[:, 1], rtol=0, atol=1e-9)


def test_trials_at_each_stage_are_one_wide_entity_per_class(
        store: ChunkStore, analysed: tuple[AnalysisReport, MotionSet, MotionSet]) -> None:
    _, prepared, raw = analysed
    for label in prepared.classes:
        members = [t for t in prepared if t.label == label]
        entity = f"/analysis/data/normalised/{label}"
        expected = np.concatenate([t.data for t in members], axis=1)
        np.testing.assert_allclose(frame_series(store, entity), expected, rtol=0, atol=1e-12)
        names = static_column(store, entity, "SeriesLines:names")
        assert names == [f"{t.name}/{d}" for t in members for d in prepared.dof_names]
    originals = [t for t in raw if t.label == "elderly"]
    logged = frame_series(store, "/analysis/data/raw/elderly")  # (longest trial, n_trials * n_dof), NaN-padded
    assert logged.shape == (max(t.n_frames for t in originals), 4 * len(originals))
    second = originals[1]
    np.testing.assert_allclose(logged[: second.n_frames, 4:8], second.data, rtol=0, atol=1e-12)
    assert np.isnan(logged[second.n_frames:, 4:8]).all()
    cut = next(t for t in prepared if t.name == second.name).meta["segment"]
    assert isinstance(cut, tuple)
    segmented = frame_series(store, "/analysis/data/segmented/elderly")
    np.testing.assert_allclose(segmented[: cut[1] - cut[0], 4:8], second.data[cut[0]:cut[1]], rtol=0, atol=1e-12)
    axes = static_column(store, "/analysis/data/axes", "TextDocument:text")[0]  # what the x axes show, once
    assert "seconds" in axes and f"{analysed[0].kernels.n_frames_} frames" in axes and "DTW" not in axes


def test_raw_curves_are_on_the_seconds_timeline_and_normalised_ones_on_phase(store: ChunkStore) -> None:
    raw = store.reader(index="frame", contents="/analysis/data/raw/normal").to_pandas().sort_values("frame")
    np.testing.assert_allclose(raw["t"].dt.total_seconds().to_numpy()[:3], np.arange(3) / 30.0, rtol=1e-4)
    norm = store.reader(index="frame", contents="/analysis/data/normalised/normal").to_pandas().sort_values("frame")
    phase = norm["phase"].dt.total_seconds().to_numpy()
    assert phase[0] == 0.0 and phase[-1] == pytest.approx(1.0)


def test_one_score_point_per_trial_at_its_first_three_posture_0_scores(
        store: ChunkStore, analysed: tuple[AnalysisReport, MotionSet, MotionSet]) -> None:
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


def test_confusion_matrices_equal_the_recognitions(
        store: ChunkStore, analysed: tuple[AnalysisReport, MotionSet, MotionSet]) -> None:
    report = analysed[0]
    for features, results in report.recognition.items():
        for r in results:
            entity = f"/analysis/recognition/{rr.escape_entity_path_part(features)}/{r.protocol}"
            tensor = static_column(store, entity, "Tensor:data")[0]
            assert list(tensor["shape"]) == list(r.confusion.shape)
            np.testing.assert_array_equal(np.asarray(tensor["buffer"]).reshape(r.confusion.shape), r.confusion)
            text = static_column(store, entity, "TextDocument:text")[0]
            assert f"| {r.classes[0]} | " + " | ".join(str(int(v)) for v in r.confusion[0]) + " |" in text


def test_kmeans_groups_colour_the_trials_on_the_k_timeline(
        store: ChunkStore, analysed: tuple[AnalysisReport, MotionSet, MotionSet]) -> None:
    report = analysed[0]
    assert report.hierarchy is not None
    df = store.reader(index="k", contents="/analysis/clusters/kmeans").to_pandas().sort_values("k")
    assert df["k"].tolist() == list(range(2, 9))
    for k, ids in zip(df["k"], df["/analysis/clusters/kmeans:Points2D:class_ids"], strict=True):
        np.testing.assert_array_equal(np.asarray(ids), report.hierarchy.labels[k])
    features = report.kernels.features(3, 2)
    plane = np.array(static_column(store, "/analysis/clusters/by_class", "Points2D:positions"))
    np.testing.assert_allclose(plane[:, 0], features[:, 0], rtol=1e-6, atol=1e-6)
    np.testing.assert_allclose(plane[:, 1], -features[:, 1], rtol=1e-6, atol=1e-6)  # up is positive on screen
    context = static_column(store, "/analysis/clusters/by_class", "AnnotationContext:context")[0]
    classes = list(dict.fromkeys(report.kernels.labels_))
    assert [(c["class_id"], c["class_description"]["info"]["label"]) for c in context] == list(enumerate(classes))


def test_posture_variance_is_labelled_by_posture_and_loadings_by_dof(
        store: ChunkStore, analysed: tuple[AnalysisReport, MotionSet, MotionSet]) -> None:
    report = analysed[0]
    labels = static_column(store, "/analysis/pca/variance", "Boxes2D:labels")
    assert labels[0] == f"posture 1: {report.posture_table[0].variance_ratio:.1%}"
    loading = report.kernels.pooled_.postures[0]
    labels = static_column(store, "/analysis/pca/postures/posture_0", "Boxes2D:labels")
    dof = report.kernels.pooled_.dof_names
    assert all(d.endswith("_right") for d in dof)  # the shared side is said once, in the view's title
    names = [d.removesuffix("_right").replace("_", " ") for d in dof]
    assert labels == [f"{d}: {v:+.2f}" for d, v in zip(names, loading, strict=True)]
    root: Any = analysis_blueprint(report, *analysed[1:]).root_container
    titles = [str(v.name) for v in views_of(next(t for t in root.contents if t.name == "principal postures"))]
    assert "posture 1: loadings over the DOF (all *_right)" in titles


def test_shared_suffix_dropped_only_when_every_name_has_it() -> None:
    from service.recording.analysis import shared_suffix_dropped

    assert shared_suffix_dropped(["shoulder_x_right", "elbow_flexion_right"]) == (["shoulder_x", "elbow_flexion"],
                                                                                  "right")
    assert shared_suffix_dropped(["shoulder_x_right", "elbow_left"]) == (["shoulder_x_right", "elbow_left"], "")
    assert shared_suffix_dropped(["hip", "knee_right"]) == (["hip", "knee_right"], "")
    assert shared_suffix_dropped(["knee_right"]) == (["knee_right"], "")


def test_bar_charts_hold_the_variance_ratios_and_recovery_error(
        store: ChunkStore, analysed: tuple[AnalysisReport, MotionSet, MotionSet]) -> None:
    report = analysed[0]
    variance = static_tensor(store, "/analysis/pca/variance/values", "BarChart:values")
    np.testing.assert_allclose(variance, [r.variance_ratio for r in report.posture_table], rtol=0, atol=1e-12)
    fpc = static_tensor(store, "/analysis/fpca/pooled/posture_0/variance", "BarChart:values")
    np.testing.assert_allclose(fpc, report.fpc_variance()[0], rtol=0, atol=1e-12)
    error = static_tensor(store, "/analysis/recovery_error", "BarChart:values")
    np.testing.assert_allclose(error, report.recovery_error, rtol=0, atol=1e-12)
    assert np.all(np.diff(error) < 0), "recovery error must fall with every harmonic added"


def test_outliers_are_logged_one_entry_per_flagged_trial_with_reasons(
        store: ChunkStore, analysed: tuple[AnalysisReport, MotionSet, MotionSet]) -> None:
    flagged = analysed[0].outliers.flagged
    assert flagged, "this data set has outliers; an empty log would test nothing"
    df = store.reader(index="trial", contents="/analysis/outliers").to_pandas().sort_values("trial")
    assert df["trial"].tolist() == sorted(f.index for f in flagged)
    texts = [v[0] for v in df["/analysis/outliers:TextLog:text"]]
    by_index = {f.index: f for f in flagged}
    for index, text in zip(df["trial"], texts, strict=True):
        f = by_index[index]
        assert text.startswith(f.name) and all(r in text for r in f.reasons)
    table = static_column(store, "/analysis/data/outliers", "TextDocument:text")[0]  # shown whatever the timeline
    assert all(f.name in table and all(r in table for r in f.reasons) for f in flagged)
    assert not analysed[0].config.remove_outliers  # the analysis kept them: the note says so, not "removed"
    n_trials = len(analysed[0].kernels.trial_names_)
    assert table.startswith(f"**{len(flagged)} outlier(s)** of {n_trials} trials (reported only)")


def test_recognition_table_is_a_text_document(store: ChunkStore,
                                              analysed: tuple[AnalysisReport, MotionSet, MotionSet]) -> None:
    text = static_column(store, "/analysis/recognition", "TextDocument:text")[0]
    assert analysed[0].recognition_text() in text
    assert "fPC scores" in text


def test_rerun_cli_verifies_the_file(rrd: Path, tmp_path: Path) -> None:
    cli = RERUN_CLI if RERUN_CLI.exists() else shutil.which("rerun")
    if cli is None:
        pytest.fail(f"the rerun CLI is not installed next to this interpreter: {RERUN_CLI}")
    # A fresh config dir: a first session sends no usage data, and the user's settings stay untouched.
    env = {**os.environ, "XDG_CONFIG_HOME": str(tmp_path / "config"), "XDG_DATA_HOME": str(tmp_path / "data")}
    done = subprocess.run([str(cli), "rrd", "verify", str(rrd)], capture_output=True, text=True, timeout=60, env=env)
    assert done.returncode == 0, done.stderr
    assert "verified without error" in done.stdout + done.stderr


def test_recording_into_a_given_stream_without_a_file(analysed: tuple[AnalysisReport, MotionSet, MotionSet]) -> None:
    rec = make_recording(recording_id="in-memory")
    memory = rec.memory_recording()
    assert record_analysis(analysed[0], rec=rec) is None
    rec.flush()
    assert len(memory.drain_as_bytes()) > 10_000


def test_recording_needs_a_file_or_a_stream(analysed: tuple[AnalysisReport, MotionSet, MotionSet]) -> None:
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


def rgba(colour: tuple[int, int, int]) -> int:
    """A colour as the viewer stores it (0xRRGGBBAA, opaque)."""
    r, g, b = colour
    return (r << 24) | (g << 16) | (b << 8) | 0xFF


def views_of(part: Any) -> list[Any]:
    """Every view under a blueprint container (depth first)."""
    if isinstance(part, rrb.Container):
        return [v for c in part.contents for v in views_of(c)]
    assert isinstance(part, rrb.View)
    return [part]


def test_every_colour_coded_view_has_its_key_in_the_same_tab(
        store: ChunkStore, analysed: tuple[AnalysisReport, MotionSet, MotionSet]) -> None:
    from service.recording.analysis import FPCA_KEY, GROUP_PALETTE, MEAN_COLOUR, MINUS_COLOUR, PLUS_COLOUR
    from service.recording.stream import PALETTE

    report, prepared, raw = analysed
    assert static_column(store, "/analysis/fpca/legend", "Points2D:labels") == list(FPCA_KEY)
    assert static_column(store, "/analysis/fpca/legend", "Points2D:colors") == [
        rgba(c) for c in (MEAN_COLOUR, PLUS_COLOUR, MINUS_COLOUR)]
    key = static_column(store, "/analysis/kernels/legend", "Points2D:labels")
    assert key == ["recorded trial", "1 fPC", "2 fPCs", "5 fPCs", f"{CONFIG.n_harmonics} fPCs"]  # short: no overlap
    kernels_tab: Any = next(t for t in analysis_blueprint(report, prepared, raw).root_container.contents
                            if t.name == "motion kernels")
    assert f"recorded trial: {report.kernels.trial_names_[0]}" in str(kernels_tab.contents[0].name)  # named once
    classes = list(dict.fromkeys(report.kernels.labels_))
    assert static_column(store, "/analysis/clusters/legend/classes", "Points2D:labels") == classes
    assert report.hierarchy is not None
    groups = static_column(store, "/analysis/clusters/legend/groups", "Points2D:colors")
    assert len(groups) == max(report.hierarchy.ks)
    group_colours = {rgba(c) for c in GROUP_PALETTE}
    class_colours = {rgba(c) for c in PALETTE}
    assert set(groups) <= group_colours and not set(groups) & class_colours  # groups never look like classes
    root: Any = analysis_blueprint(report, prepared, raw).root_container
    for tab in root.contents:
        origins = [str(v.origin) for v in views_of(tab)]
        coloured = [o for o in origins if o.startswith(("/analysis/data/", "/analysis/fpca/", "/analysis/kernels/",
                                                        "/analysis/clusters/"))]
        assert origins, f"tab {tab.name!r} shows nothing"
        if coloured:
            assert any("legend" in o for o in origins), f"tab {tab.name!r} has colours without a key"


def test_kmeans_on_the_k_timeline_is_in_the_layout_and_the_stages_are_named_per_class(
        analysed: tuple[AnalysisReport, MotionSet, MotionSet]) -> None:
    report, prepared, raw = analysed
    root: Any = analysis_blueprint(report, prepared, raw).root_container
    assert "/analysis/clusters/kmeans" in {str(v.origin) for v in views_of(root)}
    data = next(t for t in root.contents if t.name == "data")
    per_class = data.contents[0]
    assert [str(c.name) for c in per_class.contents] == list(prepared.classes)  # one sub-tab per class
    for tab in per_class.contents:
        names = [str(v.name) for v in views_of(tab)]
        assert names == [f"{s}, rad" for s in ("raw (as recorded)", "segmented", "length-normalised")]
        assert tab.grid_columns == 3  # side by side
    assert str(analysis_blueprint(report, prepared, raw).time_panel.timeline) == "t"  # x axes in seconds
    assert [str(v.name) for v in views_of(data.contents[1])] == ["DOF colours", "x axes", "outliers"]
    on_k = analysis_blueprint(report, prepared, raw, active_tab="clusters", timeline="k")
    assert str(on_k.time_panel.timeline) == "k"


def test_unseen_class_matrices_say_why_their_diagonal_is_empty(
        store: ChunkStore, analysed: tuple[AnalysisReport, MotionSet, MotionSet]) -> None:
    from service.recording.analysis import protocol_entity

    report = analysed[0]
    for features, results in report.recognition.items():
        for r in results:
            text = static_column(store, protocol_entity(features, r.protocol), "TextDocument:text")[0]
            assert ("diagonal is empty by construction" in text) == (r.protocol == "unseen_class")
            assert all(str(c) in text for c in r.classes)  # full class names


def test_with_dtw_the_recovered_trial_is_drawn_aligned_as_the_kernels_learned_it(data_root: Path,
                                                                                 tmp_path: Path) -> None:
    from fpca.preprocess import align_by_class

    ms = load_bandai(data_root, "wave-right-hand", styles=("normal", "elderly"))
    config = AnalysisConfig(repetitions=2, dtw=True)
    report, prepared = analyze(ms, config), preprocess(ms, config)
    rec = make_recording(recording_id="test-dtw")
    rec.set_log_time_enabled(False)
    rrd = record_analysis(report, prepared, raw=ms, path=tmp_path / "dtw.rrd", rec=rec)
    assert rrd is not None
    store = RrdReader(rrd).store().stream().collect()
    root: Any = analysis_blueprint(report, prepared, ms).root_container
    data = next(t for t in root.contents if t.name == "data")
    for tab in data.contents[0].contents:  # four stages: two rows of two, each plot wide enough for its ticks
        assert [str(v.name) for v in views_of(tab)][-1] == "DTW-aligned, rad" and tab.grid_columns == 2
    name = report.kernels.trial_names_[0]
    aligned = next(t for t in align_by_class(prepared, window=config.dtw_window) if t.name == name)
    unaligned = next(t for t in prepared if t.name == name)
    for j, dof in enumerate(prepared.dof_names):
        drawn = frame_series(store, f"/analysis/kernels/recovery/{dof}")[:, 0]  # the recorded trial, thick black
        np.testing.assert_allclose(drawn, aligned.data[:, j], rtol=0, atol=1e-12)
    assert not np.allclose(aligned.data, unaligned.data)  # the case the layout drew the unaligned trial in
    np.testing.assert_allclose(frame_series(store, "/analysis/data/aligned/normal"),
                               np.concatenate([t.data for t in align_by_class(prepared, window=config.dtw_window)
                                               if t.label == "normal"], axis=1), rtol=0, atol=1e-12)
