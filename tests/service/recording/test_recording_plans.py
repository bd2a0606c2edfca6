"""Plans recorded to an .rrd file and read back: one held-out Bandai trial, every method next to the real one."""

from __future__ import annotations

from pathlib import Path
from typing import Any

import datafusion  # noqa: F401,E402  (rerun-sdk[catalog]: RrdReader reads the .rrd back)
import numpy as np
import pytest
import rerun  # noqa: F401,E402  (a declared dependency: missing means failing, not skipping)
from rerun.chunk import ChunkStore, RrdReader  # noqa: E402

from fpca.datasets.bandai import load_bandai  # noqa: E402
from fpca.errors import InputError  # noqa: E402
from fpca.io.arm import ArmJoints  # noqa: E402
from fpca.io.arm_export import motion_with_arm_dof  # noqa: E402
from fpca.io.bvh import BvhMotion, forward_kinematics  # noqa: E402
from fpca.motion import MotionSet, Trial  # noqa: E402
from fpca.motion_kernels import MotionKernels  # noqa: E402
from fpca.planning.constraints import PlanRequest, PlanResult  # noqa: E402
from fpca.planning.evaluation import TrialEvaluation, evaluate, holdout_split, reach_task  # noqa: E402
from fpca.planning.planner import Planner  # noqa: E402
from fpca.preprocess import length_normalise  # noqa: E402
from fpca.registration.landmarks import hand_positions  # noqa: E402
from fpca.robot import retarget  # noqa: E402
from fpca.robot.nao import forward_kinematics as nao_forward_kinematics  # noqa: E402
from service.recording import make_recording, record_evaluation_trial, record_nao_task, record_plans  # noqa: E402
from tests.service.recording.test_recording import frame_series, static_column  # noqa: E402
from tests.service.recording.test_recording import test_rerun_cli_verifies_the_file as verify_with_rerun_cli  # noqa: E402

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


def dof_series(store: ChunkStore, base: str, quantity: str, method: str, dof_names: tuple[str, ...]) -> np.ndarray:
    """A method's curves (n_frames, n_dof) gathered from its per-DOF entities."""
    return np.concatenate([frame_series(store, f"{base}/{quantity}/{d}/{method}") for d in dof_names], axis=1)


def frame_points(store: ChunkStore, entity: str) -> np.ndarray:
    """One 3D point per frame (a moving hand) as an array (n_frames, 3)."""
    df = store.reader(index="frame", contents=entity).to_pandas().sort_values("frame")
    assert df["frame"].tolist() == list(range(len(df)))
    return np.array([np.asarray(v[0], dtype=np.float64) for v in df[f"{entity}:Points3D:positions"]])


def test_recording_has_every_method_the_real_trial_constraints_and_bodies(
        rrd: Path, evaluated: tuple[TrialEvaluation, Trial]) -> None:
    evaluation, trial = evaluated
    base = base_of(trial)
    methods = list(evaluation.trajectories)
    assert {"optimal", "quintic", "mean"} <= set(methods)
    expected = {f"{base}/{q}/{d}/{m}" for q in ("position", "velocity") for d in trial.dof_names
                for m in [*methods, "real"]}
    expected |= {f"{base}/position/{d}/constraints" for d in trial.dof_names}
    expected |= {f"{base}/constraints", f"{base}/hand", f"{base}/legend"}
    expected |= {f"{base}/hand/{m}" for m in [*methods, "real"]}
    expected |= {f"{base}/hand/{m}/constrained" for m in [*methods, "real"]}
    expected |= {f"{base}/{body}/{m}/{part}" for body, parts in (("skeleton", ("bones", "hand", "hand_path")),
                                                                  ("nao", ("arm", "hand", "hand_path", "torso")))
                 for m in ("optimal", "real") for part in parts}
    paths = set(RrdReader(rrd).store().schema().entity_paths())
    assert expected <= paths, sorted(expected - paths)
    assert RrdReader(rrd).blueprints(), "the default blueprint must be in the file"


