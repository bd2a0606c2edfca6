"""Plans recorded to an .rrd file and read back: one held-out Bandai trial, every method next to the real one."""

from __future__ import annotations

from pathlib import Path

import numpy as np
import pytest

pytest.importorskip("rerun")
pytest.importorskip("datafusion", reason="reading an .rrd back needs rerun-sdk[catalog]")

from rerun.chunk import ChunkStore, RrdReader  # noqa: E402
from test_recording import frame_series, static_column  # noqa: E402

from fpca.datasets.bandai import load_bandai  # noqa: E402
from fpca.errors import InputError  # noqa: E402
from fpca.motion import MotionSet, Trial  # noqa: E402
from fpca.motion_kernels import MotionKernels  # noqa: E402
from fpca.planning.constraints import PlanRequest, PlanResult  # noqa: E402
from fpca.planning.evaluation import TrialEvaluation, evaluate, hand_positions, holdout_split, reach_task  # noqa: E402
from fpca.planning.planner import Planner  # noqa: E402
from fpca.preprocess import length_normalise  # noqa: E402
from service.recording import make_recording, record_evaluation_trial, record_plans  # noqa: E402

STYLE = "elderly"


@pytest.fixture(scope="module")
def split(data_root: Path) -> tuple[MotionSet, MotionSet]:
    return holdout_split(load_bandai(data_root, "raise-up-right-hand", styles=(STYLE,)), 0.2)


@pytest.fixture(scope="module")
def evaluated(split: tuple[MotionSet, MotionSet]) -> tuple[TrialEvaluation, Trial]:
    train, test = split
    report = evaluate(train, test.subset([0]))  # one held-out trial keeps the file fast
    return report.trials[0], test[0]


@pytest.fixture(scope="module")
def rrd(evaluated: tuple[TrialEvaluation, Trial], tmp_path_factory: pytest.TempPathFactory) -> Path:
    evaluation, trial = evaluated
    rec = make_recording("fpca-plan", "test-plans")
    rec.set_log_time_enabled(False)
    out = record_evaluation_trial(evaluation, trial, tmp_path_factory.mktemp("rrd") / "plans.rrd", rec=rec)
    assert out is not None
    return out


@pytest.fixture(scope="module")
def store(rrd: Path) -> ChunkStore:
    return RrdReader(rrd).store().stream().collect()


def base_of(trial: Trial) -> str:
    return f"/plan/{trial.name}"


def strip_points(store: ChunkStore, entity: str) -> np.ndarray:
    strips = static_column(store, entity, "LineStrips3D:strips")
    assert len(strips) == 1, "one strip per hand path"
    return np.array(strips[0])


def test_recording_has_every_method_the_real_trial_constraints_and_hand_paths(
        rrd: Path, evaluated: tuple[TrialEvaluation, Trial]) -> None:
    evaluation, trial = evaluated
    base = base_of(trial)
    methods = list(evaluation.trajectories)
    assert {"optimal", "quintic", "mean"} <= set(methods)
    expected = {f"{base}/{m}" for m in [*methods, "real"]} | {f"{base}/constraints", f"{base}/hand"}
    expected |= {f"{base}/hand/{m}" for m in [*methods, "real"]}
    expected |= {f"{base}/hand/{m}/constrained" for m in [*methods, "real"]}
    paths = set(RrdReader(rrd).store().schema().entity_paths())
    assert expected <= paths, sorted(expected - paths)
    assert RrdReader(rrd).blueprints(), "the default blueprint must be in the file"


def test_recorded_trajectories_equal_the_evaluation_and_the_real_trial(
        store: ChunkStore, evaluated: tuple[TrialEvaluation, Trial]) -> None:
    evaluation, trial = evaluated
    base = base_of(trial)
    optimal = frame_series(store, f"{base}/optimal")
    assert optimal.shape == (trial.n_frames, trial.n_dof)
    np.testing.assert_allclose(optimal, evaluation.trajectories["optimal"], rtol=0, atol=1e-6)
    for method, trajectory in evaluation.trajectories.items():
        np.testing.assert_allclose(frame_series(store, f"{base}/{method}"), trajectory, rtol=0, atol=1e-6)
    np.testing.assert_allclose(frame_series(store, f"{base}/real"), trial.data, rtol=0, atol=1e-6)
    names = static_column(store, f"{base}/optimal", "SeriesLines:names")
    assert names == [f"optimal/{d}" for d in trial.dof_names]


def test_t_timeline_is_seconds_at_the_trial_frame_rate(store: ChunkStore, evaluated: tuple[TrialEvaluation, Trial]
                                                       ) -> None:
    trial = evaluated[1]
    entity = f"{base_of(trial)}/optimal"
    df = store.reader(index="frame", contents=entity).to_pandas().sort_values("frame")
    seconds = df["t"].dt.total_seconds().to_numpy()
    np.testing.assert_allclose(seconds, np.arange(trial.n_frames) / trial.frame_rate, rtol=0, atol=1e-6)


def test_hand_strips_have_one_point_per_frame_on_the_trial_skeleton(
        store: ChunkStore, evaluated: tuple[TrialEvaluation, Trial]) -> None:
    evaluation, trial = evaluated
    base = base_of(trial)
    real = strip_points(store, f"{base}/hand/real")
    assert real.shape == (trial.n_frames, 3)
    expected_real = hand_positions(trial)
    assert expected_real is not None
    np.testing.assert_allclose(real, expected_real, rtol=0, atol=1e-3)  # float32 positions, cm
    optimal = strip_points(store, f"{base}/hand/optimal")
    assert optimal.shape == (trial.n_frames, 3)
    expected = hand_positions(trial, evaluation.trajectories["optimal"])
    assert expected is not None
    np.testing.assert_allclose(optimal, expected, rtol=0, atol=1e-3)
    rise = optimal[:, 1].max() - optimal[0, 1]
    assert rise > 30.0 and np.argmax(np.ptp(optimal, axis=0)) == 1, "Y is up: the hand rises most along Y"


