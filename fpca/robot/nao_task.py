"""The thesis's robot task (Dai 2013, sec. 6.3, table 6.1): learn NAO kernels from human raises, plan the reach.

Two steps:

1. :func:`nao_motion_set` retargets every human right-arm raise onto NAO's right arm
   (:func:`fpca.robot.retarget.retarget`) and keeps the trials that are usable for learning. Where the human
   arm passes beyond NAO's shoulder-roll limit the geometric solution's shoulder pitch flips by more than
   60 deg from one frame to the next; such a flip is not a motion the robot (or a person) makes, and a
   single one dominates a class's functional PCA, so trials with any frame-to-frame jump above
   ``max_jump_deg`` are dropped. Clipping into the limits is kept by default (the clipped angles are what
   NAO can execute), but can be bounded with ``max_clipped_fraction``. Classes left with fewer than
   ``min_class_trials`` trials are dropped too: FPCA needs at least two trials per class.
2. :func:`plan_thesis_task` plans table 6.1 with a class's kernels: 409 frames through the start / target /
   end poses at frames 0 / 200 / 408, zero angular velocity at all three, NAO's joint limits on every frame.

Choices the thesis leaves open
------------------------------
- Frame rate: the thesis does not say at what rate its robot played the 409 frames. The default takes the
  kernels' own timing: the 409 frames span the class's median raise duration
  (``frame_rate = 408 / kernels.duration``; the planner's default), so the plan moves as fast as the people
  did. Pass ``frame_rate`` (e.g. 30.0, the Bandai capture rate: 13.6 s) to choose another.
- Score bounds: off by default. The table's elbow yaw (12.6-23.3 deg) lies outside every retargeted raise
  (a person's arm at rest gives NAO elbow yaw 52-99 deg), so no plan meeting the table stays inside the
  score box of the trials; the Gaussian score prior / velocity shape still keeps the plan humanlike.
- Joint limits: planned against the documented limits shrunk by ``limit_margin`` (1e-6 rad), because the
  planner tolerates 1e-9 rad of violation and a robot export refuses any; the reported check is against the
  documented limits themselves.
"""

from __future__ import annotations

from collections import Counter
from collections.abc import Mapping
from dataclasses import dataclass
from pathlib import Path
from typing import Any

import numpy as np

from fpca.arrays import FloatArray
from fpca.errors import InputError
from fpca.io.arm import ArmJoints
from fpca.io.bvh import BvhMotion
from fpca.motion import MotionSet, Trial
from fpca.motion_kernels import ClassKernels
from fpca.planning.constraints import Constraint, PlanRequest, PlanResult, position, velocity
from fpca.planning.metrics import path_straightness
from fpca.planning.planner import Planner
from fpca.robot.export import export_trajectory
from fpca.robot.nao import (
    NAO_RIGHT,
    THESIS_TABLE_6_1,
    LimitViolation,
    NaoArm,
    check_limits,
    forward_kinematics,
)
from fpca.robot.retarget import Retargeting, retarget

MAX_JUMP_DEG = 30.0
MIN_CLASS_TRIALS = 3
LIMIT_MARGIN = 1e-6  # rad kept clear of each documented joint limit when planning
ACTIVE_TOL = 1e-5  # rad: a joint this close to a limit on some frame counts as touching it
TASK_POINTS = ("start", "target", "end")


# --------------------------------------------------------------------------------------------- the motion set


@dataclass(frozen=True)
class TrialCheck:
    """How one retargeted trial fared.

    Attributes
    ----------
    source, label : of the human trial
    max_jump_deg : largest frame-to-frame change of any NAO joint, deg
    jump_joint : the joint of that change
    jump_frame : the frame it arrives at
    clipped_fraction : share of frames on which clipping into the limits changed some joint
    max_clip_deg : largest change clipping made, deg
    reason : "" if kept, else "jump", "clipped" or "class too small"
    """

    source: str
    label: str
    max_jump_deg: float
    jump_joint: str
    jump_frame: int
    clipped_fraction: float
    max_clip_deg: float
    reason: str = ""

    @property
    def kept(self) -> bool:
        return not self.reason


