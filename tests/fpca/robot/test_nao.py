"""NAO right arm: forward kinematics, limits, retargeting from Bandai mocap, trajectory export, thesis table 6.1."""

from __future__ import annotations

import json
from pathlib import Path

import numpy as np
import pytest

from fpca.errors import InputError
from fpca.io.arm import BANDAI_LEFT, BANDAI_RIGHT, elbow_flexion
from fpca.io.bvh import BvhMotion, forward_kinematics, read_bvh
from fpca.robot.export import export_trajectory, read_trajectory
from fpca.robot.nao import (
    NAO_JOINT_NAMES,
    NAO_RIGHT,
    THESIS_TABLE_6_1,
    arm_frames,
    check_limits,
    segment_axes,
)
from fpca.robot.nao import forward_kinematics as nao_fk
from fpca.robot.retarget import body_frame, human_arm_directions, nao_angles_from_directions, retarget

HALF_PI = np.pi / 2


def random_poses_within_limits(n: int, seed: int = 0) -> np.ndarray:
    rng = np.random.default_rng(seed)
    return rng.uniform(NAO_RIGHT.lower, NAO_RIGHT.upper, size=(n, 4))


@pytest.fixture(scope="module")
def raises(bandai_dir: Path) -> list[BvhMotion]:
    files = sorted((bandai_dir / "raise-up-right-hand").glob("*.bvh.gz"))[:8]
    assert len(files) == 8
    return [read_bvh(f) for f in files]


# --------------------------------------------------------------------------------------------- kinematics


def test_zero_pose_points_the_arm_straight_forward() -> None:
    p = nao_fk(np.zeros(4))
    np.testing.assert_allclose(p["shoulder"], [0, -98, 100], atol=1e-12)
    np.testing.assert_allclose(p["elbow"], [105, -113, 100], atol=1e-12)
    np.testing.assert_allclose(p["wrist"], [160.95, -113, 100], atol=1e-12)
    np.testing.assert_allclose(p["hand"], [218.7, -113, 87.69], atol=1e-12)


@pytest.mark.parametrize(("q", "elbow", "wrist", "hand"), [
    # pitch +90 deg: the arm hangs down; the hand offset turns with it
    ((HALF_PI, 0, 0, 0), (0, -113, -5), (0, -113, -60.95), (-12.31, -113, -118.7)),
    # roll -90 deg: the arm swings out to the robot's right (-Y)
    ((0, -HALF_PI, 0, 0), (-15, -203, 100), (-15, -258.95, 100), (-15, -316.7, 87.69)),
    # elbow roll +90 deg, arm forward, palm down: the right forearm bends inward, toward the robot's left
    ((0, 0, 0, HALF_PI), (105, -113, 100), (105, -57.05, 100), (105, 0.7, 87.69)),
    # arm down, elbow yaw +90, elbow roll +90: the forearm comes up in front of the body (NAO's rest posture)
    ((HALF_PI, 0, HALF_PI, HALF_PI), (0, -113, -5), (55.95, -113, -5), (113.7, -100.69, -5)),
])
def test_forward_kinematics_matches_hand_computed_poses(q: tuple[float, ...], elbow: tuple[float, ...],
                                                        wrist: tuple[float, ...], hand: tuple[float, ...]) -> None:
    p = nao_fk(np.array(q))
    np.testing.assert_allclose(p["elbow"], elbow, atol=1e-9)
    np.testing.assert_allclose(p["wrist"], wrist, atol=1e-9)
    np.testing.assert_allclose(p["hand"], hand, atol=1e-9)


def test_segment_axes_agree_with_joint_positions() -> None:
    q = random_poses_within_limits(200)
    p = nao_fk(q)
    upper, forearm = segment_axes(q)
    np.testing.assert_allclose(p["wrist"] - p["elbow"], 55.95 * forearm, atol=1e-9)
    shoulder_frame, _ = arm_frames(q)
    # the elbow is 105 mm along the upper-arm axis and 15 mm to the right of it (ElbowOffsetY)
    np.testing.assert_allclose(p["elbow"] - p["shoulder"], 105 * upper - 15 * shoulder_frame[:, :, 1], atol=1e-9)