def test_recorded_trajectories_and_velocities_equal_the_evaluation_and_the_real_trial(
        store: ChunkStore, evaluated: tuple[TrialEvaluation, Trial]) -> None:
    evaluation, trial = evaluated
    base = base_of(trial)
    optimal = dof_series(store, base, "position", "optimal", trial.dof_names)
    assert optimal.shape == (trial.n_frames, trial.n_dof)
    for method, trajectory in evaluation.trajectories.items():
        np.testing.assert_allclose(dof_series(store, base, "position", method, trial.dof_names), trajectory,
                                   rtol=0, atol=1e-12)
    np.testing.assert_allclose(dof_series(store, base, "position", "real", trial.dof_names), trial.data,
                               rtol=0, atol=1e-12)
    # baselines and the recording carry no analytic derivative: central differences, rad/s (hand computed)
    real_velocity = dof_series(store, base, "velocity", "real", trial.dof_names)
    j = 2
    expected = (trial.data[j + 1] - trial.data[j - 1]) / 2 * trial.frame_rate
    np.testing.assert_allclose(real_velocity[j], expected, rtol=1e-9)
    names = static_column(store, f"{base}/position/{trial.dof_names[0]}/optimal", "SeriesLines:names")
    assert names == ["optimal"]


def test_constraint_targets_are_marked_on_the_curves(store: ChunkStore, evaluated: tuple[TrialEvaluation, Trial]
                                                     ) -> None:
    evaluation, trial = evaluated
    frames = [0, evaluation.via_frame, trial.n_frames - 1]
    for j, dof in enumerate(trial.dof_names):
        entity = f"{base_of(trial)}/position/{dof}/constraints"
        df = store.reader(index="frame", contents=entity).to_pandas().sort_values("frame")
        assert df["frame"].tolist() == frames
        logged = np.array([v[0] for v in df[f"{entity}:Scalars:scalars"]])
        np.testing.assert_allclose(logged, trial.data[frames, j], rtol=0, atol=1e-12)


def test_t_timeline_is_seconds_at_the_trial_frame_rate(store: ChunkStore, evaluated: tuple[TrialEvaluation, Trial]
                                                       ) -> None:
    trial = evaluated[1]
    entity = f"{base_of(trial)}/position/{trial.dof_names[0]}/optimal"
    df = store.reader(index="frame", contents=entity).to_pandas().sort_values("frame")
    seconds = df["t"].dt.total_seconds().to_numpy()
    np.testing.assert_allclose(seconds, np.arange(trial.n_frames) / trial.frame_rate, rtol=0, atol=1e-6)
    phase = df["phase"].dt.total_seconds().to_numpy()
    np.testing.assert_allclose(phase, np.arange(trial.n_frames) / (trial.n_frames - 1), rtol=0, atol=1e-6)


def test_the_skeletons_hand_moves_as_forward_kinematics_says(
        store: ChunkStore, evaluated: tuple[TrialEvaluation, Trial]) -> None:
    evaluation, trial = evaluated
    base = base_of(trial)
    motion = trial.meta["bvh"]
    arm = trial.meta["arm"]
    assert isinstance(motion, BvhMotion) and isinstance(arm, ArmJoints)
    real = frame_points(store, f"{base}/skeleton/real/hand")
    np.testing.assert_allclose(real, forward_kinematics(motion, [arm.hand])[arm.hand], rtol=0, atol=1e-3)  # cm
    planned = motion_with_arm_dof(motion, evaluation.trajectories["optimal"], arm)
    optimal = frame_points(store, f"{base}/skeleton/optimal/hand")
    np.testing.assert_allclose(optimal, forward_kinematics(planned, [arm.hand])[arm.hand], rtol=0, atol=1e-3)
    bones = store.reader(index="frame", contents=f"{base}/skeleton/real/bones").to_pandas()
    assert len(bones) == trial.n_frames
    n_bones = sum(1 for j in motion.skeleton.joints if j.parent >= 0 and any(j.offset))
    assert all(len(row) == n_bones for row in bones[f"{base}/skeleton/real/bones:LineStrips3D:strips"])


