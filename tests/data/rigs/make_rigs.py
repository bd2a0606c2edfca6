"""Writes the synthetic rigs of ``tests/fpca/io/test_rigs.py`` (run from the project root:
``python tests/data/rigs/make_rigs.py``).

Synthetic skeletons test structure (DECISIONS.md): each file is one body (Y-up, facing +Z, right = -X, cm)
dressed as a rig kind -- its joint names, hierarchy, channel orders, up axis and length unit -- moving the
same way: a turning, walking root, small spine and leg motions, the right arm raising with a hinge elbow
(a fixed axis in the upper arm's frame, plus a forearm twist that does not move the wrist), and the left
arm doing the mirror image (``M R M``, ``M = diag(-1, 1, 1)``). Joint frames are aligned with the world at
rest (zero rotations), as in CMU, Mixamo and Biovision exports. Written with 9 decimals, so the hinge stays
a hinge to ~1e-9.

Expected arms (the chain a user of that rig would name) are in ``EXPECTED``; the ambiguous rig has two
right arms under one chest with equally good names.
"""

from __future__ import annotations

from dataclasses import dataclass
from pathlib import Path

import numpy as np
from scipy.spatial.transform import Rotation

from fpca.io.bvh import BvhMotion, Joint, Skeleton, format_bvh

HERE = Path(__file__).parent
N_FRAMES = 40
M = np.diag([-1.0, 1.0, 1.0])
Z_UP = Rotation.from_euler("X", 90, degrees=True).as_matrix()  # y -> z, z -> -y: 3ds Max's frame

# canonical points of the right side and the midline (cm, Y-up, facing +Z); the left side mirrors x
POINTS = {
    "hips": (0, 95, 0),
    "spine": (0, 105, 0),
    "spine1": (0, 116, 0),
    "chest": (0, 128, 0),
    "neck": (0, 146, 0),
    "head": (0, 156, 2),
    "head_top": (0, 174, 2),
    "clav_mid": (-2, 140, 0),
    "clav_cmu": (0, 139, 0),
    "shoulder": (-19, 141, -1),
    "elbow": (-27, 113, -1),
    "wrist": (-30, 88, 5),
    "finger_base": (-31, 80, 6),
    "finger_mid": (-31.5, 77, 6.5),
    "finger_tip": (-32, 74, 7),
    "thumb": (-28, 85, 9),
    "thumb_tip": (-27, 81, 11),
    "hip_joint": (-9, 92, 0),
    "knee": (-10, 51, 2),
    "ankle": (-10, 9, 0),
    "toe": (-10, 2, 12),
    "toe_end": (-10, 1, 18),
}


@dataclass(frozen=True)
class Spec:
    """One joint: name, parent name ('' for the root), canonical point, role (what moves it), side."""

    name: str
    parent: str
    point: str
    role: str = "small"
    side: str = ""


def _sided(template: list[tuple[str, str, str, str]], right: str, left: str) -> list[Spec]:
    """Joints of both sides from a template with ``{s}`` in names (``right`` / ``left`` spellings)."""
    out = []
    for side, word in (("right", right), ("left", left)):
        for name, parent, point, role in template:
            out.append(Spec(name.format(s=word), parent.format(s=word), point, role, side))
    return out


