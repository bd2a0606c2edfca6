"""What the project makes of a BVH recording before anyone analyses it (``fpca inspect``).

The arm chain found and why, the up axis, the length unit assumed, frame rate and count, the four DOF with
their ranges, the shoulder's Euler order and its distance from gimbal lock, and warnings: frame-to-frame
jumps of a DOF faster than :data:`MAX_DOF_SPEED`, channels of the arm that sit at their extreme value for
:data:`CLIP_RUN` frames or more (clipped), a shoulder order close to gimbal lock.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from fpca.arrays import FloatArray
from fpca.io.arm import (
    TAIT_BRYAN_ORDERS,
    ArmLocation,
    ArmSelection,
    arm_dof,
    arm_length,
    choose_shoulder_order,
    gimbal_margin,
    locate_arm,
    shoulder_rotations,
    vertical_axis,
)
from fpca.io.bvh import BvhMotion
from fpca.io.rig_units import CM_PER_UNIT, detect_unit
from fpca.io.skeleton import AXES, axis_name

MAX_DOF_SPEED = np.radians(1000.0)  # rad/s; a person's shoulder or elbow stays well below (a fast wave: ~600 deg/s)
CLIP_RUN = 5  # frames at a channel's extreme value that read as clipping
GIMBAL_WARNING = np.radians(10.0)  # rad from gimbal lock
MAX_LISTED = 5  # warnings of one kind listed


@dataclass(frozen=True)
class RecordingInspection:
    """The findings; angles in rad, lengths in cm. :meth:`to_dict` is the JSON of ``fpca inspect --json``."""

    source: str
    location: ArmLocation
    up_axis: str
    unit: str
    unit_detected: bool
    frame_rate: float
    n_frames: int
    dof: FloatArray
    segment_cm: tuple[float, float]
    shoulder_order: str
    gimbal_margin: float
    best_order: str
    best_margin: float
    warnings: tuple[str, ...]
    recorded_order: str = ""  # the upper arm's own rotation-channel order in the file (ZXY in Bandai)
    recorded_margin: float = float("nan")  # rad from gimbal lock in that order

    @property
    def dof_names(self) -> tuple[str, ...]:
        return self.location.joints.dof_names

    def to_dict(self) -> dict[str, object]:
        arm = self.location.joints
        return {
            "source": self.source,
            "arm": {"shoulder": arm.shoulder, "upper_arm": arm.upper_arm, "forearm": arm.forearm, "hand": arm.hand},
            "side": arm.side, "mirror": list(arm.mirror) if arm.mirror is not None else None,
            "found_by": self.location.found_by, "reasons": list(self.location.reasons),
            "up_axis": self.up_axis, "unit": self.unit, "unit_detected": self.unit_detected,
            "frame_rate": self.frame_rate, "n_frames": self.n_frames,
            "upper_arm_cm": self.segment_cm[0], "forearm_cm": self.segment_cm[1],
            "dof_names": list(self.dof_names), "dof_units": ["rad"] * 4,
            "dof_min": [float(v) for v in self.dof.min(axis=0)], "dof_max": [float(v) for v in self.dof.max(axis=0)],
            "shoulder_order": self.shoulder_order, "gimbal_margin_deg": float(np.degrees(self.gimbal_margin)),
            "best_shoulder_order": self.best_order, "best_gimbal_margin_deg": float(np.degrees(self.best_margin)),
            "recorded_shoulder_order": self.recorded_order,
            "recorded_gimbal_margin_deg": float(np.degrees(self.recorded_margin)),
            "warnings": list(self.warnings),
        }


def inspect_recording(motion: BvhMotion, selection: ArmSelection | None = None) -> RecordingInspection:
    """Find the arm and describe the recording (see the module docstring)."""
    sel = selection or ArmSelection()
    location = locate_arm(motion, sel)
    chain = location.joints
    finding = location.finding
    up = axis_name(finding.up) if finding is not None and finding.up is not None else AXES[vertical_axis(motion)]
    unit = sel.unit or detect_unit(arm_length(motion, chain))
    sk = motion.skeleton
    segments = tuple(float(np.linalg.norm(motion.local_translations(sk.index(j))[0]) * CM_PER_UNIT[unit])
                     for j in (chain.forearm, chain.hand))
    dof = arm_dof(motion, chain)
    rot = shoulder_rotations(motion, chain)
    margin = gimbal_margin(rot, chain.shoulder_order)
    best = choose_shoulder_order([rot])
    recorded = sk.joints[sk.index(chain.upper_arm)].rotation_order.upper()
    warnings = list(location.warnings)
    warnings += _jumps(dof, chain.dof_names, motion.frame_rate)
    warnings += _clipped(motion, chain.joints)
    if margin < GIMBAL_WARNING:
        warnings.append(f"shoulder order {chain.shoulder_order} comes within {np.degrees(margin):.1f} deg of gimbal "
                        f"lock; {best} keeps {np.degrees(gimbal_margin(rot, best)):.1f} deg")
    return RecordingInspection(motion.source, location, up, unit, sel.unit is None, motion.frame_rate,
                               motion.n_frames, dof, (segments[0], segments[1]), chain.shoulder_order, margin, best,
                               gimbal_margin(rot, best), tuple(warnings), recorded,
                               gimbal_margin(rot, recorded) if recorded in TAIT_BRYAN_ORDERS else float("nan"))


def _order_line(inspection: RecordingInspection) -> str:
    """Which Euler order the shoulder DOF use and why: the project's fixed order (so DOF of every recording mean
    the same), its distance from gimbal lock here, the file's own order's, and the order that would be farthest
    on this recording alone (a per-recording choice would change what the DOF mean between recordings)."""
    used = (f"shoulder DOF in {inspection.shoulder_order} order (the same for every recording): "
            f"{np.degrees(inspection.gimbal_margin):.1f} deg from gimbal lock")
    if inspection.recorded_order and np.isfinite(inspection.recorded_margin):
        used += (f"; the file's own {inspection.recorded_order} order: "
                 f"{np.degrees(inspection.recorded_margin):.1f} deg")
    if inspection.best_order != inspection.shoulder_order:
        used += (f"; {inspection.best_order} would keep {np.degrees(inspection.best_margin):.1f} deg on this "
                 "recording alone, but one order serves a whole data set (docs: the arm's 4 DOF)")
    return used


def _jumps(dof: FloatArray, names: tuple[str, ...], frame_rate: float) -> list[str]:
    steps = np.abs(np.diff(dof, axis=0))
    frames, cols = np.nonzero(steps > MAX_DOF_SPEED / frame_rate)
    out = [f"jump: {names[c]} changes by {np.degrees(steps[f, c]):.1f} deg between frames {f} and {f + 1}"
           for f, c in zip(frames[:MAX_LISTED], cols[:MAX_LISTED], strict=True)]
    if len(frames) > MAX_LISTED:
        out.append(f"jump: {len(frames) - MAX_LISTED} more")
    return out


def _clipped(motion: BvhMotion, joints: tuple[str, ...]) -> list[str]:
    out = []
    for joint in joints:
        start, channels = motion.channels_of(joint)
        for k, channel in enumerate(channels):
            values = motion.frames[:, start + k]
            if np.ptp(values) <= 1e-9:
                continue
            for extreme, word in ((values.max(), "maximum"), (values.min(), "minimum")):
                run, first = _longest_run(values == extreme)
                if run >= CLIP_RUN:
                    out.append(f"clipped: {joint}.{channel} stays at its {word} {extreme:.3f} for {run} frames "
                               f"(from frame {first})")
    return out[:MAX_LISTED]


def _longest_run(mask: np.ndarray) -> tuple[int, int]:
    """(length, first index) of the longest run of True."""
    best, best_start, run, start = 0, 0, 0, 0
    for i, v in enumerate(mask):
        if v:
            if run == 0:
                start = i
            run += 1
            if run > best:
                best, best_start = run, start
        else:
            run = 0
    return best, best_start


def dof_csv(inspection: RecordingInspection) -> str:
    """The DOF per frame as CSV: a ``frame`` column, then one column per DOF (rad)."""
    lines = [",".join(("frame", *inspection.dof_names))]
    lines += [",".join((str(i), *(f"{v:.9g}" for v in row))) for i, row in enumerate(inspection.dof)]
    return "\n".join(lines) + "\n"


def inspection_text(inspection: RecordingInspection) -> str:
    """The human-readable summary."""
    arm = inspection.location.joints
    lines = [f"{inspection.source}: {inspection.n_frames} frames at {inspection.frame_rate:.4g} fps "
             f"({inspection.n_frames / inspection.frame_rate:.2f} s)",
             f"{arm.side} arm: {' > '.join(arm.joints)} (found by {inspection.location.found_by}"
             f"{', mirrored into the right arm convention' if arm.mirror else ''})"]
    lines += [f"  - {r}" for r in inspection.location.reasons]
    lines += [f"up axis {inspection.up_axis}; length unit {inspection.unit} "
              f"({'detected from the arm size' if inspection.unit_detected else 'given'}): upper arm "
              f"{inspection.segment_cm[0]:.1f} cm, forearm {inspection.segment_cm[1]:.1f} cm",
              _order_line(inspection),
              "DOF (deg):"]
    for name, lo, hi in zip(inspection.dof_names, inspection.dof.min(axis=0), inspection.dof.max(axis=0), strict=True):
        lines.append(f"  {name:22s} {np.degrees(lo):8.1f} .. {np.degrees(hi):7.1f}")
    lines += [f"warning: {w}" for w in inspection.warnings] or ["no warnings"]
    return "\n".join(lines)