def test_naos_hand_follows_the_retargeted_arm(store: ChunkStore, evaluated: tuple[TrialEvaluation, Trial]) -> None:
    _, trial = evaluated
    q = retarget(trial.meta["bvh"], trial.meta["arm"]).q  # type: ignore[arg-type]
    logged = frame_points(store, f"{base_of(trial)}/nao/real/hand")
    np.testing.assert_allclose(logged, nao_forward_kinematics(q)["hand"], rtol=0, atol=1e-2)  # mm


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
    names = result.dof_names
    np.testing.assert_allclose(dof_series(store, base, "position", "planned", names), result.trajectory,
                               rtol=0, atol=1e-12)
    np.testing.assert_allclose(dof_series(store, base, "velocity", "planned", names), result.velocities,
                               rtol=0, atol=1e-12)
    np.testing.assert_allclose(dof_series(store, base, "position", "baseline", names), baseline, rtol=0, atol=1e-12)
    np.testing.assert_allclose(dof_series(store, base, "velocity", "baseline", names), 0.0, rtol=0, atol=1e-12)
    text = static_column(store, f"{base}/constraints", "TextDocument:text")[0]
    assert "Constraints met by **planned**" in text  # the first PlanResult, not the first method
    assert sum("| velocity |" in line for line in text.splitlines()) == 3 * trial.n_dof
    df = store.reader(index="t", contents=f"{base}/position/{names[0]}/planned").to_pandas()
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


def test_nao_task_recording_moves_naos_arm_with_each_plan(split: tuple[MotionSet, MotionSet], tmp_path: Path) -> None:
    from fpca.robot.nao_task import nao_motion_set, plan_thesis_task

    nao_set, _ = nao_motion_set(split[0])
    n = int(np.median([t.n_frames for t in nao_set]))
    kernels = MotionKernels(n_harmonics=8, n_basis=30, n_frames=n).fit(length_normalise(nao_set, n))
    tasks = {objective: plan_thesis_task(kernels.pooled_, objective=objective) for objective in ("velocity", "map")}
    rec = make_recording("fpca-plan", "nao")
    rec.set_log_time_enabled(False)
    out = record_nao_task(tasks, tmp_path / "nao.rrd", rec=rec)
    assert out is not None
    store = RrdReader(out).store().stream().collect()
    base = "/plan/nao_task"
    for objective, task in tasks.items():
        names = task.plan.dof_names
        np.testing.assert_allclose(dof_series(store, base, "position", objective, names), task.plan.trajectory,
                                   rtol=0, atol=1e-12)
        np.testing.assert_allclose(dof_series(store, base, "velocity", objective, names), task.plan.velocities,
                                   rtol=0, atol=1e-12)
        np.testing.assert_allclose(frame_points(store, f"{base}/nao/{objective}/hand"), task.hand, rtol=0,
                                   atol=1e-2)  # mm, float32
    markers = store.reader(index="frame", contents=f"{base}/velocity/RShoulderPitch/constraints").to_pandas()
    assert sorted(markers["frame"]) == sorted(tasks["velocity"].frames)


def test_rerun_cli_verifies_the_plan_file(rrd: Path, tmp_path: Path) -> None:
    verify_with_rerun_cli(rrd, tmp_path)


def eye_of(eye: Any) -> tuple[np.ndarray, np.ndarray]:
    """(position, look target) of a blueprint's ``EyeControls3D``, in its scene units."""
    assert eye.look_target is not None and eye.position is not None
    return (np.asarray(eye.position.as_arrow_array().to_pylist()[0]),
            np.asarray(eye.look_target.as_arrow_array().to_pylist()[0]))