def _rig(kind: str) -> tuple[list[Spec], dict[str, object]]:
    """Joint list and writing options (channel order, all-6-channels, up, unit) of a rig kind."""
    if kind == "bandai":
        mid = [
            Spec("joint_Root", "", "hips", "root"),
            Spec("Hips", "joint_Root", "hips"),
            Spec("Spine", "Hips", "spine"),
            Spec("Chest", "Spine", "chest"),
            Spec("Neck", "Chest", "neck"),
            Spec("Head", "Neck", "head"),
        ]
        arms = _sided(
            [
                ("Shoulder_{s}", "Chest", "clav_mid", "small"),
                ("UpperArm_{s}", "Shoulder_{s}", "shoulder", "upper_arm"),
                ("LowerArm_{s}", "UpperArm_{s}", "elbow", "forearm"),
                ("Hand_{s}", "LowerArm_{s}", "wrist", "small"),
            ],
            "R",
            "L",
        )
        legs = _sided(
            [
                ("UpperLeg_{s}", "Hips", "hip_joint", "small"),
                ("LowerLeg_{s}", "UpperLeg_{s}", "knee", "small"),
                ("Foot_{s}", "LowerLeg_{s}", "ankle", "small"),
                ("Toes_{s}", "Foot_{s}", "toe", "small"),
            ],
            "R",
            "L",
        )
        return mid + arms + legs, {
            "order": "ZXY",
            "six": True,
            "up": "Y",
            "unit": "cm",
            "ends": {"Head": "head_top", "Hand_R": "finger_tip", "Toes_R": "toe_end"},
        }
    if kind == "cmu":
        mid = [
            Spec("Hips", "", "hips", "root"),
            Spec("LowerBack", "Hips", "hips"),
            Spec("Spine", "LowerBack", "spine"),
            Spec("Spine1", "Spine", "chest"),
            Spec("Neck", "Spine1", "neck"),
            Spec("Neck1", "Neck", "neck"),
            Spec("Head", "Neck1", "head"),
        ]
        arms = _sided(
            [
                ("{s}Shoulder", "Spine1", "clav_cmu", "small"),
                ("{s}Arm", "{s}Shoulder", "shoulder", "upper_arm"),
                ("{s}ForeArm", "{s}Arm", "elbow", "forearm"),
                ("{s}Hand", "{s}ForeArm", "wrist", "small"),
                ("{s}FingerBase", "{s}Hand", "finger_base", "small"),
                ("{s}HandIndex1", "{s}FingerBase", "finger_mid", "small"),
            ],
            "Right",
            "Left",
        )
        thumbs = [
            Spec("RThumb", "RightHand", "thumb", "small", "right"),
            Spec("LThumb", "LeftHand", "thumb", "small", "left"),
        ]
        legs = _sided(
            [
                ("{s}HipJoint", "Hips", "hips", "small"),
                ("{s}UpLeg", "{s}HipJoint", "hip_joint", "small"),
                ("{s}Leg", "{s}UpLeg", "knee", "small"),
                ("{s}Foot", "{s}Leg", "ankle", "small"),
                ("{s}ToeBase", "{s}Foot", "toe", "small"),
            ],
            "Right",
            "Left",
        )
        legs = [
            Spec(
                s.name.replace("RightHipJoint", "RHipJoint").replace("LeftHipJoint", "LHipJoint"),
                s.parent.replace("RightHipJoint", "RHipJoint").replace("LeftHipJoint", "LHipJoint"),
                s.point,
                s.role,
                s.side,
            )
            for s in legs
        ]
        return mid + arms + thumbs + legs, {"order": "ZYX", "six": False, "up": "Y", "unit": "in", "ends": {}}
    if kind == "mixamo":
        ns = "mixamorig:"
        mid = [
            Spec(ns + "Hips", "", "hips", "root"),
            Spec(ns + "Spine", ns + "Hips", "spine"),
            Spec(ns + "Spine1", ns + "Spine", "spine1"),
            Spec(ns + "Spine2", ns + "Spine1", "chest"),
            Spec(ns + "Neck", ns + "Spine2", "neck"),
            Spec(ns + "Head", ns + "Neck", "head"),
            Spec(ns + "HeadTop_End", ns + "Head", "head_top"),
        ]
        arms = _sided(
            [
                (ns + "{s}Shoulder", ns + "Spine2", "clav_mid", "small"),
                (ns + "{s}Arm", ns + "{s}Shoulder", "shoulder", "upper_arm"),
                (ns + "{s}ForeArm", ns + "{s}Arm", "elbow", "forearm"),
                (ns + "{s}Hand", ns + "{s}ForeArm", "wrist", "small"),
                (ns + "{s}HandIndex1", ns + "{s}Hand", "finger_base", "small"),
                (ns + "{s}HandIndex2", ns + "{s}HandIndex1", "finger_mid", "small"),
                (ns + "{s}HandThumb1", ns + "{s}Hand", "thumb", "small"),
            ],
            "Right",
            "Left",
        )
        legs = _sided(
            [
                (ns + "{s}UpLeg", ns + "Hips", "hip_joint", "small"),
                (ns + "{s}Leg", ns + "{s}UpLeg", "knee", "small"),
                (ns + "{s}Foot", ns + "{s}Leg", "ankle", "small"),
                (ns + "{s}ToeBase", ns + "{s}Foot", "toe", "small"),
                (ns + "{s}Toe_End", ns + "{s}ToeBase", "toe_end", "small"),
            ],
            "Right",
            "Left",
        )
        return mid + arms + legs, {"order": "ZXY", "six": False, "up": "Y", "unit": "cm", "ends": {}}
    if kind == "collar":  # Biovision: the clavicle is the Collar, "Shoulder" is the upper arm; ends at the wrist
        mid = [
            Spec("Hips", "", "hips", "root"),
            Spec("Chest", "Hips", "chest"),
            Spec("Neck", "Chest", "neck"),
            Spec("Head", "Neck", "head"),
        ]
        arms = _sided(
            [
                ("{s}Collar", "Chest", "clav_mid", "small"),
                ("{s}Shoulder", "{s}Collar", "shoulder", "upper_arm"),
                ("{s}Elbow", "{s}Shoulder", "elbow", "forearm"),
                ("{s}Wrist", "{s}Elbow", "wrist", "small"),
            ],
            "Right",
            "Left",
        )
        legs = _sided(
            [
                ("{s}Hip", "Hips", "hip_joint", "small"),
                ("{s}Knee", "{s}Hip", "knee", "small"),
                ("{s}Ankle", "{s}Knee", "ankle", "small"),
            ],
            "Right",
            "Left",
        )
        return mid + arms + legs, {
            "order": "YXZ",
            "six": False,
            "up": "Y",
            "unit": "cm",
            "ends": {
                "Head": "head_top",
                "RightWrist": "finger_tip",
                "LeftWrist": "finger_tip",
                "RightAnkle": "toe_end",
                "LeftAnkle": "toe_end",
            },
        }
    if kind == "zup":  # 3ds Max Biped: Z-up, names with spaces
        mid = [
            Spec("Bip01", "", "hips", "root"),
            Spec("Bip01 Pelvis", "Bip01", "hips"),
            Spec("Bip01 Spine", "Bip01 Pelvis", "spine"),
            Spec("Bip01 Spine1", "Bip01 Spine", "chest"),
            Spec("Bip01 Neck", "Bip01 Spine1", "neck"),
            Spec("Bip01 Head", "Bip01 Neck", "head"),
        ]
        arms = _sided(
            [
                ("Bip01 {s} Clavicle", "Bip01 Neck", "clav_mid", "small"),
                ("Bip01 {s} UpperArm", "Bip01 {s} Clavicle", "shoulder", "upper_arm"),
                ("Bip01 {s} Forearm", "Bip01 {s} UpperArm", "elbow", "forearm"),
                ("Bip01 {s} Hand", "Bip01 {s} Forearm", "wrist", "small"),
                ("Bip01 {s} Finger0", "Bip01 {s} Hand", "thumb", "small"),
                ("Bip01 {s} Finger1", "Bip01 {s} Hand", "finger_base", "small"),
            ],
            "R",
            "L",
        )
        legs = _sided(
            [
                ("Bip01 {s} Thigh", "Bip01 Pelvis", "hip_joint", "small"),
                ("Bip01 {s} Calf", "Bip01 {s} Thigh", "knee", "small"),
                ("Bip01 {s} Foot", "Bip01 {s} Calf", "ankle", "small"),
                ("Bip01 {s} Toe0", "Bip01 {s} Foot", "toe", "small"),
            ],
            "R",
            "L",
        )
        return mid + arms + legs, {"order": "XYZ", "six": False, "up": "Z", "unit": "cm", "ends": {}}
    if kind == "metres":  # OptiTrack Motive-style names, lengths in m; names say little ("RUArm")
        mid = [
            Spec("Hip", "", "hips", "root"),
            Spec("Ab", "Hip", "spine"),
            Spec("Chest", "Ab", "chest"),
            Spec("Neck", "Chest", "neck"),
            Spec("Head", "Neck", "head"),
        ]
        arms = _sided(
            [
                ("{s}Shoulder", "Chest", "clav_mid", "small"),
                ("{s}UArm", "{s}Shoulder", "shoulder", "upper_arm"),
                ("{s}FArm", "{s}UArm", "elbow", "forearm"),
                ("{s}Hand", "{s}FArm", "wrist", "small"),
            ],
            "R",
            "L",
        )
        legs = _sided(
            [
                ("{s}Thigh", "Hip", "hip_joint", "small"),
                ("{s}Shin", "{s}Thigh", "knee", "small"),
                ("{s}Foot", "{s}Shin", "ankle", "small"),
                ("{s}Toe", "{s}Foot", "toe", "small"),
            ],
            "R",
            "L",
        )
        return mid + arms + legs, {"order": "ZYX", "six": False, "up": "Y", "unit": "m", "ends": {}}
    if kind == "ambiguous":  # two right arms (and two left) under one chest, equally well named
        mid = [
            Spec("Hips", "", "hips", "root"),
            Spec("Chest", "Hips", "chest"),
            Spec("Neck", "Chest", "neck"),
            Spec("Head", "Neck", "head"),
        ]
        arms = []
        for k in ("1", "2"):
            arms += _sided(
                [
                    ("{s}Clavicle" + k, "Chest", "clav_mid", "small"),
                    ("{s}UpperArm" + k, "{s}Clavicle" + k, "shoulder", "upper_arm"),
                    ("{s}Forearm" + k, "{s}UpperArm" + k, "elbow", "forearm"),
                    ("{s}Hand" + k, "{s}Forearm" + k, "wrist", "small"),
                ],
                "R_",
                "L_",
            )
        legs = _sided(
            [
                ("{s}Thigh", "Hips", "hip_joint", "small"),
                ("{s}Shin", "{s}Thigh", "knee", "small"),
                ("{s}Foot", "{s}Shin", "ankle", "small"),
                ("{s}Toe", "{s}Foot", "toe", "small"),
            ],
            "R_",
            "L_",
        )
        return mid + arms + legs, {"order": "ZXY", "six": False, "up": "Y", "unit": "cm", "ends": {}}
    raise ValueError(kind)