def test_right_elbow_bends_toward_the_body_midline_and_forward() -> None:
    """Over the whole elbow range with the arm hanging and the elbow yaw at NAO's rest (~1.2 rad), the wrist
    moves forward of the elbow and never to the outside (-Y) by more than the yaw's tilt allows."""
    bend = np.linspace(NAO_RIGHT.lower[3], NAO_RIGHT.upper[3], 50)
    q = np.column_stack([np.full(50, HALF_PI), np.zeros(50), np.full(50, 1.2), bend])
    p = nao_fk(q)
    step = p["wrist"] - p["elbow"]
    assert np.all(step[:, 0] > 0)  # forward
    assert np.all(step[:, 1] > 0)  # inward (toward +Y, the robot's left) because cos(1.2) > 0
    assert np.all(np.diff(step[:, 2]) > 0)  # more bend lifts the forearm


def test_check_limits_names_joint_frame_value_and_bound() -> None:
    q = np.zeros((3, 4))
    q[:, 3] = 0.5
    assert check_limits(q) == []
    q[1, 1] = 0.4  # RShoulderRoll above 0.3142
    q[2, 3] = 0.0  # RElbowRoll below 0.0349
    v = check_limits(q)
    assert [(x.joint, x.frame, x.value, x.limit) for x in v] == [
        ("RShoulderRoll", 1, 0.4, 0.3142), ("RElbowRoll", 2, 0.0, 0.0349)]
    with pytest.raises(InputError, match="shape"):
        check_limits(np.zeros((3, 5)))


# --------------------------------------------------------------------------------------------- retargeting


def test_angles_from_directions_invert_forward_kinematics_within_limits() -> None:
    q = random_poses_within_limits(500, seed=1)
    upper, forearm = segment_axes(q)
    np.testing.assert_allclose(nao_angles_from_directions(upper, forearm), q, atol=1e-9)


def test_angles_from_any_directions_reproduce_them() -> None:
    rng = np.random.default_rng(2)
    upper, forearm = rng.normal(size=(500, 3)), rng.normal(size=(500, 3))
    q = nao_angles_from_directions(3 * upper, forearm)  # lengths do not matter
    got_upper, got_forearm = segment_axes(q)
    np.testing.assert_allclose(got_upper, upper / np.linalg.norm(upper, axis=1, keepdims=True), atol=1e-9)
    np.testing.assert_allclose(got_forearm, forearm / np.linalg.norm(forearm, axis=1, keepdims=True), atol=1e-9)
    assert np.all(q[:, 3] >= 0) and np.all(np.abs(q[:, 1]) <= HALF_PI)


def test_straight_elbow_takes_its_yaw_from_the_neighbouring_frames() -> None:
    q = np.column_stack([np.full(5, 0.3), np.full(5, -0.2), [0.4, 0.5, 0.0, 0.7, 0.8], [0.5, 0.5, 0, 0.5, 0.5]])
    got = nao_angles_from_directions(*segment_axes(q))
    np.testing.assert_allclose(got[:, 2], [0.4, 0.5, 0.6, 0.7, 0.8], atol=1e-9)


def test_bandai_body_frame_faces_where_the_toes_point(raises: list[BvhMotion]) -> None:
    for motion in raises:
        frame = body_frame(motion, BANDAI_RIGHT)
        np.testing.assert_allclose(np.einsum("nij,nik->njk", frame, frame), np.broadcast_to(np.eye(3), frame.shape),
                                   atol=1e-12)
        assert np.allclose(np.linalg.det(frame), 1.0)
        pos = forward_kinematics(motion, ["Foot_R", "Toes_R", "Foot_L", "Toes_L", "Hips", "Head"])
        toes = np.einsum("nji,nj->ni", frame, pos["Toes_R"] - pos["Foot_R"] + pos["Toes_L"] - pos["Foot_L"])
        head = np.einsum("nji,nj->ni", frame, pos["Head"] - pos["Hips"])
        # seen from above (the feet also point down), within ~26 deg of forward
        assert np.all(toes[:, 0] > 0.9 * np.linalg.norm(toes[:, :2], axis=1)), motion.source
        assert np.all(head[:, 2] > 0.9 * np.linalg.norm(head, axis=1))