@pytest.mark.parametrize("n_bodies", [1, 2, 5])
def test_the_nao_camera_looks_at_the_middle_of_the_row_from_far_enough_to_see_every_arm(n_bodies: int) -> None:
    # the arms stand 450 mm apart along -Y; the viewer's own default eye cut them off (screenshots)
    from service.recording.body import NAO_SPACING_MM, nao_eye

    position, target = eye_of(nao_eye(n_bodies))
    row = (n_bodies - 1) * NAO_SPACING_MM
    assert target[1] == pytest.approx(-row / 2)
    # half the row plus an arm's reach (~300 mm) fits in a 60 degree field of view from this distance
    distance = float(np.linalg.norm(position - target))
    assert distance * np.tan(np.radians(30)) >= row / 2 + 300.0
    assert position[0] > 0 and position[2] > target[2]  # in front of the robots and above them


def test_cli_plan_with_a_reference_records_the_plan_beside_its_baselines_and_the_recorded_motion(
        split: tuple[MotionSet, MotionSet], data_root: Path, tmp_path: Path) -> None:
    import subprocess
    import sys

    from fpca.kernel_set import KernelSet
    from fpca.planning.baselines import baseline
    from tests.service.recording.test_recording import rgba
    from tests.support.paths import PROJECT_ROOT

    train, test = split
    trial = test[0]
    n = int(np.median([t.n_frames for t in train]))
    ks_dir = KernelSet.from_estimator(MotionKernels(n_harmonics=20, n_basis=30, n_frames=n)
                                      .fit(length_normalise(train, n))).save(tmp_path / "ks")
    task = reach_task(trial)
    start, via, end = (",".join(repr(float(v)) for v in pose) for pose in task.poses)
    bvh = next(data_root.rglob(f"{trial.name}.bvh*"))
    rrd = tmp_path / "plan.rrd"
    done = subprocess.run([sys.executable, "-m", "service.cli", "plan", str(ks_dir), "--class", STYLE,
                           "--n-frames", str(trial.n_frames), "--frame-rate", str(trial.frame_rate),
                           f"--start={start}", f"--via={task.frames[1]}:{via}", f"--end={end}", "--zero-velocity",
                           "--reference", str(bvh), "--rerun", str(rrd), "--json"],
                          cwd=PROJECT_ROOT, capture_output=True, text=True, timeout=300, check=False)
    assert done.returncode == 0, done.stderr
    store = RrdReader(rrd).store().stream().collect()
    base = f"/plan/{STYLE}"
    names = trial.dof_names
    np.testing.assert_allclose(dof_series(store, base, "position", "real", names), trial.data, rtol=0, atol=1e-6)
    quintic = baseline("quintic", list(task.frames), task.poses, trial.n_frames)
    np.testing.assert_allclose(dof_series(store, base, "position", "quintic", names), quintic, rtol=0, atol=1e-9)
    mean = KernelSet.load(ks_dir)[STYLE].mean_trajectory(np.linspace(0.0, 1.0, trial.n_frames))
    np.testing.assert_allclose(dof_series(store, base, "position", "mean", names), mean, rtol=0, atol=1e-9)
    promp = dof_series(store, base, "position", "promp", names)  # conditioned on the task's poses
    np.testing.assert_allclose(promp[list(task.frames)], task.poses, rtol=0, atol=1e-3)
    real_hand = hand_positions(trial)
    assert real_hand is not None
    np.testing.assert_allclose(strip_points(store, f"{base}/hand/real"), real_hand, rtol=0, atol=1e-4)
    for method in ("plan", "quintic", "promp", "mean"):
        assert strip_points(store, f"{base}/hand/{method}").shape == (trial.n_frames, 3)
    paths = store.schema().entity_paths()
    assert f"{base}/skeleton/real/bones" in paths and f"{base}/skeleton/plan/bones" in paths
    labels = static_column(store, f"{base}/legend", "Points2D:labels")
    colours = dict(zip(labels, static_column(store, f"{base}/legend", "Points2D:colors"), strict=True))
    assert colours["real"] == rgba((0, 0, 0))  # the recorded motion: black
    methods = [m for m in labels if m != "constraint target"]
    assert len({colours[m] for m in methods}) == len(methods)  # every method its own colour