KINDS = ("bandai", "cmu", "mixamo", "collar", "zup", "metres", "ambiguous")
EXPECTED = {
    "bandai": ("Shoulder_{S}", "UpperArm_{S}", "LowerArm_{S}", "Hand_{S}"),
    "cmu": ("{Side}Shoulder", "{Side}Arm", "{Side}ForeArm", "{Side}Hand"),
    "mixamo": ("mixamorig:{Side}Shoulder", "mixamorig:{Side}Arm", "mixamorig:{Side}ForeArm", "mixamorig:{Side}Hand"),
    "collar": ("{Side}Collar", "{Side}Shoulder", "{Side}Elbow", "{Side}Wrist"),
    "zup": ("Bip01 {S} Clavicle", "Bip01 {S} UpperArm", "Bip01 {S} Forearm", "Bip01 {S} Hand"),
    "metres": ("{S}Shoulder", "{S}UArm", "{S}FArm", "{S}Hand"),
}
UP = {"bandai": "Y", "cmu": "Y", "mixamo": "Y", "collar": "Y", "zup": "Z", "metres": "Y", "ambiguous": "Y"}
UNIT = {"bandai": "cm", "cmu": "in", "mixamo": "cm", "collar": "cm", "zup": "cm", "metres": "m", "ambiguous": "cm"}


