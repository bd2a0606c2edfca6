"""The arm is found in rigs of many kinds, extracted, and written back exactly (synthetic rigs, real Bandai).

The rigs in ``tests/data/rigs/`` (``make_rigs.py`` wrote them) are one body dressed as six rig kinds: Bandai's
names with 6 channels per joint, CMU's (clavicle as long as the forearm, inches), Mixamo's with the
``mixamorig:`` namespace, a Biovision Collar/Shoulder/Elbow/Wrist rig ending at the wrist, a Z-up 3ds Max
Biped with names containing spaces, and an OptiTrack-style rig in metres whose names say little. Each right
arm raises with a hinge elbow, each left arm does its mirror image. The expected chains are the ones a user
of the rig would name (independent of the search); the expected hand paths are the recorded ones.
"""

from __future__ import annotations

from collections.abc import Sequence
from pathlib import Path

import numpy as np
import pytest

from fpca.datasets.bandai import list_bandai
from fpca.errors import InputError
from fpca.io.arm import BANDAI_LEFT, BANDAI_RIGHT, ArmJoints, ArmSelection, arm_dof, arm_trial, locate_arm
from fpca.io.arm_export import motion_with_arm_dof
from fpca.io.bvh import BvhMotion, forward_kinematics, parse_bvh, read_bvh
from fpca.io.rig_units import detect_unit
from fpca.io.skeleton import ArmDetectionError, axis_name, find_arm, mirror_reflection, name_tokens
from fpca.registration.landmarks import hand_positions
from tests.data.rigs.make_rigs import EXPECTED
from tests.support.paths import RIGS_DIR as RIGS

SIDE_SPELLINGS = {"right": {"S": "R", "Side": "Right"}, "left": {"S": "L", "Side": "Left"}}
# EXPECTED: the chain a user of each rig would name, written beside the rig it describes (not by the search).
UP = {"bandai": "Y", "cmu": "Y", "mixamo": "Y", "collar": "Y", "zup": "Z", "metres": "Y"}
UNIT = {"bandai": "cm", "cmu": "in", "mixamo": "cm", "collar": "cm", "zup": "cm", "metres": "m"}
CM_PER = {"cm": 1.0, "in": 2.54, "m": 100.0}
KINDS = sorted(EXPECTED)


def expected_chain(kind: str, side: str) -> tuple[str, ...]:
    return tuple(n.format(**SIDE_SPELLINGS[side]) for n in EXPECTED[kind])


def rig(kind: str) -> BvhMotion:
    return read_bvh(RIGS / f"{kind}.bvh")


def hand_path(motion: BvhMotion, arm: ArmJoints) -> np.ndarray:
    return forward_kinematics(motion, [arm.hand])[arm.hand]


@pytest.mark.parametrize("side", ["right", "left"])
@pytest.mark.parametrize("kind", KINDS)
def test_the_arm_chain_is_found_on_every_rig_kind(kind: str, side: str) -> None:
    location = locate_arm(rig(kind), ArmSelection(side=side))
    assert location.joints.joints == expected_chain(kind, side)
    assert location.joints.side == side and location.found_by == "geometry"
    finding = location.finding
    assert finding is not None and finding.up is not None
    assert axis_name(finding.up) == UP[kind]
    assert location.warnings == ()


@pytest.mark.parametrize("kind", KINDS)
def test_the_length_unit_is_detected_and_hand_paths_are_in_cm(kind: str) -> None:
    motion = rig(kind)
    trial = arm_trial(motion)
    assert trial.meta["unit"] == UNIT[kind]
    arm = trial.meta["arm"]
    assert isinstance(arm, ArmJoints)
    in_file_unit = hand_path(motion, arm)
    hand = hand_positions(trial)
    assert hand is not None
    np.testing.assert_allclose(hand, CM_PER[UNIT[kind]] * in_file_unit, rtol=1e-12, atol=1e-9)


@pytest.mark.parametrize("side", ["right", "left"])
@pytest.mark.parametrize("kind", KINDS)
def test_round_trip_dof_written_back_give_the_recorded_hand_path(kind: str, side: str) -> None:
    motion = rig(kind)
    trial = arm_trial(motion, side=side)
    arm = trial.meta["arm"]
    assert isinstance(arm, ArmJoints)
    back = motion_with_arm_dof(motion, trial.data, arm)
    recorded, written = hand_path(motion, arm), hand_path(back, arm)
    arm_length = sum(np.linalg.norm(motion.local_translations(motion.skeleton.index(j))[0])
                     for j in (arm.forearm, arm.hand))
    assert np.max(np.linalg.norm(written - recorded, axis=1)) / arm_length < 1e-6
    np.testing.assert_allclose(arm_dof(back, arm), trial.data, atol=1e-7)


