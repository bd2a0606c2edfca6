"""Writing the arm's 4 DOF back as BVH: round trips through a file, the hand's position, resampling, scenes
of several skeletons side by side, an independent parser (bvhio), and the errors."""

from __future__ import annotations

from pathlib import Path

import bvhio
import numpy as np
import pytest

from fpca.errors import InputError
from fpca.io.arm import BANDAI_RIGHT, arm_dof
from fpca.io.arm_export import estimate_hinge_axis, motion_with_arm_dof, side_by_side, write_arm_bvh
from fpca.io.bvh import BvhMotion, forward_kinematics, read_bvh, write_bvh

PRECISION = 8  # decimals written per channel value: 1e-8 deg, far below the 1e-6 round-trip tolerance
ROUND_TRIP_RTOL = 1e-6  # of each DOF's range over the trial
# Measured over all 371 raise trials: hand RMS 0.0006 cm, max 0.028 cm (youthful_017); the recorded elbow
# is almost a pure hinge (the twist turns the hand about the forearm axis but does not move the wrist).
HAND_RMS_CM, HAND_MAX_CM = 0.005, 0.05


@pytest.fixture(scope="module")
def raise_files(data_root: Path) -> list[Path]:
    files = sorted((data_root / "bandai-namco-2" / "raise-up-right-hand").glob("*.bvh.gz"))
    assert len(files) > 100
    return files