def _point(spec: Spec) -> np.ndarray:
    p = np.asarray(POINTS[spec.point], dtype=np.float64)
    return M @ p if spec.side == "left" else p


def _right_rotation(role: str, name: str, t: np.ndarray) -> Rotation:
    """Local rotation over time of a right-side or midline joint in the canonical frame."""
    phase = (sum(map(ord, name)) % 17) / 17.0
    if role == "upper_arm":  # a raise forward and out, with some twist
        return Rotation.from_euler(
            "ZXY", np.column_stack([25 * np.sin(np.pi * t), -110 * np.sin(np.pi * t) ** 2, 30 * t - 10]), degrees=True
        )
    if role == "root":
        return Rotation.from_euler(
            "YXZ", np.column_stack([30 + 20 * t, 3 * np.sin(2 * np.pi * t), 2 * t]), degrees=True
        )
    return Rotation.from_euler(
        "XYZ", np.column_stack([6 * np.sin(2 * np.pi * (t + phase)), 4 * t, 3 * np.cos(2 * np.pi * t)]), degrees=True
    )


def _hinge(upper: np.ndarray, hand: np.ndarray, t: np.ndarray) -> Rotation:
    """Forearm rotation: a hinge about a fixed axis (perpendicular to both segments) and a twist about the
    forearm's own segment; the elbow bends from its rest angle to 125 deg and back to 15 deg."""
    axis = np.cross(upper, hand)
    axis /= np.linalg.norm(axis)
    rest = np.arctan2(np.linalg.norm(np.cross(upper, hand)), upper @ hand)
    bend = np.radians(15 + 110 * np.sin(np.pi * t)) - rest
    twist = Rotation.from_rotvec(np.outer(np.radians(40 * t), hand / np.linalg.norm(hand)))
    return Rotation.from_rotvec(np.outer(bend, axis)) * twist