@dataclass(frozen=True)
class NaoSetReport:
    """Which retargeted trials :func:`nao_motion_set` kept, and why the others were dropped."""

    checks: tuple[TrialCheck, ...]
    max_jump_deg: float
    max_clipped_fraction: float | None
    min_class_trials: int

    @property
    def n_input(self) -> int:
        return len(self.checks)

    @property
    def n_kept(self) -> int:
        return sum(c.kept for c in self.checks)

    @property
    def dropped(self) -> tuple[TrialCheck, ...]:
        return tuple(c for c in self.checks if not c.kept)

    def kept_per_class(self) -> dict[str, int]:
        return dict(Counter(c.label for c in self.checks if c.kept))

    def dropped_by_reason(self) -> dict[str, int]:
        return dict(Counter(c.reason for c in self.dropped))

    def summary(self) -> str:
        kept = ", ".join(f"{k} {n}" for k, n in sorted(self.kept_per_class().items()))
        why = ", ".join(f"{n} {r}" for r, n in sorted(self.dropped_by_reason().items())) or "none"
        clipped = ("clipping not filtered" if self.max_clipped_fraction is None
                   else f"clipped on > {self.max_clipped_fraction:.0%} of frames")
        return (f"kept {self.n_kept} of {self.n_input} retargeted trials ({kept}); dropped: {why} "
                f"(jump: > {self.max_jump_deg:g} deg between frames; {clipped}; class too small: "
                f"< {self.min_class_trials} trials left)")


def _check(trial: Trial, r: Retargeting, nao: NaoArm) -> TrialCheck:
    step = np.degrees(np.abs(np.diff(r.q, axis=0)))  # (n_frames - 1, 4)
    frame, joint = np.unravel_index(int(np.argmax(step)), step.shape)
    clip = np.degrees(np.abs(r.q_unclipped - r.q))
    return TrialCheck(source=trial.source, label=trial.label, max_jump_deg=float(step[frame, joint]),
                      jump_joint=nao.joint_names[joint], jump_frame=int(frame) + 1,
                      clipped_fraction=float(np.mean(np.any(clip > 0.0, axis=1))), max_clip_deg=float(clip.max()))


def _retargeted(trial: Trial, nao: NaoArm) -> Retargeting:
    motion, arm = trial.meta.get("bvh"), trial.meta.get("arm")
    if not isinstance(motion, BvhMotion):
        raise InputError("the trial keeps no BVH motion (meta['bvh']); read it with fpca.io.arm.arm_trial "
                         "or fpca.datasets.bandai.load_bandai", source=trial.source or None, field="meta")
    if arm is not None and not isinstance(arm, ArmJoints | str):
        raise InputError(f"meta['arm'] must be ArmJoints or a preset name, got {type(arm).__name__}",
                         source=trial.source or None, field="meta")
    return retarget(motion, arm, nao=nao)


def nao_motion_set(motion_set: MotionSet, *, max_jump_deg: float = MAX_JUMP_DEG,
                   max_clipped_fraction: float | None = None, min_class_trials: int = MIN_CLASS_TRIALS,
                   nao: NaoArm = NAO_RIGHT) -> tuple[MotionSet, NaoSetReport]:
    """Every human right-arm trial retargeted onto NAO's right arm, keeping those usable for learning.

    Parameters
    ----------
    motion_set : trials read with their BVH motion (``meta["bvh"]``, ``meta["arm"]``), e.g. from
        :func:`fpca.datasets.bandai.load_bandai`
    max_jump_deg : deg; a trial with a larger frame-to-frame change in any NAO joint is dropped ("jump")
    max_clipped_fraction : drop trials on which clipping changed a joint on more than this share of frames
        ("clipped"); None keeps them (their clipped angles are executable)
    min_class_trials : classes left with fewer trials are dropped ("class too small")

    Returns
    -------
    nao_set : MotionSet of the kept trials: data (n_frames, 4) rad in ``nao.joint_names`` order, the human
        trial's label, source and frame rate; ``meta`` keeps the human trial's and adds ``"retargeting"``
    report : NaoSetReport, one check per input trial
    """
    if max_jump_deg <= 0:
        raise InputError(f"max_jump_deg must be positive, got {max_jump_deg}", field="max_jump_deg")
    if max_clipped_fraction is not None and not 0.0 <= max_clipped_fraction <= 1.0:
        raise InputError(f"max_clipped_fraction must be in [0, 1], got {max_clipped_fraction}",
                         field="max_clipped_fraction")
    trials, checks = [], []
    for trial in motion_set:
        r = _retargeted(trial, nao)
        check = _check(trial, r, nao)
        if check.max_jump_deg > max_jump_deg:
            check = _dropped(check, "jump")
        elif max_clipped_fraction is not None and check.clipped_fraction > max_clipped_fraction:
            check = _dropped(check, "clipped")
        checks.append(check)
        trials.append(Trial(data=r.q, dof_names=nao.joint_names, units=("rad",) * 4, frame_rate=r.frame_rate,
                            label=trial.label, source=trial.source, meta={**trial.meta, "retargeting": r}))
    counts = Counter(c.label for c in checks if c.kept)
    checks = [_dropped(c, "class too small") if c.kept and counts[c.label] < min_class_trials else c
              for c in checks]
    report = NaoSetReport(tuple(checks), float(max_jump_deg), max_clipped_fraction, int(min_class_trials))
    kept = [t for t, c in zip(trials, checks, strict=True) if c.kept]
    if not kept:
        raise InputError(f"no trial is usable on NAO: {report.summary()}", field="motion_set")
    return MotionSet(kept), report