def test_hand_is_marked_at_start_via_and_end_and_the_view_is_y_up(
        store: ChunkStore, evaluated: tuple[TrialEvaluation, Trial]) -> None:
    evaluation, trial = evaluated
    base = base_of(trial)
    frames = [0, evaluation.via_frame, trial.n_frames - 1]
    points = np.array(static_column(store, f"{base}/hand/optimal/constrained", "Points3D:positions"))
    np.testing.assert_allclose(points, strip_points(store, f"{base}/hand/optimal")[frames], rtol=0, atol=1e-6)
    assert static_column(store, f"{base}/hand/optimal/constrained", "Points3D:labels") == ["start", "via", "end"]
    xyz = static_column(store, f"{base}/hand", "ViewCoordinates:xyz")
    assert list(xyz[0]) == [3, 1, 6]  # Right, Up, Back: RIGHT_HAND_Y_UP


def test_constraint_table_lists_every_position_target_with_what_optimal_achieved(
        store: ChunkStore, evaluated: tuple[TrialEvaluation, Trial]) -> None:
    evaluation, trial = evaluated
    text = static_column(store, f"{base_of(trial)}/constraints", "TextDocument:text")[0]
    assert "Constraints met by **optimal**" in text
    rows = [line for line in text.splitlines() if line.startswith("| ") and "| position |" in line]
    assert len(rows) == 3 * trial.n_dof
    target = trial.data[evaluation.via_frame, 0]
    achieved = evaluation.trajectories["optimal"][evaluation.via_frame, 0]
    assert f"| via | position | {evaluation.via_frame} | {trial.dof_names[0]} | {target:+.6f} | {achieved:+.6f} |" \
        in text


def test_plan_results_and_baselines_recorded_together(split: tuple[MotionSet, MotionSet], tmp_path: Path) -> None:
    train, test = split
    trial = test[0]
    n = int(np.median([t.n_frames for t in train]))
    kernels = MotionKernels(n_harmonics=20, n_basis=30, n_frames=n).fit(length_normalise(train, n))
    result = Planner(kernels.classes_[STYLE]).plan(
        PlanRequest(trial.n_frames, reach_task(trial).constraints, frame_rate=trial.frame_rate, score_bounds=False))
    assert isinstance(result, PlanResult)
    baseline = np.repeat(trial.data[:1], trial.n_frames, axis=0)
    rec = make_recording("fpca-plan", "plan-result")
    rec.set_log_time_enabled(False)
    out = record_plans({"baseline": baseline, "planned": result}, plan_id="novel elderly", path=tmp_path / "p.rrd",
                       rec=rec)
    assert out is not None
    store = RrdReader(out).store().stream().collect()
    base = "/plan/novel\\ elderly"  # the id is one escaped entity-path part
    np.testing.assert_allclose(frame_series(store, f"{base}/planned"), result.trajectory, rtol=0, atol=1e-12)
    np.testing.assert_allclose(frame_series(store, f"{base}/baseline"), baseline, rtol=0, atol=1e-12)
    assert static_column(store, f"{base}/planned", "SeriesLines:names") == [f"planned/{d}" for d in result.dof_names]
    text = static_column(store, f"{base}/constraints", "TextDocument:text")[0]
    assert "Constraints met by **planned**" in text  # the first PlanResult, not the first method
    assert sum("| velocity |" in line for line in text.splitlines()) == 3 * trial.n_dof
    df = store.reader(index="t", contents=f"{base}/planned").to_pandas()
    assert df["t"].dt.total_seconds().max() == pytest.approx((trial.n_frames - 1) / result.frame_rate, abs=1e-6)


def test_plans_in_a_given_stream_without_a_file(evaluated: tuple[TrialEvaluation, Trial]) -> None:
    rec = make_recording("fpca-plan", "in-memory")
    memory = rec.memory_recording()
    evaluation, trial = evaluated
    assert record_evaluation_trial(evaluation, trial, rec=rec) is None
    rec.flush()
    assert len(memory.drain_as_bytes()) > 5_000


def test_bad_plans_are_refused_with_the_reason(evaluated: tuple[TrialEvaluation, Trial]) -> None:
    evaluation, trial = evaluated
    rec = make_recording("fpca-plan", "refused")
    rec.memory_recording()
    with pytest.raises(InputError, match="at least one plan"):
        record_plans({}, plan_id="x", rec=rec)
    with pytest.raises(InputError, match="reserved"):
        record_plans({"real": trial.data}, plan_id="x", rec=rec)
    with pytest.raises(InputError, match="differ in their DOF count"):
        record_plans({"a": trial.data}, plan_id="x", reference=trial.data[:, :2], rec=rec)
    with pytest.raises(InputError, match=r"expected an array \(n_frames, 3\)"):
        record_plans({"a": trial.data}, plan_id="x", hand_paths={"a": trial.data}, rec=rec)
    with pytest.raises(InputError, match="3 DOF names for 4"):
        record_plans({"a": trial.data}, plan_id="x", dof_names=["a", "b", "c"], rec=rec)
    with pytest.raises(InputError, match="file path or a recording stream"):
        record_plans({"a": trial.data}, plan_id="x")
    with pytest.raises(InputError, match="is not the evaluated trial"):
        record_evaluation_trial(evaluation, trial.with_data(trial.data[:-1]), rec=rec)