@pytest.mark.parametrize("kind", KINDS)
def test_the_left_arm_is_mirrored_so_both_sides_mean_the_same(kind: str) -> None:
    # every left arm does the mirror image of its right arm: mirrored, its DOF are the right arm's
    motion = rig(kind)
    np.testing.assert_allclose(arm_dof(motion, side="left"), arm_dof(motion, side="right"), atol=1e-7)


def test_a_rig_with_two_plausible_right_arms_gets_the_one_line_ambiguity_error() -> None:
    motion = rig("ambiguous")
    with pytest.raises(ArmDetectionError) as info:
        locate_arm(motion)
    message = str(info.value)
    assert "\n" not in message and "ambiguous.bvh" in message and "ambiguous right arm" in message
    assert "R_Clavicle1>R_UpperArm1>R_Forearm1>R_Hand1" in message
    assert "R_Clavicle2>R_UpperArm2>R_Forearm2>R_Hand2" in message
    assert "--arm SHOULDER,UPPER_ARM,FOREARM,HAND" in message
    chosen = locate_arm(motion, ArmSelection("R_Clavicle2,R_UpperArm2,R_Forearm2,R_Hand2"))
    assert chosen.joints.hand == "R_Hand2" and chosen.found_by == "names"


def test_an_arm_without_feet_or_side_names_names_the_candidates(tmp_path: Path) -> None:
    text = (RIGS / "metres.bvh").read_text()
    for side, word in (("R", "Dexter"), ("L", "Sinister")):  # no side in the names, no legs to tell forward
        for part in ("Shoulder", "UArm", "FArm", "Hand"):
            text = text.replace(f"{side}{part}", f"{word}{part}")
    motion = read_bvh(_write(tmp_path / "nolegs.bvh", _without_legs(text)))
    with pytest.raises(ArmDetectionError, match="cannot tell the right arm.*DexterShoulder.*SinisterShoulder.*--arm"):
        locate_arm(motion)


def _without_legs(text: str) -> str:
    """The metres rig with its Thigh subtrees (and their channels) removed."""
    motion_text = read_bvh_text(text)
    keep = [i for i, j in enumerate(motion_text.skeleton.joints)
            if not any("Thigh" in motion_text.skeleton.joints[k].name for k in motion_text.skeleton.chain(i))]
    from fpca.io.bvh import Joint, Skeleton, format_bvh

    sk = motion_text.skeleton
    new_index = {old: new for new, old in enumerate(keep)}
    joints = tuple(Joint(sk.joints[i].name, new_index.get(sk.joints[i].parent, -1), sk.joints[i].offset,
                         sk.joints[i].channels, sk.joints[i].end_site) for i in keep)
    cols = [sk.columns[i] + k for i in keep for k in range(len(sk.joints[i].channels))]
    return format_bvh(BvhMotion(Skeleton(joints), motion_text.frames[:, cols], motion_text.frame_time), precision=9)


def read_bvh_text(text: str) -> BvhMotion:
    from fpca.io.bvh import parse_bvh

    return parse_bvh(text)


def _write(path: Path, text: str) -> Path:
    path.write_text(text)
    return path


def test_explicit_names_ignore_namespace_and_case_and_are_checked() -> None:
    motion = rig("mixamo")
    chosen = locate_arm(motion, ArmSelection("rightshoulder,RIGHTARM,RightForeArm,righthand"))
    assert chosen.joints.joints == expected_chain("mixamo", "right")
    with pytest.raises(InputError, match="'mixamorig:RightHand' is not a child of 'mixamorig:RightArm'"):
        locate_arm(motion, ArmSelection("RightShoulder,RightArm,RightHand,RightHandIndex1"))
    with pytest.raises(InputError, match="arm joint 'Nope' not in the skeleton"):
        locate_arm(motion, ArmSelection("RightShoulder,RightArm,RightForeArm,Nope"))
    with pytest.raises(InputError, match="unknown arm preset 'kinect'"):
        locate_arm(motion, ArmSelection("kinect"))


def test_names_are_split_into_words_without_namespace() -> None:
    assert name_tokens("mixamorig:RightForeArm") == ("right", "fore", "arm")
    assert name_tokens("Bip01 R UpperArm") == ("bip", "01", "r", "upper", "arm")
    assert name_tokens("upperarm_r") == ("upperarm", "r")


