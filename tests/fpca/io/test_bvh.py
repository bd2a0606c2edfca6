"""BVH reading, forward kinematics, the arm's 4 DOF, and writing back, on the real Bandai recordings."""

from __future__ import annotations

import dataclasses
import gzip
from pathlib import Path

import bvhio  # a declared test dependency (the peers extra): missing, the tests fail instead of skipping
import numpy as np
import pytest
from scipy.spatial.transform import Rotation

from fpca.datasets.bandai import list_bandai, load_bandai
from fpca.errors import InputError
from fpca.io import bvh
from fpca.io.arm import (
    BANDAI_RIGHT,
    ArmJoints,
    ArmSelection,
    arm_dof,
    choose_shoulder_order,
    read_arm_trial,
    resolve_arm,
    vertical_axis,
)
from fpca.io.bvh import forward_kinematics, parse_bvh, read_bvh, write_bvh
from tests.support.paths import DATA_DIR, MALFORMED_DIR

SMALL = DATA_DIR / "small_arm.bvh"


@pytest.fixture(scope="module")
def raise_files(data_root: Path) -> list[Path]:
    return [f.path for f in list_bandai(data_root, "raise-up-right-hand")]


@pytest.fixture(scope="module")
def wave_files(data_root: Path) -> list[Path]:
    return [f.path for f in list_bandai(data_root, "wave-right-hand")]


def test_bvh_and_bvh_gz_give_identical_arrays(raise_files: list[Path], tmp_path: Path) -> None:
    gz = raise_files[0]
    plain = tmp_path / gz.name.removesuffix(".gz")
    plain.write_bytes(gzip.decompress(gz.read_bytes()))
    a, b = read_bvh(gz), read_bvh(plain)
    assert a.skeleton == b.skeleton
    np.testing.assert_array_equal(a.frames, b.frames)
    np.testing.assert_array_equal(read_arm_trial(str(gz)).data, read_arm_trial(str(plain)).data)


def test_bandai_skeleton_and_motion_are_parsed_fully(raise_files: list[Path]) -> None:
    m = read_bvh(raise_files[0])
    text = gzip.decompress(raise_files[0].read_bytes()).decode()
    header, motion = text.split("MOTION", 1)
    declared = sum(int(line.split()[1]) for line in header.splitlines() if line.strip().startswith("CHANNELS"))
    n_frames = int(next(line for line in motion.splitlines() if line.startswith("Frames:")).split()[1])
    rows = [line for line in motion.splitlines()[3:] if line.strip()]
    assert len(m.skeleton.joints) == 22 and m.skeleton.n_channels == declared == 132
    assert m.n_frames == n_frames == len(rows) and m.frames.shape == (n_frames, 132)
    np.testing.assert_allclose(m.frames[[0, -1]], [[float(v) for v in rows[i].split()] for i in (0, -1)], rtol=0,
                               atol=1e-12)
    assert m.frame_rate == pytest.approx(30.0, rel=1e-5)
    assert m.skeleton.joints[m.skeleton.index("UpperArm_R")].rotation_order == "ZXY"
    assert m.skeleton.chain(m.skeleton.index("Hand_R"))[-5:] == tuple(
        m.skeleton.index(n) for n in ("Chest", "Shoulder_R", "UpperArm_R", "LowerArm_R", "Hand_R"))


def test_bandai_is_y_up_and_the_hand_rises(raise_files: list[Path]) -> None:
    m = read_bvh(raise_files[0])
    assert vertical_axis(m) == 1
    hand = forward_kinematics(m, ["Hand_R"])["Hand_R"]
    # Measured: the hand rises from about 83 cm to about 180 cm during a raise.
    assert 70 < hand[0, 1] < 100 and 165 < hand[:, 1].max() < 195


def test_z_up_skeleton_is_detected() -> None:
    text = SMALL.read_text()
    # Rotate the rest pose: swap Y and Z of every OFFSET, which makes the skeleton Z-up.
    lines = []
    for line in text.splitlines():
        parts = line.split()
        if parts and parts[0] == "OFFSET":
            x, y, z = parts[1:]
            line = line.replace(" ".join(parts), f"OFFSET {x} {z} {y}")
        lines.append(line)
    z_up = parse_bvh("\n".join(lines).replace("0 90 0 0 0 0", "0 0 90 0 0 0"))
    assert vertical_axis(z_up) == 2
    assert vertical_axis(parse_bvh(text)) == 1