@pytest.fixture(scope="module")
def trials(raise_files: list[Path]) -> list[BvhMotion]:
    """A few trials of different styles."""
    picks = [raise_files[i] for i in (0, len(raise_files) // 3, 2 * len(raise_files) // 3, -1)]
    return [read_bvh(p) for p in picks]


def resampled(values: np.ndarray, n: int) -> np.ndarray:
    t_old, t_new = np.linspace(0, 1, len(values)), np.linspace(0, 1, n)
    return np.column_stack([np.interp(t_new, t_old, c) for c in values.T])


def assert_dof_equal(read_back: np.ndarray, expected: np.ndarray) -> None:
    scale = np.ptp(expected, axis=0)
    err = np.abs(read_back - expected).max(axis=0) / scale
    assert err.max() < ROUND_TRIP_RTOL, f"relative DOF error per DOF {err}"


def export_and_reread(tmp_path: Path, reference: BvhMotion, dof: np.ndarray, name: str) -> BvhMotion:
    path = write_arm_bvh(tmp_path / f"{name}.bvh", reference, dof, BANDAI_RIGHT, precision=PRECISION)
    return read_bvh(path)


def test_own_dof_round_trip_through_a_file(trials: list[BvhMotion], tmp_path: Path) -> None:
    for k, ref in enumerate(trials):
        dof = arm_dof(ref, BANDAI_RIGHT)
        back = export_and_reread(tmp_path, ref, dof, f"own{k}")
        assert back.n_frames == ref.n_frames and back.skeleton.names == ref.skeleton.names
        assert_dof_equal(arm_dof(back, BANDAI_RIGHT), dof)


def test_modified_dof_round_trip_through_a_file(trials: list[BvhMotion], tmp_path: Path) -> None:
    ref, other = trials[0], trials[2]
    n = ref.n_frames
    t = np.linspace(0, 1, n)[:, None]
    # Another actor's arm, stretched to this length, plus smooth offsets (flexion stays inside (0, pi)).
    dof = resampled(arm_dof(other, BANDAI_RIGHT), n) + np.sin(np.pi * t) * np.array([[0.2, -0.1, 0.15, 0.3]])
    assert dof[:, 3].min() > 0 and dof[:, 3].max() < np.pi
    back = export_and_reread(tmp_path, ref, dof, "modified")
    assert_dof_equal(arm_dof(back, BANDAI_RIGHT), dof)
    # Nothing but the arm changed: the chest and head follow the reference exactly.
    fk_ref, fk_back = forward_kinematics(ref, ["Chest", "Head"]), forward_kinematics(back, ["Chest", "Head"])
    for name in ("Chest", "Head"):
        np.testing.assert_allclose(fk_back[name], fk_ref[name], atol=1e-5)


def test_hand_follows_the_recording_when_the_dof_are_its_own(trials: list[BvhMotion]) -> None:
    errors = []
    for ref in trials:
        axis = estimate_hinge_axis(ref, BANDAI_RIGHT)
        assert abs(axis @ np.array([0.0, -1.0, 0.0])) > 0.99  # Bandai's elbow bends about its local -Y
        exported = motion_with_arm_dof(ref, arm_dof(ref, BANDAI_RIGHT), BANDAI_RIGHT)
        hand_ref = forward_kinematics(ref, ["Hand_R"])["Hand_R"]
        hand_out = forward_kinematics(exported, ["Hand_R"])["Hand_R"]
        errors.append(np.linalg.norm(hand_out - hand_ref, axis=1))
    err = np.concatenate(errors)
    rms, worst = float(np.sqrt(np.mean(err**2))), float(err.max())
    assert rms < HAND_RMS_CM and worst < HAND_MAX_CM, f"hand error RMS {rms:.4f} cm, max {worst:.4f} cm"
    # The hand moves by tens of cm in a raise, so this is not a trivially small motion.
    assert np.ptp(hand_ref, axis=0).max() > 30


def test_flipped_hinge_axis_bends_the_other_way(trials: list[BvhMotion]) -> None:
    ref = trials[0]
    dof = arm_dof(ref, BANDAI_RIGHT)
    flipped = motion_with_arm_dof(ref, dof, BANDAI_RIGHT, hinge_axis=-estimate_hinge_axis(ref, BANDAI_RIGHT))
    np.testing.assert_allclose(arm_dof(flipped, BANDAI_RIGHT)[:, 3], dof[:, 3], atol=1e-9)
    hand_ref = forward_kinematics(ref, ["Hand_R"])["Hand_R"]
    hand_flipped = forward_kinematics(flipped, ["Hand_R"])["Hand_R"]
    assert np.linalg.norm(hand_flipped - hand_ref, axis=1).max() > 10  # cm: the sign choice matters


def test_resampling_to_twice_the_frames(trials: list[BvhMotion], tmp_path: Path) -> None:
    ref = trials[0]
    n = 2 * ref.n_frames
    dof = resampled(arm_dof(ref, BANDAI_RIGHT), n)
    back = export_and_reread(tmp_path, ref, dof, "double")
    assert back.n_frames == n and back.frame_time == pytest.approx(ref.frame_time)
    assert_dof_equal(arm_dof(back, BANDAI_RIGHT), dof)
    fk_ref, fk_back = forward_kinematics(ref), forward_kinematics(back)
    for name in ("Hips", "Head", "Hand_R", "Toes_L"):  # the ends of normalised time are the reference's frames
        np.testing.assert_allclose(fk_back[name][[0, -1]], fk_ref[name][[0, -1]], atol=0.05)
    # UpperLeg_R's Z and Y channels jump by ~360 deg in these files; interpolating them without unwrapping
    # would swing the knee round. With unwrapping no knee step exceeds the recording's largest step.
    upper_leg = ref.channels_of("UpperLeg_R")
    z = ref.frames[:, upper_leg[0] + upper_leg[1].index("Zrotation")]
    assert np.abs(np.diff(z)).max() > 300
    step_ref = np.linalg.norm(np.diff(fk_ref["LowerLeg_R"], axis=0), axis=1).max()
    step_back = np.linalg.norm(np.diff(fk_back["LowerLeg_R"], axis=0), axis=1).max()
    assert step_back <= step_ref * 1.01


def scene_inputs(trials: list[BvhMotion]) -> dict[str, BvhMotion]:
    ref = trials[0]
    dof = arm_dof(ref, BANDAI_RIGHT)
    other = resampled(arm_dof(trials[1], BANDAI_RIGHT), ref.n_frames)
    mean = 0.5 * (dof + other)
    return {"real": ref, "optimal": motion_with_arm_dof(ref, dof, BANDAI_RIGHT),
            "mean": motion_with_arm_dof(ref, mean, BANDAI_RIGHT),
            "cubic spline": motion_with_arm_dof(ref, other, BANDAI_RIGHT),
            "linear": motion_with_arm_dof(ref, np.linspace(dof[0], dof[-1], ref.n_frames), BANDAI_RIGHT)}


def test_side_by_side_reads_back_with_each_skeleton_shifted(trials: list[BvhMotion], tmp_path: Path) -> None:
    motions = scene_inputs(trials)
    spacing = 80.0
    path = write_bvh(side_by_side(motions, spacing=spacing, axis=0), tmp_path / "scene.bvh", precision=PRECISION)
    scene = read_bvh(path)
    n_joints = len(trials[0].skeleton.joints)
    assert len(scene.skeleton.joints) == 5 * n_joints + 1 and scene.skeleton.names[0] == "Scene"
    assert scene.n_frames == trials[0].n_frames
    assert "cubic_spline_Hand_R" in scene.skeleton.names
    fk_scene = forward_kinematics(scene)
    for k, (name, motion) in enumerate(motions.items()):
        prefix = name.replace(" ", "_") + "_"
        for joint, pos in forward_kinematics(motion).items():
            np.testing.assert_allclose(fk_scene[prefix + joint], pos + [k * spacing, 0.0, 0.0], atol=1e-5,
                                       err_msg=f"{prefix}{joint}")


def test_side_by_side_shifts_an_offset_when_the_root_has_no_position_channels(trials: list[BvhMotion]) -> None:
    from dataclasses import replace

    ref = trials[0]
    sk = ref.skeleton
    root = replace(sk.joints[0], channels=("Zrotation", "Xrotation", "Yrotation"))
    no_pos = BvhMotion(skeleton=type(sk)((root, *sk.joints[1:])), frames=ref.frames[:, 3:],
                       frame_time=ref.frame_time)
    scene = side_by_side({"a": no_pos, "b": no_pos}, spacing=50.0, axis=2)
    assert scene.skeleton.joints[1 + len(sk.joints)].offset == (0.0, 0.0, 50.0)
    fk_a, fk_b = forward_kinematics(scene, ["a_Hand_R"]), forward_kinematics(scene, ["b_Hand_R"])
    np.testing.assert_allclose(fk_b["b_Hand_R"] - fk_a["a_Hand_R"], np.tile([0.0, 0.0, 50.0], (ref.n_frames, 1)),
                               atol=1e-9)


def test_bvhio_reads_our_exports_like_we_do(trials: list[BvhMotion], tmp_path: Path) -> None:
    motions = scene_inputs(trials)
    single = motions["mean"]
    single_path = write_bvh(single, tmp_path / "single.bvh", precision=PRECISION)
    scene_path = write_bvh(side_by_side(motions), tmp_path / "scene.bvh", precision=PRECISION)
    n_joints = len(single.skeleton.joints)
    frames = (0, single.n_frames // 2, single.n_frames - 1)
    for path, hand, count in ((single_path, "Hand_R", n_joints), (scene_path, "mean_Hand_R", 5 * n_joints + 1)):
        container = bvhio.readAsBvh(str(path))
        assert container.FrameCount == single.n_frames and len(container.Root.layout()) == count
        hierarchy = bvhio.readAsHierarchy(str(path))
        assert len(hierarchy.layout()) == count
        joint = hierarchy.filter(hand, isEqual=True)
        assert len(joint) == 1
        ours = forward_kinematics(read_bvh(path), [hand])[hand]
        for f in frames:
            hierarchy.loadPose(f)
            np.testing.assert_allclose(np.array(joint[0].PositionWorld), ours[f], atol=1e-3,
                                       err_msg=f"{path.name} frame {f}")
    # And the scene's "mean" skeleton is the single export moved by 2 * 80 cm along X.
    np.testing.assert_allclose(forward_kinematics(read_bvh(scene_path), ["mean_Hand_R"])["mean_Hand_R"],
                               forward_kinematics(single, ["Hand_R"])["Hand_R"] + [160.0, 0.0, 0.0], atol=1e-5)


@pytest.mark.parametrize("bad", [np.zeros((10, 3)), np.zeros(40), np.zeros((0, 4)), "not numbers"])
def test_dof_of_the_wrong_shape_is_an_input_error(trials: list[BvhMotion], bad: object) -> None:
    with pytest.raises(InputError, match="shape|numeric"):
        motion_with_arm_dof(trials[0], bad, BANDAI_RIGHT)  # type: ignore[arg-type]


def test_nan_dof_is_an_input_error(trials: list[BvhMotion]) -> None:
    dof = arm_dof(trials[0], BANDAI_RIGHT)
    dof[3, 2] = np.nan
    with pytest.raises(InputError, match="frame 3, column 2"):
        motion_with_arm_dof(trials[0], dof, BANDAI_RIGHT)


def test_several_nan_dof_name_the_first_in_frame_order(trials: list[BvhMotion]) -> None:
    # the message names the first bad value reading frame by frame (later ones are the same mistake repeated)
    dof = arm_dof(trials[0], BANDAI_RIGHT)
    dof[3, 2] = dof[7, 0] = np.inf
    with pytest.raises(InputError, match="frame 3, column 2 is inf"):
        motion_with_arm_dof(trials[0], dof, BANDAI_RIGHT)


@pytest.mark.parametrize(("axis", "message"), [
    ({"x": 1.0}, "3 numbers"), ([object(), 0.0, 0.0], "3 numbers"), ([1.0, "up", 0.0], "3 numbers"),
    ([0.0, 0.0, 0.0], "finite non-zero"), ([np.nan, 1.0, 0.0], "finite non-zero"),
    ([np.inf, 0.0, 0.0], "finite non-zero"), ([1.0, 0.0], "finite non-zero"),
])
def test_a_hinge_axis_that_is_not_a_finite_non_zero_3_vector_is_an_input_error(
    trials: list[BvhMotion], axis: object, message: str
) -> None:
    # no direction can be made of these (a zero or non-finite vector has none): the caller's input is wrong
    dof = arm_dof(trials[0], BANDAI_RIGHT)
    with pytest.raises(InputError, match=message) as info:
        motion_with_arm_dof(trials[0], dof, BANDAI_RIGHT, hinge_axis=axis)  # type: ignore[arg-type]
    assert info.value.field == "hinge_axis"


def test_hinge_axis_along_the_upper_arm_is_an_input_error(trials: list[BvhMotion]) -> None:
    dof = arm_dof(trials[0], BANDAI_RIGHT)
    with pytest.raises(InputError, match="parallel"):
        motion_with_arm_dof(trials[0], dof, BANDAI_RIGHT, hinge_axis=[1.0, 0.0, 0.0])


def test_side_by_side_with_different_frame_counts_names_them(trials: list[BvhMotion]) -> None:
    a, b = trials[0], trials[1]
    assert a.n_frames != b.n_frames
    with pytest.raises(InputError, match=rf"'real' has {a.n_frames}.*'other' has {b.n_frames}"):
        side_by_side({"real": a, "other": b})


def test_side_by_side_refuses_names_that_collide_once_reduced_to_identifiers(trials: list[BvhMotion]) -> None:
    ref = trials[0]
    with pytest.raises(InputError, match="not distinct once reduced") as info:
        side_by_side({"plan a": ref, "plan-a": ref})  # both become the joint prefix "plan_a_"
    assert info.value.field == "motions"