def test_unit_from_the_arm_length() -> None:
    # an adult arm (upper arm + forearm) is ~0.5 m: 50 cm, 0.5 m, 19.7 in, 500 mm
    assert [detect_unit(x) for x in (46.6, 0.47, 19.7, 500.0, 8.45)] == ["cm", "m", "in", "mm", "in"]


def test_every_real_bandai_recording_gives_the_preset_chains(data_root: Path) -> None:
    files = [f.path for f in list_bandai(data_root, "raise-up-right-hand")]
    files += [f.path for f in list_bandai(data_root, "wave-right-hand")][::5]
    for path in files:
        motion = read_bvh(path)
        right, left = locate_arm(motion), locate_arm(motion, ArmSelection(side="left"))
        assert right.joints == BANDAI_RIGHT and right.found_by == "geometry", path
        assert left.joints.joints == BANDAI_LEFT.joints and left.joints.mirror == (-1.0, -1.0, -1.0), path
        finding = right.finding
        assert finding is not None and finding.up is not None and finding.forward is not None, path
        assert axis_name(finding.up) == "Y" and axis_name(finding.forward) == "Z"


def test_mirrored_left_arm_of_a_real_raise_starts_like_the_right(data_root: Path) -> None:
    # both arms hang at the start of a raise: the mirrored left DOF are near the right's (medians 1.7-4.7 deg;
    # the other three reflections put one shoulder angle 82-144 deg off)
    starts = []
    for f in list_bandai(data_root, "raise-up-right-hand", styles=["normal"]):
        motion = read_bvh(f.path)
        starts.append(arm_dof(motion, side="left")[0] - arm_dof(motion)[0])
    assert np.degrees(np.median(np.abs(starts), axis=0)).max() < 10.0


def _t_pose_arm(side: str, sign: int) -> str:
    """A clavicle 3 cm beside the chest and an arm stretched along X (world-aligned frames, as CMU's)."""
    chain = "".join(f"{'  ' * (i + 2)}JOINT {side}{joint}\n{'  ' * (i + 2)}{{\n"
                    f"{'  ' * (i + 3)}OFFSET {sign * x} {y} 0\n"
                    f"{'  ' * (i + 3)}CHANNELS 3 Zrotation Xrotation Yrotation\n"
                    for i, (joint, x, y) in enumerate([("Shoulder", 3, 10), ("Arm", 12, 0), ("ForeArm", 28, 0),
                                                       ("Hand", 25, 0)]))
    end = f"{'  ' * 6}End Site\n{'  ' * 6}{{\n{'  ' * 7}OFFSET {sign * 8} 0 0\n{'  ' * 6}}}\n"
    return chain + end + "".join(f"{'  ' * (i + 2)}}}\n" for i in reversed(range(4)))


def test_arms_along_one_axis_take_the_reflection_of_the_clavicles_axis() -> None:
    # T-pose: every bone of both arms lies on X, so diag(-1, 1, 1) and -I both map the right arm's offsets onto
    # the left's; the clavicles differ along X (+3 vs -3 cm), so diag(-1, 1, 1) is the mirror (docstring)
    text = ("HIERARCHY\nROOT Hips\n{\n  OFFSET 0 0 0\n"
            "  CHANNELS 6 Xposition Yposition Zposition Zrotation Xrotation Yrotation\n"
            "  JOINT Chest\n  {\n    OFFSET 0 40 0\n    CHANNELS 3 Zrotation Xrotation Yrotation\n"
            + _t_pose_arm("Left", 1) + _t_pose_arm("Right", -1)
            + "  }\n}\nMOTION\nFrames: 2\nFrame Time: 0.0333333\n" + ("0 " * 33 + "\n") * 2)
    motion = parse_bvh(text, "t_pose.bvh")
    left, right = find_arm(motion, "left"), find_arm(motion, "right")
    assert motion.skeleton.joints[left.limb.shoulder].name == "LeftShoulder"
    assert mirror_reflection(motion, left.limb, right.limb) == (-1.0, 1.0, 1.0)


Vec3 = tuple[float, float, float]
Node = tuple[str, Vec3, list["Node"]]  # a joint of a BVH tree: (name, offset, children)