def test_live_plan_history_titles_each_plan_keeps_the_last_ones_as_tabs_and_logs_all_on_every_timeline(
        split: tuple[MotionSet, MotionSet], tmp_path: Path) -> None:
    from datetime import UTC, datetime

    from service.recording import LivePlanHistory

    train, test = split
    trial = test[0]
    n = int(np.median([t.n_frames for t in train]))
    kernels = MotionKernels(n_harmonics=20, n_basis=30, n_frames=n).fit(length_normalise(train, n)).classes_[STYLE]
    result = Planner(kernels).plan(PlanRequest(trial.n_frames, reach_task(trial).constraints,
                                               frame_rate=trial.frame_rate, score_bounds=False))
    rec = make_recording("fpca-service", "live-history")
    rec.set_log_time_enabled(False)
    rec.save(tmp_path / "live.rrd")
    history = LivePlanHistory(keep=2)
    for i in range(3):
        history.log(rec, result, f"default@1/{STYLE}", kernels, at=datetime(2026, 12, 22, 4, 0, i, tzinfo=UTC))
    rec.flush()
    rec.disconnect()
    titles = [f"#{i} default@1/{STYLE} 04:00:0{i - 1} UTC" for i in (1, 2, 3)]
    root: Any = history.blueprint().root_container  # the last 2 as tabs, newest first
    assert [str(c.name) for c in root.contents[0].contents] == titles[:0:-1]
    store = RrdReader(tmp_path / "live.rrd").store().stream().collect()
    for title in titles:  # every plan keeps its entities: a history, not a replacement
        base = "/plan/" + rerun.escape_entity_path_part(title)
        np.testing.assert_allclose(frame_series(store, f"{base}/position/{trial.dof_names[0]}/plan")[:, 0],
                                   result.trajectory[:, 0], rtol=0, atol=1e-12)
        assert frame_series(store, f"{base}/position/{trial.dof_names[0]}/quintic").shape == (trial.n_frames, 1)
    rows = store.reader(index="plan", contents="/plans").to_pandas().sort_values("plan")
    texts = [v[0] for v in rows["/plans:TextLog:text"]]
    assert rows["plan"].tolist() == [1, 2, 3]
    assert all(t.startswith(f"{title}: ") for t, title in zip(texts, titles, strict=True))
    for timeline in ("t", "frame"):  # and at the start of the plots' timelines, so it shows whichever is on
        at = store.reader(index=timeline, contents="/plans").to_pandas()  # one row per time: the newest
        assert len(at) == 1 and at.iloc[0]["/plans:TextLog:text"][0].startswith(f"{titles[-1]}: ")


def test_every_method_has_a_colour_of_its_own_and_promp_is_not_maps_orange() -> None:
    import colorsys

    from service.recording.stream import BLACK, METHOD_COLOURS

    plan_aliases = {"plan", "optimal", "velocity"}  # one curve under three names: the plan
    own = {m: c for m, c in METHOD_COLOURS.items() if m not in plan_aliases - {"plan"}}
    assert len(set(own.values())) == len(own), "two methods share a colour"
    assert METHOD_COLOURS["real"] == BLACK  # the recorded motion: thick black

    def hue(c: tuple[int, int, int]) -> float:
        return 360 * colorsys.rgb_to_hsv(*(v / 255 for v in c))[0]

    apart = abs(hue(METHOD_COLOURS["promp"]) - hue(METHOD_COLOURS["map"]))
    assert min(apart, 360 - apart) >= 60  # the gold ProMP looked like map's orange (issue 21)