def _dropped(check: TrialCheck, reason: str) -> TrialCheck:
    return TrialCheck(**{**check.__dict__, "reason": reason})


# --------------------------------------------------------------------------------------------- the plan


@dataclass(frozen=True, eq=False)
class NaoTaskResult:
    """A plan of the table 6.1 task and how NAO would execute it.

    Attributes
    ----------
    plan : PlanResult; trajectory (n_frames, 4) rad, velocities (n_frames, 4) rad/s
    hand : array, shape (n_frames, 3), mm, NAO's hand centre in the torso frame (forward kinematics)
    straightness : share of the hand path's variance on its first principal component
    limit_violations : every value beyond the documented joint limits (empty for a valid plan)
    limit_clearance : array, shape (4,), rad: each joint's smallest distance to either limit over all frames
    frames : the start / target / end frames
    kernels_label : the class the kernels were learned on ("*" = pooled)
    """

    plan: PlanResult
    hand: FloatArray
    straightness: float
    limit_violations: tuple[LimitViolation, ...]
    limit_clearance: FloatArray
    frames: tuple[int, int, int]
    kernels_label: str

    @property
    def max_residual(self) -> float:
        """Largest equality-constraint residual (rad for positions, rad/s for velocities)."""
        return self.plan.max_residual

    @property
    def frame_rate(self) -> float:
        return self.plan.frame_rate

    @property
    def duration_s(self) -> float:
        return (self.plan.n_frames - 1) / self.plan.frame_rate

    @property
    def active_limits(self) -> tuple[str, ...]:
        """Joints that touch a limit (within ``ACTIVE_TOL`` + the planning margin) on some frame."""
        near = self.limit_clearance <= LIMIT_MARGIN + ACTIVE_TOL
        return tuple(n for n, a in zip(self.plan.dof_names, near, strict=True) if a)

    def summary(self) -> dict[str, object]:
        return {"kernels": self.kernels_label, "method": self.plan.method, "status": self.plan.status,
                "max_residual": self.max_residual, "straightness": self.straightness,
                "limit_violations": len(self.limit_violations), "active_limits": list(self.active_limits),
                "limit_clearance_deg": np.degrees(self.limit_clearance).round(3).tolist(),
                "frame_rate": self.frame_rate, "duration_s": self.duration_s,
                "solve_time_s": self.plan.solve_time_s, "hand_height_mm": self.hand[list(self.frames), 2].tolist()}


def task_constraints(table: Mapping[str, Any], n_frames: int, frame_rate: float) -> tuple[tuple[Constraint, ...],
                                                                                          tuple[int, int, int]]:
    """Position and velocity constraints of the table's start / target / end, and their frames.

    The table's frames are scaled to ``n_frames`` (they are given for ``table["n_frames"]``); its velocity is
    in rad/frame and becomes rad/s with ``frame_rate``.
    """
    try:
        poses = {k: np.asarray(table["poses"][k], dtype=np.float64) for k in TASK_POINTS}
        given = {k: int(table["frames"][k]) for k in TASK_POINTS}
        scale = (n_frames - 1) / (int(table["n_frames"]) - 1)
        speed = float(table.get("velocity", 0.0)) * frame_rate
    except (KeyError, TypeError, ValueError) as exc:
        raise InputError(f"the task table needs poses, frames and n_frames for {TASK_POINTS} ({exc!r})",
                         field="table") from None
    frames = tuple(int(round(given[k] * scale)) for k in TASK_POINTS)
    if not frames[0] < frames[1] < frames[2]:
        raise InputError(f"{n_frames} frames are too few to keep start < target < end (got frames {frames})",
                         field="n_frames")
    cons: list[Constraint] = []
    for k, frame in zip(TASK_POINTS, frames, strict=True):
        cons.append(position(poses[k], frame, name=f"{k} pose"))
        cons.append(velocity(np.full(poses[k].shape, speed), frame, name=f"{k} velocity"))
    return tuple(cons), (frames[0], frames[1], frames[2])