def test_bandai_raise_goes_from_arm_down_to_arm_up(raises: list[BvhMotion]) -> None:
    for motion in raises:
        upper, _ = human_arm_directions(motion, BANDAI_RIGHT)
        assert upper[0, 2] < -0.8 and upper[-1, 2] < -0.8, motion.source
        assert upper[:, 2].max() > 0.5, motion.source
        assert np.all(upper[:, 1] < 0.3), motion.source  # a right arm stays on the right


def test_nao_reproduces_bandai_arm_directions_where_within_limits(raises: list[BvhMotion]) -> None:
    n_checked = 0
    for motion in raises:
        for upright in (True, False):
            r = retarget(motion, BANDAI_RIGHT, upright=upright)
            upper, forearm = human_arm_directions(motion, BANDAI_RIGHT, upright=upright)
            ok = np.ones(motion.n_frames, dtype=bool)
            ok[r.clipped_frames] = False
            got_upper, got_forearm = segment_axes(r.q)
            np.testing.assert_allclose(got_upper[ok], upper[ok], atol=1e-9)
            np.testing.assert_allclose(got_forearm[ok], forearm[ok], atol=1e-9)
            # NAO's elbow roll is the human elbow flexion of fpca.io.arm
            np.testing.assert_allclose(r.q[ok, 3], elbow_flexion(motion, BANDAI_RIGHT)[ok], atol=1e-9)
            n_checked += int(ok.sum())
    assert n_checked > 300


def test_retargeted_motion_is_within_limits_and_reports_what_was_clipped(raises: list[BvhMotion]) -> None:
    for motion in raises:
        r = retarget(motion, BANDAI_RIGHT)
        assert r.q.shape == (motion.n_frames, 4) and r.frame_rate == pytest.approx(30.0, rel=1e-5)
        assert check_limits(r.q) == []
        changed = np.argwhere(r.q != r.q_unclipped)
        assert sorted({int(f) for f, _ in changed}) == r.clipped_frames.tolist()
        assert len(changed) == len(r.violations)


def test_retargeting_a_left_arm_onto_the_right_arm_is_refused(raises: list[BvhMotion]) -> None:
    with pytest.raises(InputError, match="right human arm"):
        retarget(raises[0], BANDAI_LEFT)


# --------------------------------------------------------------------------------------------- export


@pytest.mark.parametrize("fmt", ["json", "csv"])
def test_exported_trajectory_reads_back_exactly(tmp_path: Path, raises: list[BvhMotion], fmt: str) -> None:
    q = retarget(raises[0], BANDAI_RIGHT).q
    path = export_trajectory(q, 30.0, tmp_path / f"raise.{fmt}", fmt=fmt)
    t, q_back, names = read_trajectory(path)
    assert names == NAO_JOINT_NAMES
    np.testing.assert_array_equal(q_back, q)
    np.testing.assert_array_equal(t, np.arange(len(q)) / 30.0)
    assert [p.name for p in tmp_path.iterdir()] == [path.name]  # no temporary file left behind