def _joint_text(name: str, offset: Vec3, children: list[Node], depth: int) -> tuple[str, int]:
    """BVH text of a (name, offset, children) tree and its channel count: 6 channels at the root, 3 rotations below."""
    pad = "  " * depth
    channels = "6 Xposition Yposition Zposition" if depth == 0 else "3"
    text = (f"{pad}{'ROOT' if depth == 0 else 'JOINT'} {name}\n{pad}{{\n{pad}  OFFSET {offset[0]} {offset[1]} "
            f"{offset[2]}\n{pad}  CHANNELS {channels} Zrotation Xrotation Yrotation\n")
    n = 6 if depth == 0 else 3
    for child in children:
        child_text, child_n = _joint_text(*child, depth + 1)
        text, n = text + child_text, n + child_n
    if not children:
        text += f"{pad}  End Site\n{pad}  {{\n{pad}    OFFSET 0 0 0\n{pad}  }}\n"
    return text + f"{pad}}}\n", n


def _chain(joints: Sequence[tuple[str, Vec3]]) -> Node:
    """Nested (name, offset, children) nodes of a chain, each joint the child of the one before."""
    node: Node = (*joints[-1], [])
    for name, offset in reversed(joints[:-1]):
        node = (name, offset, [node])
    return node


def _body(chest: Vec3, toe: Vec3, finger: bool = False) -> BvhMotion:
    """A T-pose (cm, world-aligned frames, facing +Z so the right arm is on -X): legs hang 45 + 40 + 40 cm from the
    root Torso, the arms branch at UpperChest (``chest`` from the root); arms 12 / 28 / 25 cm from a clavicle, with
    a 15 cm RightFinger/LeftFinger joint below the hand when ``finger``; a toe joint ``toe`` from each foot."""
    def arm(side: str, sign: int) -> Node:
        joints = [(f"{side}Shoulder", (sign * 3, 10, 0)), (f"{side}Arm", (sign * 12, 0, 0)),
                  (f"{side}ForeArm", (sign * 28, 0, 0)), (f"{side}Hand", (sign * 25, 0, 0))]
        return _chain(joints + [(f"{side}Finger", (sign * 15, 0, 0))] * finger)

    def leg(side: str, sign: int) -> Node:
        return _chain([(f"{side}UpLeg", (sign * 10, -45, 0)), (f"{side}Leg", (0, -40, 0)),
                       (f"{side}Foot", (0, -40, 0)), (f"{side}Toe", toe)])

    tree: Node = ("Torso", (0, 0, 0), [("UpperChest", chest, [arm("Left", 1), arm("Right", -1)]),
                                 leg("Left", 1), leg("Right", -1)])
    text, n = _joint_text(*tree, 0)
    return parse_bvh(f"HIERARCHY\n{text}MOTION\nFrames: 1\nFrame Time: 0.0333333\n{'0 ' * n}\n", "body.bvh")


def test_a_long_finger_below_the_hand_does_not_shift_the_arm_chain_down() -> None:
    # Arm-ForeArm-Hand-Finger (25 and 15 cm) also passes for a limb nested in the arm (28 and 25 cm); the docstring
    # keeps the most balanced pair, the user's chain RightShoulder>RightArm>RightForeArm>RightHand
    motion = _body(chest=(0, 40, 0), toe=(0, 0, 12), finger=True)
    finding = find_arm(motion, "right")
    assert [motion.skeleton.joints[i].name for i in (finding.limb.shoulder, finding.limb.upper_arm,
                                                     finding.limb.forearm, finding.limb.hand)] == \
        ["RightShoulder", "RightArm", "RightForeArm", "RightHand"]
    assert finding.found_by == "geometry"


def test_arms_branching_next_to_the_root_take_up_from_the_feet() -> None:
    # the arms branch 3.2 cm from the root (mostly forward, along Z): too short to say where the spine goes, so up
    # runs from the feet (125 cm below) to the branch point: Y, as the body was built
    motion = _body(chest=(0, 1, 3), toe=(0, 0, 12))
    finding = find_arm(motion, "right")
    assert axis_name(finding.up) == "Y" and axis_name(finding.forward) == "Z"  # type: ignore[arg-type]
    assert finding.found_by == "geometry" and motion.skeleton.joints[finding.limb.hand].name == "RightHand"


def test_feet_pointing_along_the_spine_give_no_forward_and_the_side_from_the_names() -> None:
    # toes straight below the feet, along up: nothing of them is perpendicular to up, so there is no forward
    # direction (docstring: forward is foot to toe perpendicular to up) and the side comes from the names
    motion = _body(chest=(0, 40, 0), toe=(0, -12, 0))
    finding = find_arm(motion, "right")
    assert finding.forward is None and finding.found_by == "names"
    assert motion.skeleton.joints[finding.limb.hand].name == "RightHand"