def plan_thesis_task(kernels: ClassKernels, objective: str = "velocity", table: Mapping[str, Any] = THESIS_TABLE_6_1,
                     n_frames: int = 409, frame_rate: float | None = None, *, score_bounds: bool = False,
                     planner: Planner | None = None, nao: NaoArm = NAO_RIGHT) -> NaoTaskResult:
    """Plan the thesis's NAO reach with a class's kernels (learned on NAO joint angles, rad).

    Parameters
    ----------
    kernels : ClassKernels whose DOF are ``nao.joint_names`` (e.g. from :func:`nao_motion_set` + MotionKernels)
    objective : "velocity" (the thesis), "map" or "mix" (see :class:`fpca.planning.constraints.PlanRequest`)
    table : start / target / end poses (rad, ``table["joint_names"]`` order), their frames and velocity
    n_frames : output frames (the table's 409; other lengths scale the constraint frames)
    frame_rate : Hz; None spans the frames over the class's median duration (see the module docstring)
    score_bounds : keep the scores inside the class's score box (off: the table lies outside it)
    planner : a Planner of these kernels to reuse (its caches make repeated plans fast)

    Returns
    -------
    NaoTaskResult
    """
    _check_layout(kernels, table, nao)
    planner = Planner(kernels) if planner is None else planner
    if planner.kernels is not kernels:
        raise InputError("the planner was built for other kernels", field="planner")
    rate = frame_rate if frame_rate is not None else (n_frames - 1) / kernels.duration
    constraints, frames = task_constraints(table, n_frames, rate)
    margin = np.array([LIMIT_MARGIN, -LIMIT_MARGIN])
    request = PlanRequest(n_frames, constraints, frame_rate=rate, joint_limits=np.asarray(nao.limits) + margin,
                          objective=objective, score_bounds=score_bounds)
    plan = planner.plan(request)
    q = plan.trajectory
    clearance = np.minimum(q - nao.lower, nao.upper - q).min(axis=0)
    hand = forward_kinematics(q, nao)["hand"]
    return NaoTaskResult(plan=plan, hand=hand, straightness=path_straightness(hand),
                         limit_violations=tuple(check_limits(q, nao)), limit_clearance=clearance, frames=frames,
                         kernels_label=kernels.label)


def _check_layout(kernels: ClassKernels, table: Mapping[str, Any], nao: NaoArm) -> None:
    if tuple(kernels.dof_names) != tuple(nao.joint_names):
        raise InputError(f"the kernels' DOF {kernels.dof_names} are not NAO's joints {nao.joint_names}; learn them "
                         "on nao_motion_set(...)", field="dof_names")
    if set(kernels.units) != {"rad"}:
        raise InputError(f"the kernels' units must be rad, got {kernels.units}", field="units")
    names = tuple(table.get("joint_names", nao.joint_names))
    if names != tuple(nao.joint_names):
        raise InputError(f"the table's joints {names} are not NAO's {nao.joint_names}", field="table")


def export_nao_plan(result: NaoTaskResult, out_dir: str | Path, stem: str = "nao_table_6_1", *,
                    nao: NaoArm = NAO_RIGHT) -> tuple[Path, Path]:
    """Write the plan for the robot as ``<stem>.json`` and ``<stem>.csv`` in ``out_dir`` (created if missing).

    Frame ``i`` is at ``i / result.frame_rate`` s; angles in rad (see :mod:`fpca.robot.export`).
    """
    out = Path(out_dir)
    q, rate = result.plan.trajectory, result.frame_rate
    json_path = export_trajectory(q, rate, out / f"{stem}.json", fmt="json", arm=nao)
    csv_path = export_trajectory(q, rate, out / f"{stem}.csv", fmt="csv", arm=nao)
    return json_path, csv_path


__all__ = [
    "NaoSetReport",
    "NaoTaskResult",
    "TrialCheck",
    "export_nao_plan",
    "nao_motion_set",
    "plan_thesis_task",
    "task_constraints",
]