def test_json_trajectory_has_the_documented_layout(tmp_path: Path) -> None:
    q = np.tile([1.0, -0.3, 0.2, 0.5], (3, 1))
    doc = json.loads(export_trajectory(q, 50.0, tmp_path / "t.json").read_text())
    assert doc["robot"] == "NAO" and doc["chain"] == "RArm" and doc["units"] == "rad"
    assert doc["joint_names"] == list(NAO_JOINT_NAMES) and doc["frame_rate"] == 50.0
    assert doc["time"] == [0.0, 0.02, 0.04] and doc["positions"] == q.tolist()
    assert doc["limits"]["RShoulderRoll"] == [-1.3265, 0.3142]
    csv_head = export_trajectory(q, 50.0, tmp_path / "t.csv", fmt="csv").read_text().splitlines()[0]
    assert csv_head == "time,RShoulderPitch,RShoulderRoll,RElbowYaw,RElbowRoll"


def test_export_refuses_values_beyond_the_joint_limits(tmp_path: Path) -> None:
    q = np.tile([1.0, -0.3, 0.2, 0.5], (5, 1))
    q[3, 3] = 1.6  # RElbowRoll above 1.5446
    with pytest.raises(InputError, match="RElbowRoll at frame 3") as err:
        export_trajectory(q, 30.0, tmp_path / "t.json")
    assert err.value.field == "RElbowRoll"
    assert not (tmp_path / "t.json").exists()
    with pytest.raises(InputError, match="frame_rate"):
        export_trajectory(q[:2], 0.0, tmp_path / "t.json")
    with pytest.raises(InputError, match="fmt"):
        export_trajectory(q[:2], 30.0, tmp_path / "t.txt", fmt="txt")


@pytest.mark.parametrize(("text", "message"), [
    ("", "empty file"),
    ('{"joint_names": ["a"], "time": [0.0]', "malformed JSON"),
    ('{"joint_names": ["a"], "positions": [[0.0]]}', "missing key 'time'"),
    ('{"joint_names": ["a", "b"], "time": [0.0], "positions": [[0.0]]}', "positions must be 1 rows of 2"),
    ('{"joint_names": ["a"], "time": [0.0, 0.0], "positions": [[0.0], [1.0]]}', "time does not increase"),
    ('{"joint_names": ["a"], "time": ["x"], "positions": [[0.0]]}', "time must be a list of numbers"),
    ("t,a\n0,1\n", "header must be"),
    ("time,a,b\n0,1,2\n0.1,1\n", "row has 2 values"),
    ("time,a\n0,1\n0.1,abc\n", "non-numeric"),
    ("time,a\n0,1\n0.1,nan\n", "non-finite"),
])
def test_malformed_trajectory_files_raise_input_error(tmp_path: Path, text: str, message: str) -> None:
    path = tmp_path / "bad.traj"
    path.write_text(text)
    with pytest.raises(InputError, match=message) as err:
        read_trajectory(path)
    assert err.value.source == str(path)


def test_missing_trajectory_file_raises_input_error(tmp_path: Path) -> None:
    with pytest.raises(InputError, match="file not found"):
        read_trajectory(tmp_path / "none.json")


# --------------------------------------------------------------------------------------------- straightness


# --------------------------------------------------------------------------------------------- thesis task


def test_thesis_table_6_1_poses_are_reachable_and_the_target_is_up() -> None:
    table = THESIS_TABLE_6_1
    assert table["frames"] == {"start": 0, "target": 200, "end": 408} and table["n_frames"] == 409
    poses = table["poses"]
    assert isinstance(poses, dict)
    q = np.array([poses["start"], poses["target"], poses["end"]])
    np.testing.assert_allclose(np.degrees(q[1]), [-25.90, -22.20, 12.60, 26.00], atol=1e-12)
    assert check_limits(q) == []
    hand = nao_fk(q)["hand"]
    start, target, end = hand
    assert target[2] > max(start[2], end[2]) + 250  # mm: the reach lifts the hand ~29 cm
    assert start[2] < 0 and end[2] < 0 and target[2] > 150  # below / above the 100 mm shoulder height
    assert target[0] > 150 and start[0] > 0  # in front of the torso
    assert np.linalg.norm(start - end) < 25  # the reach returns to (nearly) where it began
