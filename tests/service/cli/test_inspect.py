"""``fpca inspect``: what the project makes of a recording, as text, JSON and a DOF CSV."""

from __future__ import annotations

import csv
import json
from pathlib import Path
from typing import Any

import numpy as np
import pytest

from fpca.datasets.bandai import list_bandai
from fpca.io.bvh import format_bvh, read_bvh
from fpca.io.inspection import MAX_LISTED, _jumps, inspect_recording
from service.cli import main
from tests.support.paths import RIGS_DIR as RIGS


def inspect_json(argv: list[str], capsys: pytest.CaptureFixture[str]) -> dict[str, Any]:  # the JSON report
    assert main(["inspect", *argv, "--json"]) == 0
    return dict(json.loads(capsys.readouterr().out))


def test_inspect_a_real_bandai_raise(data_root: Path, tmp_path: Path, capsys: pytest.CaptureFixture[str]) -> None:
    path = list_bandai(data_root, "raise-up-right-hand", styles=["normal"])[0].path
    out = tmp_path / "dof.csv"
    report = inspect_json([str(path), "--out", str(out)], capsys)
    assert report["arm"] == {"shoulder": "Shoulder_R", "upper_arm": "UpperArm_R", "forearm": "LowerArm_R",
                             "hand": "Hand_R"}
    assert (report["side"], report["up_axis"], report["unit"], report["found_by"]) == ("right", "Y", "cm", "geometry")
    motion = read_bvh(path)
    assert report["frame_rate"] == pytest.approx(30.0, rel=1e-5) and report["n_frames"] == motion.n_frames
    assert report["dof_names"] == ["shoulder_x_right", "shoulder_y_right", "shoulder_z_right", "elbow_flexion_right"]
    assert report["upper_arm_cm"] == pytest.approx(24.33, abs=0.01)  # the data's README: 24.3 cm
    assert report["forearm_cm"] == pytest.approx(22.29, abs=0.01)  # 22.3 cm
    with out.open() as fh:
        rows = list(csv.reader(fh))
    assert rows[0] == ["frame", *report["dof_names"]]
    values = np.array([[float(v) for v in r] for r in rows[1:]])
    assert values.shape == (motion.n_frames, 5) and list(values[:, 0]) == list(range(motion.n_frames))
    np.testing.assert_allclose(values[:, 1:].min(axis=0), report["dof_min"], atol=1e-8)
    np.testing.assert_allclose(values[:, 1:].max(axis=0), report["dof_max"], atol=1e-8)
    # the elbow angle from the recorded joint positions (independent of the DOF code)
    from fpca.io.bvh import forward_kinematics

    pos = forward_kinematics(motion, ["UpperArm_R", "LowerArm_R", "Hand_R"])
    upper, fore = pos["LowerArm_R"] - pos["UpperArm_R"], pos["Hand_R"] - pos["LowerArm_R"]
    cos = np.einsum("ij,ij->i", upper, fore) / np.linalg.norm(upper, axis=1) / np.linalg.norm(fore, axis=1)
    np.testing.assert_allclose(values[:, 4], np.arccos(np.clip(cos, -1, 1)), atol=1e-6)


@pytest.mark.parametrize(("rig", "side", "unit", "up", "hand"), [
    ("metres", "left", "m", "Y", "LHand"), ("zup", "right", "cm", "Z", "Bip01 R Hand"),
    ("collar", "right", "cm", "Y", "RightWrist"), ("cmu", "left", "in", "Y", "LeftHand")])
def test_inspect_other_rigs(rig: str, side: str, unit: str, up: str, hand: str,
                            capsys: pytest.CaptureFixture[str]) -> None:
    report = inspect_json([str(RIGS / f"{rig}.bvh"), "--side", side], capsys)
    assert (report["side"], report["unit"], report["up_axis"]) == (side, unit, up)
    assert report["arm"]["hand"] == hand
    assert (report["mirror"] is not None) == (side == "left")