def test_bodies_stand_a_spacing_apart_and_hand_paths_are_drawn_in_cm(
        store: ChunkStore, evaluated: tuple[TrialEvaluation, Trial]) -> None:
    """log_trial_bodies: body i's root starts at X = i * spacing (its docstring); the hand paths' radii are
    scene units (cm; a negative radius would be UI points in Rerun), the constrained frames' dots 2.5 x as big."""
    from service.recording.body import POSTURE_SPACING_CM
    from service.recording.plans import HAND_RADIUS_CM

    evaluation, trial = evaluated
    base = base_of(trial)
    shifts = [np.asarray(static_column(store, f"{base}/skeleton/{m}", "Transform3D:translation"))[0]
              for m in ("optimal", "real")]  # the first and the second body
    np.testing.assert_allclose(shifts[1] - shifts[0], [POSTURE_SPACING_CM, 0.0, 0.0], rtol=0, atol=1e-4)
    for method in (*evaluation.trajectories, "real"):
        assert static_column(store, f"{base}/hand/{method}", "LineStrips3D:radii") == [pytest.approx(HAND_RADIUS_CM)]
        dots = static_column(store, f"{base}/hand/{method}/constrained", "Points3D:radii")
        assert dots == [pytest.approx(2.5 * HAND_RADIUS_CM)] and HAND_RADIUS_CM > 0


@pytest.mark.parametrize("n_postures", [1, 4, 6])
def test_the_posture_camera_looks_at_the_middle_of_the_row_of_postures(n_postures: int) -> None:
    from service.recording.body import POSTURE_SPACING_CM, posture_eye

    position, target = eye_of(posture_eye(n_postures))
    assert target[0] == pytest.approx(np.mean([k * POSTURE_SPACING_CM for k in range(n_postures)]))  # transforms
    distance = float(np.linalg.norm(position - target))
    half_row = (n_postures - 1) * POSTURE_SPACING_CM / 2
    assert distance * np.tan(np.radians(30)) >= half_row + 100.0  # the outer arms at 2 sd stay in view
    assert position[2] > 0 and position[1] > target[1]  # in front of the row, above its middle


@pytest.mark.parametrize("n_bodies", [1, 2, 5])
def test_the_nao_camera_stands_to_the_robots_right_no_farther_than_the_row_needs(n_bodies: int) -> None:
    """NAO's frame: X forward, Y left, Z up; the docstring's camera stands in front, to the robot's right (-Y of the
    middle) and above, at the distance a 60 degree view needs for half the row and an arm's reach (350 mm), or
    800 mm for a short row."""
    from service.recording.body import NAO_SPACING_MM, nao_eye

    position, target = eye_of(nao_eye(n_bodies))
    needed = max(800.0, ((n_bodies - 1) * NAO_SPACING_MM / 2 + 350.0) / np.tan(np.radians(30)))
    assert position[0] == pytest.approx(needed) and position[1] < target[1]


def test_postures_on_the_skeleton_are_the_mean_and_plus_minus_two_sd_along_each_posture(
        split: tuple[MotionSet, MotionSet], monkeypatch: pytest.MonkeyPatch) -> None:
    """The arm poses log_posture_skeletons puts on the skeleton, per posture k: the mean, mean + 2 sd_k p_k and
    mean - 2 sd_k p_k (sd_k = sqrt of the posture's explained variance; p_k its unit direction), as its title says."""
    from fpca.io.arm_export import motion_with_arm_dof as real
    from fpca.postures import PrincipalPostures
    from service.recording import body

    train = split[0]
    postures = PrincipalPostures().fit(np.concatenate([t.data for t in train]))
    posed: list[np.ndarray] = []

    def recording(motion: Any, dof: np.ndarray, arm: Any) -> Any:
        posed.append(np.asarray(dof)[0].copy())
        return real(motion, dof, arm)

    monkeypatch.setattr("service.recording.body.motion_with_arm_dof", recording)
    rec = make_recording("fpca-plan", "test-postures")
    body.log_posture_skeletons(rec, "/postures", postures, train[0])
    mean = postures.mean_posture_
    expected = []
    for direction, variance in zip(postures.postures_, postures.explained_variance_, strict=True):
        sd = np.sqrt(variance)
        expected += [mean, mean + 2 * sd * direction, mean - 2 * sd * direction]
    np.testing.assert_allclose(np.asarray(posed), np.asarray(expected), rtol=0, atol=1e-12)