def test_our_joint_rotations_and_positions_agree_with_bvhio(raise_files: list[Path], tmp_path: Path) -> None:
    for gz in raise_files[:: len(raise_files) // 4][:4]:
        plain = tmp_path / gz.name.removesuffix(".gz")
        plain.write_bytes(gzip.decompress(gz.read_bytes()))
        ours = read_bvh(plain)
        container = bvhio.readAsBvh(str(plain))
        joints = {}
        stack = [container.Root]
        while stack:
            j = stack.pop()
            joints[j.Name] = j
            stack.extend(j.Children)
        for name in ("UpperArm_R", "LowerArm_R", "Shoulder_R", "Hips"):
            theirs = np.array([[k.Rotation.x, k.Rotation.y, k.Rotation.z, k.Rotation.w]
                               for k in joints[name].Keyframes])
            angle = (Rotation.from_quat(theirs).inv() * ours.local_rotations(name)).magnitude()
            assert np.max(angle) < 1e-5, name  # bvhio stores float32 quaternions
        hierarchy = bvhio.readAsHierarchy(str(plain))
        hand = hierarchy.filter("Hand_R")[0]
        our_hand = forward_kinematics(ours, ["Hand_R"])["Hand_R"]
        for f in range(0, ours.n_frames, max(1, ours.n_frames // 5)):
            hierarchy.loadPose(f)
            p = hand.PositionWorld
            np.testing.assert_allclose([p.x, p.y, p.z], our_hand[f], atol=1e-3)  # cm


def _shoulder_steps(motion_files: list[Path], order: str) -> tuple[float, float]:
    """Worst ratio of Euler-angle step to true rotation step, and worst Euler step (deg)."""
    worst_ratio = worst_step = 0.0
    for path in motion_files:
        r = read_bvh(path).local_rotations("UpperArm_R")
        true_step = (r[1:] * r[:-1].inv()).magnitude()
        euler = np.unwrap(r.as_euler(order), axis=0)
        step = np.abs(np.diff(euler, axis=0)).max(axis=1)
        worst_ratio = max(worst_ratio, float(np.max(step / np.maximum(true_step, np.radians(0.5)))))
        worst_step = max(worst_step, float(np.degrees(step.max())))
    return worst_ratio, worst_step


def test_shoulder_parameterisation_is_continuous_on_every_raise(raise_files: list[Path]) -> None:
    ratio, _ = _shoulder_steps(raise_files, BANDAI_RIGHT.shoulder_order)
    # No Euler angle moves more than 1.6x the arm's true rotation between frames (1.49 measured) ...
    assert ratio < 1.6
    # ... whereas the raw channel order (ZXY) passes near gimbal lock and jumps ~5x the true step.
    raw_ratio, raw_step = _shoulder_steps(raise_files, "ZXY")
    assert raw_ratio > 4 and raw_step > 40


def test_shoulder_parameterisation_is_continuous_on_every_wave(wave_files: list[Path]) -> None:
    ratio, _ = _shoulder_steps(wave_files, BANDAI_RIGHT.shoulder_order)
    assert ratio < 3.0  # 2.88 measured; the raw order reaches 6.5


def test_choose_shoulder_order_avoids_gimbal_lock(raise_files: list[Path]) -> None:
    rots = [read_bvh(p).local_rotations("UpperArm_R") for p in raise_files[::10]]
    assert choose_shoulder_order(rots) == "XYZ"


def test_elbow_angle_matches_segment_positions(raise_files: list[Path]) -> None:
    m = read_bvh(raise_files[3])
    pos = forward_kinematics(m, ["UpperArm_R", "LowerArm_R", "Hand_R"])
    upper = pos["LowerArm_R"] - pos["UpperArm_R"]
    fore = pos["Hand_R"] - pos["LowerArm_R"]
    cos = np.einsum("ij,ij->i", upper, fore) / np.linalg.norm(upper, axis=1) / np.linalg.norm(fore, axis=1)
    np.testing.assert_allclose(arm_dof(m)[:, 3], np.arccos(np.clip(cos, -1, 1)), atol=1e-7)


def test_arm_dof_of_the_whole_raise_set_are_in_a_human_range(data_root: Path) -> None:
    ms = load_bandai(data_root, "raise-up-right-hand")
    assert len(ms) == 371 and set(ms.labels) == {
        "active", "elderly", "exhausted", "feminine", "masculine", "normal", "youthful"}
    elbow = np.degrees(np.concatenate([t.data[:, 3] for t in ms]))
    assert 0 <= elbow.min() < 10 and 120 < elbow.max() < 150  # measured about 3-139 deg
    assert ms.units == ("rad",) * 4


def test_three_channel_joints_in_any_order_follow_intrinsic_euler() -> None:
    m = parse_bvh(SMALL.read_text().replace(
        "JOINT Chest\n\t{\n\t\tOFFSET 0.0 20.0 0.0\n\t\tCHANNELS 3 Zrotation Xrotation Yrotation",
        "JOINT Chest\n\t{\n\t\tOFFSET 0.0 20.0 0.0\n\t\tCHANNELS 3 Yrotation Xrotation Zrotation"))
    assert m.skeleton.joints[1].rotation_order == "YXZ"
    frames = np.array(m.frames)
    frames[:, 6:9] = [30.0, -20.0, 10.0]  # Chest: Y, X, Z
    m = m.with_frames(frames)
    chest_r = Rotation.from_euler("y", 30, degrees=True) * Rotation.from_euler("x", -20, degrees=True) \
        * Rotation.from_euler("z", 10, degrees=True)
    root_r = m.local_rotations(0)
    head = forward_kinematics(m, ["Head"])["Head"]
    expected = m.frames[:, :3] + root_r.apply([0, 20, 0]) + (root_r * chest_r).apply([0, 15, 0])
    np.testing.assert_allclose(head, expected, atol=1e-12)


def test_written_bvh_reads_back_identically(raise_files: list[Path], tmp_path: Path) -> None:
    m = read_bvh(raise_files[5])
    for name in ("copy.bvh", "copy.bvh.gz"):
        back = read_bvh(write_bvh(m, tmp_path / name, precision=6))
        assert back.skeleton == m.skeleton
        np.testing.assert_allclose(back.frames, m.frames, atol=5e-7)


def test_configurable_arm_joint_names() -> None:
    text = SMALL.read_text()
    for old, new in (("Shoulder_R", "RShoulder"), ("UpperArm_R", "RArm"), ("LowerArm_R", "RForeArm"),
                     ("Hand_R", "RHand")):
        text = text.replace(old, new)
    m = parse_bvh(text, source="renamed.bvh")
    with pytest.raises(InputError, match="renamed.bvh.*arm joint missing"):
        resolve_arm(m, "bandai")
    arm = ArmJoints("RShoulder", "RArm", "RForeArm", "RHand")
    assert resolve_arm(m).joints == arm.joints  # found by the skeleton (tests/fpca/io/test_rigs.py: other rigs)
    assert resolve_arm(m, "rshoulder,rarm,rforearm,rhand") == arm  # names given, case ignored
    renamed = arm_dof(m, arm)
    np.testing.assert_allclose(renamed, arm_dof(parse_bvh(SMALL.read_text())))
    # and those are the arm's angles: the elbow's is the angle between the segments' positions
    pos = forward_kinematics(m, ["RArm", "RForeArm", "RHand"])
    upper, fore = pos["RForeArm"] - pos["RArm"], pos["RHand"] - pos["RForeArm"]
    cos = np.einsum("ij,ij->i", upper, fore) / np.linalg.norm(upper, axis=1) / np.linalg.norm(fore, axis=1)
    np.testing.assert_allclose(renamed[:, 3], np.arccos(np.clip(cos, -1, 1)), atol=1e-7)
    assert np.ptp(renamed, axis=0).min() > 0.01  # every DOF moves in the small file


MALFORMED = {
    "truncated_hierarchy.bvh": "line 30: unexpected end of hierarchy",
    "truncated_frames.bvh": "truncated: header says 5 frames, found 3",
    "missing_motion.bvh": "no MOTION section",
    "wrong_channel_count.bvh": "line 9: joint 'Chest' declares 4 channels but lists 3",
    "missing_arm_joint.bvh": "arm joint missing: .*lacks LowerArm_R",
    "nan_values.bvh": "line 47: non-finite value nan in UpperArm_R.Zrotation",
    "short_frame_row.bvh": "line 47: frame has 20 values, the hierarchy declares 24 channels",
    "non_numeric_value.bvh": "line 47: non-numeric value",
    "empty.bvh": "empty file",
    "corrupt.bvh.gz": "cannot read as BVH text",
}


@pytest.mark.parametrize("name", sorted(MALFORMED))
def test_malformed_bvh_gives_our_error_naming_file_and_problem(name: str) -> None:
    path = MALFORMED_DIR / name
    with pytest.raises(InputError, match=MALFORMED[name]) as info:
        read_arm_trial(str(path), "bandai" if name == "missing_arm_joint.bvh" else None)
    assert name in str(info.value)


def test_missing_file_is_an_input_error(tmp_path: Path) -> None:
    with pytest.raises(InputError, match="file not found"):
        read_bvh(tmp_path / "nope.bvh")


def test_an_empty_file_is_an_error_on_its_first_line() -> None:
    with pytest.raises(InputError) as info:
        parse_bvh("", source="empty.bvh")
    assert info.value.line == 1 and "empty.bvh" in str(info.value)


def test_a_joint_name_with_spaces_is_read_whole_when_its_brace_shares_the_line() -> None:
    text = SMALL.read_text().replace("JOINT Shoulder_R", "JOINT Bip01 R Clavicle", 1)
    lines = text.splitlines()
    at = next(i for i, line in enumerate(lines) if "Bip01 R Clavicle" in line)
    assert lines[at + 1].strip() == "{"
    lines[at] += " {"  # the brace moved up onto the name's line
    del lines[at + 1]
    m = parse_bvh("\n".join(lines), source="spaces.bvh")
    assert "Bip01 R Clavicle" in m.skeleton.names


def test_a_file_that_starts_at_motion_is_an_error_on_its_first_line() -> None:
    with pytest.raises(InputError, match="line 1: unexpected end of hierarchy while reading 'HIERARCHY'") as info:
        parse_bvh("MOTION\nFrames: 1\nFrame Time: 0.1\n0 0 0\n", source="headless.bvh")
    assert info.value.line == 1


def test_a_channel_list_longer_than_any_joint_is_cut_one_past_the_maximum() -> None:
    # a joint has at most 6 channels: reading stops at the 7th name, so a list that lies (100,000 names) costs
    # 7 tokens and the error says what was declared and what was seen, on the CHANNELS line
    text = SMALL.read_text()
    at = text.index("CHANNELS 6")
    line = text.count("\n", 0, at) + 1
    end = text.index("\n", at)
    lying = text[:at] + "CHANNELS 6 " + " ".join(["Xrotation"] * 100_000) + text[end:]
    with pytest.raises(InputError, match=r"declares 6 channels but lists 7 \(Xrotation( Xrotation){6}\)") as info:
        parse_bvh(lying, source="lying.bvh")
    assert info.value.line == line


def test_a_file_one_byte_over_the_size_limit_is_refused_and_one_at_it_is_read(
    tmp_path: Path, monkeypatch: pytest.MonkeyPatch
) -> None:
    # the limit is "at most MAX_FILE_BYTES": a file of exactly that size is read, one byte more is an error
    path = tmp_path / "small.bvh"
    path.write_bytes(SMALL.read_bytes())
    size = path.stat().st_size
    monkeypatch.setattr(bvh, "MAX_FILE_BYTES", size)
    assert read_bvh(path).n_frames == parse_bvh(SMALL.read_text()).n_frames
    monkeypatch.setattr(bvh, "MAX_FILE_BYTES", size - 1)
    with pytest.raises(InputError, match=f"file larger than the limit of {size - 1} bytes"):
        read_bvh(path)


def test_an_unexpected_word_in_a_long_named_joint_quotes_the_name_cut_to_40_characters() -> None:
    # every message of the reader quotes at most 40 characters of the file's text
    name = "J" * 60
    text = SMALL.read_text().replace("JOINT Chest", f"JOINT {name}", 1).replace("JOINT Shoulder_R", "BOGUS", 1)
    with pytest.raises(InputError, match=f"unexpected 'BOGUS' in joint '{'J' * 40}'$"):
        parse_bvh(text, source="long.bvh")


def test_a_hierarchy_without_channels_is_an_error_on_the_motion_line() -> None:
    # one frame row with a value but not a single channel declared: the hierarchy is what is wrong
    text = "HIERARCHY\nROOT Hips\n{\n  OFFSET 0 0 0\n  CHANNELS 0\n  End Site\n  {\n    OFFSET 0 1 0\n  }\n}\n" \
           "MOTION\nFrames: 1\nFrame Time: 0.1\n0\n"
    with pytest.raises(InputError, match="the hierarchy declares no channels") as info:
        parse_bvh(text, source="still.bvh")
    assert info.value.line == 11


def test_an_arm_selection_cannot_be_changed_after_its_checks() -> None:
    # __post_init__ validates side and unit once; a frozen dataclass keeps that check true for the object's life
    sel = ArmSelection(side="left")
    with pytest.raises(dataclasses.FrozenInstanceError):
        sel.side = "up"  # type: ignore[misc]
    assert sel.side == "left"