def test_a_given_unit_changes_the_lengths_reported(capsys: pytest.CaptureFixture[str]) -> None:
    detected = inspect_json([str(RIGS / "metres.bvh")], capsys)
    given = inspect_json([str(RIGS / "metres.bvh"), "--unit", "cm"], capsys)
    assert given["unit"] == "cm" and given["unit_detected"] is False
    assert detected["upper_arm_cm"] == pytest.approx(100 * given["upper_arm_cm"])


def test_an_ambiguous_rig_is_one_error_line_naming_the_option(capsys: pytest.CaptureFixture[str]) -> None:
    assert main(["inspect", str(RIGS / "ambiguous.bvh")]) == 2
    err = capsys.readouterr().err.strip()
    assert "\n" not in err and err.startswith("error: ") and "--arm SHOULDER,UPPER_ARM,FOREARM,HAND" in err
    assert main(["inspect", str(RIGS / "ambiguous.bvh"), "--arm", "R_Clavicle1,R_UpperArm1,R_Forearm1,R_Hand1"]) == 0
    assert "found by names" in capsys.readouterr().out


def test_jumps_and_clipped_channels_are_warned(tmp_path: Path, capsys: pytest.CaptureFixture[str]) -> None:
    motion = read_bvh(RIGS / "mixamo.bvh")
    frames = np.array(motion.frames)
    start, channels = motion.channels_of("mixamorig:RightForeArm")
    col = start + channels.index("Xrotation")
    frames[10:18, col] = frames[:, col].max() + 5.0  # held at a new maximum for 8 frames: clipped
    start, channels = motion.channels_of("mixamorig:RightArm")
    frames[25, start + channels.index("Zrotation")] += 90.0  # one frame 90 deg off: two jumps
    path = tmp_path / "glitch.bvh"
    path.write_text(format_bvh(motion.with_frames(frames), precision=9))
    warnings = inspect_json([str(path)], capsys)["warnings"]
    assert any(w.startswith("clipped: mixamorig:RightForeArm.Xrotation stays at its maximum") and "for 8 frames "
               "(from frame 10)" in w for w in warnings)
    assert any(w.startswith("jump: ") and "between frames 24 and 25" in w for w in warnings)
    clean = inspect_json([str(RIGS / "mixamo.bvh")], capsys)
    assert clean["warnings"] == []


def test_a_channel_that_never_moves_is_not_clipped() -> None:
    # a hand that was not recorded sits at one value: at its maximum and minimum in every frame, yet no clipping
    motion = read_bvh(RIGS / "mixamo.bvh")
    frames = np.array(motion.frames)
    start, channels = motion.channels_of("mixamorig:RightHand")
    frames[:, start:start + len(channels)] = 7.0
    assert inspect_recording(motion.with_frames(frames)).warnings == ()


def test_jumps_beyond_those_listed_are_counted() -> None:
    # the elbow alternates 0 / 1 rad every frame at 30 Hz (57 deg a frame > 1000 deg/s / 30): 19 jumps, of which
    # MAX_LISTED are listed and the rest counted
    dof = np.zeros((20, 4))
    dof[1::2, 3] = 1.0
    warnings = _jumps(dof, ("a", "b", "c", "elbow"), 30.0)
    assert len(warnings) == MAX_LISTED + 1 and all("elbow changes by 57.3 deg" in w for w in warnings[:-1])
    assert warnings[-1] == f"jump: {19 - MAX_LISTED} more"


def test_the_shoulder_order_line_says_which_order_the_dof_use(data_root: Path,
                                                              capsys: pytest.CaptureFixture[str]) -> None:
    """On a Bandai raise whose own ZXY order happens to stay clear of gimbal lock, the text does not call ZXY the
    best order as if the project should use it: it says the DOF use XYZ for every recording, and gives the file's
    own order's margin beside it."""
    path = list_bandai(data_root, "raise-up-right-hand", styles=["normal"])[0].path
    assert main(["inspect", str(path)]) == 0
    line = next(x for x in capsys.readouterr().out.splitlines() if "gimbal lock" in x)
    assert line.startswith("shoulder DOF in XYZ order (the same for every recording)")
    assert "the file's own ZXY order" in line and "best order" not in line
    report = inspect_recording(read_bvh(path)).to_dict()
    assert report["recorded_shoulder_order"] == "ZXY" and report["shoulder_order"] == "XYZ"