def build(kind: str) -> BvhMotion:
    specs, opts = _rig(kind)
    by_name = {s.name: s for s in specs}
    t = np.linspace(0.0, 1.0, N_FRAMES)
    up = Z_UP if opts["up"] == "Z" else np.eye(3)
    scale = {"cm": 1.0, "m": 0.01, "in": 1 / 2.54}[str(opts["unit"])]
    order = str(opts["order"])
    rot_channels = tuple(f"{a}rotation" for a in order)
    ends = dict(opts["ends"])  # type: ignore[call-overload]
    joints, columns = [], []
    names = [s.name for s in specs]
    for spec in specs:
        parent = names.index(spec.parent) if spec.parent else -1
        offset = _point(spec) - (_point(by_name[spec.parent]) if spec.parent else 0.0)
        if not spec.parent:
            offset = np.zeros(3)
        offset = scale * (up @ offset)
        root = not spec.parent
        channels = (("Xposition", "Yposition", "Zposition") if root or opts["six"] else ()) + rot_channels
        end = None
        children = [s for s in specs if s.parent == spec.name]
        if not children:
            key = ends.get(spec.name) or ends.get(spec.name.replace("_L", "_R")) or None
            tip = _point(Spec("", "", key, side=spec.side)) if key else _point(spec) + np.array([0, 0, 3.0])
            end = tuple(float(v) for v in scale * (up @ (tip - _point(spec))))
        joints.append(Joint(spec.name, parent, tuple(float(v) for v in offset), channels, end))  # type: ignore[arg-type]
        columns.append(_channel_values(spec, specs, t, offset, root, opts, up, scale, order))
    skeleton = Skeleton(tuple(joints))
    return BvhMotion(skeleton, np.hstack(columns), 1 / 30, source=f"{kind}.bvh")


def _channel_values(
    spec: Spec,
    specs: list[Spec],
    t: np.ndarray,
    offset: np.ndarray,
    root: bool,
    opts: dict[str, object],
    up: np.ndarray,
    scale: float,
    order: str,
) -> np.ndarray:
    if spec.role == "forearm":
        hand_spec = next(s for s in specs if s.parent == spec.name)
        upper = _point(spec) - _point(next(s for s in specs if s.name == spec.parent))
        hand = _point(hand_spec) - _point(spec)
        if spec.side == "left":  # hinge of the mirror image, in the left arm's (world-aligned) frame
            rot = Rotation.from_matrix(M @ _hinge(M @ upper, M @ hand, t).as_matrix() @ M)
        else:
            rot = _hinge(upper, hand, t)
    else:
        base_name = spec.name
        rot = _right_rotation(spec.role, base_name.replace("Left", "Right").replace("_L", "_R"), t)
        if spec.side == "left":
            rot = Rotation.from_matrix(M @ rot.as_matrix() @ M)
    rot = Rotation.from_matrix(up @ rot.as_matrix() @ up.T)
    values = [rot.as_euler(order, degrees=True)]
    if root:
        path = np.column_stack([20 * t, 95 + 2 * np.sin(2 * np.pi * t), 40 * t])
        values.insert(0, scale * (path @ up.T))
    elif opts["six"]:
        values.insert(0, np.tile(offset, (len(t), 1)))
    return np.hstack(values)


def write_all(folder: Path = HERE) -> list[Path]:
    out = []
    for kind in KINDS:
        path = folder / f"{kind}.bvh"
        path.write_text(format_bvh(build(kind), precision=9))
        out.append(path)
    return out


if __name__ == "__main__":
    for p in write_all():
        print(p)