def test_a_hand_path_shorter_than_the_plan_marks_only_the_constraints_it_reaches(
        evaluated: tuple[TrialEvaluation, Trial], tmp_path: Path) -> None:
    """record_plans takes the caller's hand paths as they are (any number of points): a constrained frame past a
    path's last point gets no dot on it (the end constraint of a path one point short), the others do."""
    from service.recording.plans import _position_residuals

    evaluation, trial = evaluated
    hand = hand_positions(trial)
    assert hand is not None
    optimal = evaluation.trajectories["optimal"]
    residuals = _position_residuals(trial, optimal)  # start, via and end of the trial's reach task
    frames = sorted({int(r.frame) for r in residuals})
    assert frames[-1] == trial.n_frames - 1 and len(frames) == 3
    rrd = record_plans({"optimal": optimal}, plan_id="short", hand_paths={"optimal": hand[:-1]}, residuals=residuals,
                       frame_rate=trial.frame_rate, path=tmp_path / "short.rrd")
    assert rrd is not None
    store = RrdReader(rrd).store().stream().collect()
    dots = static_column(store, "/plan/short/hand/optimal/constrained", "Points3D:positions")
    np.testing.assert_allclose(dots, hand[frames[:-1]], rtol=0, atol=1e-3)  # every position constraint but the end's


_UNDER_A_FILE_SIZE_LIMIT = """
import resource, signal, sys
from pathlib import Path
signal.signal(signal.SIGXFSZ, signal.SIG_IGN)
resource.setrlimit(resource.RLIMIT_FSIZE, (160_000, 160_000))  # a disk with 160 KB of room for each file
from fpca.datasets.bandai import load_bandai
from fpca.kernel_build import build_kernel_set
from fpca.planning import ClassPlanner, PlanRequest
from fpca.planning.evaluation import reach_task
from service.recording import plan_recording_bytes
ms = load_bandai(Path(sys.argv[1]), styles=["normal"])
ks = build_kernel_set(ms)
task = reach_task(ms[0])
result = ClassPlanner.of(ks, "normal").plan(PlanRequest(ms[0].n_frames, task.constraints, frame_rate=30.0))
print(*(len(plan_recording_bytes(result, "full", kernels=ks["normal"])) for _ in range(3)))
"""


def test_a_plans_recording_is_encoded_in_memory_and_never_waits_on_a_full_disk(data_root: Path) -> None:
    """plan_recording_bytes writes no file: under a file-size limit far below the recording's size (as on a full
    disk, where Rerun's file writer stopped and its next flush waited forever) it returns the whole recording, each
    time; storing it is what fails then (507, tests/service/store/test_store_faults.py)."""
    import subprocess
    import sys

    from tests.support.paths import PROJECT_ROOT

    done = subprocess.run([sys.executable, "-c", _UNDER_A_FILE_SIZE_LIMIT, str(data_root)], capture_output=True,
                          text=True, timeout=300, cwd=PROJECT_ROOT)
    assert done.returncode == 0, done.stderr[-2000:]
    sizes = [int(n) for n in done.stdout.split()]
    assert len(sizes) == 3 and min(sizes) > 160_000, sizes  # (ids and times differ by a few bytes)
