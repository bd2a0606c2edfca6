"""Plans as Rerun recordings: every method's trajectory per DOF next to the recorded one, velocities, the
constraints marked on the curves, and the bodies (the recorded skeleton, NAO's arm) moving with them.

Entity tree (timelines ``frame``, ``phase`` and ``t``, seconds from the first frame)::

    /plan/{id}/position/{dof}/{method}      the method's joint angle, rad (``real``: the recorded trajectory)
    /plan/{id}/position/{dof}/constraints   SeriesPoints: the position targets on this DOF
    /plan/{id}/velocity/{dof}/{method}      its velocity, rad/s (rad/frame without a frame rate)
    /plan/{id}/velocity/{dof}/constraints   SeriesPoints: the velocity targets
    /plan/{id}/legend                       the method colours (the plots keep no legend of their own)
    /plan/{id}/constraints                  TextDocument, target vs achieved per constrained joint value
    /plan/{id}/hand                         ViewCoordinates (Bandai is Y-up)
    /plan/{id}/hand/{method}                LineStrips3D, the hand path of the method, cm
    /plan/{id}/hand/{method}/constrained    Points3D, the hand at the position-constrained frames
    /plan/{id}/skeleton/{method}/bones      LineStrips3D per frame: the recorded skeleton moving (real and plan)
    /plan/{id}/skeleton/{method}/hand       Points3D per frame: its hand (forward kinematics), cm
    /plan/{id}/nao/{method}/arm             LineStrips3D per frame: NAO's right arm (retargeted, or NAO joints)
    /plan/{id}/nao/{method}/hand            Points3D per frame: NAO's hand, mm, torso frame (Z up)
"""

from __future__ import annotations

from collections.abc import Mapping, Sequence
from pathlib import Path
from typing import TYPE_CHECKING

import numpy as np
import rerun as rr
import rerun.blueprint as rrb

from fpca.arrays import FloatArray
from fpca.errors import InputError
from fpca.motion import Trial
from fpca.planning.constraints import ConstraintResidual, PlanResult
from fpca.planning.evaluation import TrialEvaluation, reach_task
from fpca.registration.landmarks import hand_positions
from fpca.robot import NAO_JOINT_NAMES
from service.recording.body import log_nao_bodies, log_trial_bodies, nao_eye, skeleton_of
from service.recording.stream import (
    FRAME,
    GREY,
    Colour,
    close_stream,
    colour,
    legend_view,
    log_legend,
    open_stream,
    recording_bytes,
    send_curves,
    send_markers,
)

if TYPE_CHECKING:
    from fpca.robot.nao_task import NaoTaskResult

PLAN_APPLICATION_ID = "fpca-plan"
PLAN_ROOT = "/plan"
REAL = "real"
RESERVED_PLAN_PARTS = (REAL, "constraints")  # the other names sit at the leaves, beside a method
REAL_COLOUR = GREY
TARGET_COLOUR: Colour = (0, 0, 0)
HAND_RADIUS_CM = 0.4


def record_plans(plans: Mapping[str, PlanResult | FloatArray], *, plan_id: str, reference: FloatArray | None = None,
                 hand_paths: Mapping[str, FloatArray] | None = None, path: str | Path | None = None,
                 rec: rr.RecordingStream | None = None, frame_rate: float | None = None,
                 dof_names: Sequence[str] | None = None,
                 residuals: Sequence[ConstraintResidual] | None = None, trial: Trial | None = None) -> Path | None:
    """Log the plans of one task, by method, under ``/plan/{plan_id}/`` with a layout that compares them.

    Parameters
    ----------
    plans : method name -> a :class:`PlanResult` or a trajectory array (n_frames, n_dof), rad (a baseline)
    plan_id : names the task in the entity tree
    reference : the recorded trajectory (n_frames, n_dof), rad, logged as ``real``
    hand_paths : method name (``real`` for the recording) -> hand positions (n_frames, 3), cm, Y up
    path, rec : a file to write (closed at the end), or a stream to log into (left open)
    frame_rate : Hz, for the ``t`` timeline and the velocities; default the first PlanResult's
    dof_names : default the first PlanResult's, else ``dof_0``, ``dof_1``, ...
    residuals : the constraint table and markers; default the first PlanResult's residuals
    trial : a trial with a skeleton (``meta["bvh"]``, ``meta["arm"]``) of the plans' arm DOF: the skeleton and
        NAO's arm (retargeted) move with the recorded trajectory and the first plan. Plans whose DOF are NAO's
        joints animate NAO's arm directly.

    Returns
    -------
    The ``.rrd`` path when ``path`` was given, else None.
    """
    layout = PlanLayout.of(plans, plan_id, reference, frame_rate, dof_names, residuals, hand_paths, trial)
    stream, target = open_stream(layout.blueprint(), "record_plans", path, rec, PLAN_APPLICATION_ID)
    layout.log(stream)
    return close_stream(stream, target)


class PlanLayout:
    """What one plan recording holds (checked) and how it is laid out; :meth:`log` writes it into a stream."""

    def __init__(self, plan_id: str, trajectories: dict[str, FloatArray], velocities: dict[str, FloatArray],
                 names: list[str], frame_rate: float | None, residuals: Sequence[ConstraintResidual],
                 achieved_by: str, hands: dict[str, FloatArray], trial: Trial | None) -> None:
        self.plan_id = plan_id
        self.base = f"{PLAN_ROOT}/{rr.escape_entity_path_part(plan_id)}"
        self.trajectories, self.velocities, self.names = trajectories, velocities, names
        self.frame_rate, self.residuals, self.achieved_by = frame_rate, residuals, achieved_by
        self.hands, self.trial = hands, trial
        methods = list(trajectories)
        self.colours = {m: REAL_COLOUR if m == REAL else colour(i) for i, m in enumerate(methods)}
        animated = [m for m in methods if m != REAL][:1] + ([REAL] if REAL in trajectories else [])
        self.skeleton: dict[str, FloatArray | None] = ({m: None if m == REAL else trajectories[m] for m in animated}
                         if trial is not None and skeleton_of(trial) is not None and len(names) == 4 else {})
        self.nao = self._nao_trajectories(animated)

    @classmethod
    def of(cls, plans: Mapping[str, PlanResult | FloatArray], plan_id: str, reference: FloatArray | None,
           frame_rate: float | None, dof_names: Sequence[str] | None, residuals: Sequence[ConstraintResidual] | None,
           hand_paths: Mapping[str, FloatArray] | None, trial: Trial | None) -> PlanLayout:
        trajectories = _plan_trajectories(plans, reference)
        results = [p for p in plans.values() if isinstance(p, PlanResult)]
        n_dof = next(iter(trajectories.values())).shape[1]
        names = _plan_dof_names(dof_names, results, n_dof)
        if frame_rate is None and results:
            frame_rate = results[0].frame_rate
        if residuals is None and results:
            residuals = results[0].residuals
        velocities = {m: _velocity_of(plans.get(m), x, frame_rate) for m, x in trajectories.items()}
        achieved_by = next((m for m, p in plans.items() if isinstance(p, PlanResult)), next(iter(plans)))
        hands = {m: _checked_curves(h, f"hand path {m!r}", 3) for m, h in (hand_paths or {}).items()}
        return cls(plan_id, trajectories, velocities, names, frame_rate, residuals or (), achieved_by, hands, trial)

    def _nao_trajectories(self, animated: list[str]) -> dict[str, FloatArray]:
        """NAO joint angles per animated method: the plans themselves when they are NAO's joints, else the trial's
        arm retargeted (recorded and planned) when it has a skeleton."""
        if tuple(self.names) == tuple(NAO_JOINT_NAMES):  # NAO's own plans: every one side by side (up to 3)
            return {m: self.trajectories[m] for m in list(self.trajectories)[:3]}
        if not self.skeleton or self.trial is None:
            return {}
        from fpca.io.arm_export import motion_with_arm_dof
        from fpca.robot import retarget

        found = skeleton_of(self.trial)
        assert found is not None
        motion, arm = found
        return {m: retarget(motion if x is None else motion_with_arm_dof(motion, x, arm), arm).q
                for m, x in self.skeleton.items()}

    @property
    def legend_columns(self) -> int:
        """Methods and the target marker in two rows (the legend view is wide and short)."""
        return max(1, -(-(len(self.colours) + 1) // 2))

    # ------------------------------------------------------------------------------------------- logging

    def log(self, stream: rr.RecordingStream) -> None:
        base, n_frames = self.base, next(iter(self.trajectories.values())).shape[0]
        for j, dof in enumerate(self.names):
            part = rr.escape_entity_path_part(dof)
            for quantity, curves in (("position", self.trajectories), ("velocity", self.velocities)):
                for method, values in curves.items():
                    width = 3.0 if method == self.achieved_by else 1.5
                    send_curves(stream, f"{base}/{quantity}/{part}/{rr.escape_entity_path_part(method)}",
                                values[:, j:j + 1], [method], [self.colours[method]], self.frame_rate, [width])
        for (quantity, dof), points in _markers(self.residuals).items():
            if dof in self.names:
                frames, targets = zip(*points, strict=True)
                send_markers(stream, f"{base}/{quantity}/{rr.escape_entity_path_part(dof)}/constraints", list(frames),
                             list(targets), n_frames, "constraint targets", TARGET_COLOUR, self.frame_rate)
        log_legend(stream, f"{base}/legend", [*self.colours, "constraint target"],
                   [*self.colours.values(), TARGET_COLOUR], columns=self.legend_columns)
        if self.residuals:
            stream.log(f"{base}/constraints", rr.TextDocument(_residual_table(self.residuals, self.achieved_by),
                                                              media_type=rr.MediaType.MARKDOWN), static=True)
        if self.hands:
            self._log_hand_paths(stream)
        if self.skeleton and self.trial is not None:
            log_trial_bodies(stream, f"{base}/skeleton", self.trial, self.skeleton, self.colours)
        if self.nao:
            log_nao_bodies(stream, f"{base}/nao", self.nao, self.colours, self.frame_rate)

    def _log_hand_paths(self, stream: rr.RecordingStream) -> None:
        """Each hand path (n_frames, 3), cm, as a line strip, with points where positions were constrained."""
        base = f"{self.base}/hand"
        stream.log(base, rr.ViewCoordinates.RIGHT_HAND_Y_UP, static=True)
        constrained = _constrained_frames(self.residuals)
        for method, hand in self.hands.items():
            entity = f"{base}/{rr.escape_entity_path_part(method)}"
            tint = self.colours.get(method, colour(len(self.colours)))
            stream.log(entity, rr.LineStrips3D([hand], colors=[tint], radii=HAND_RADIUS_CM), static=True)
            at = [(f, name) for f, name in constrained if f < len(hand)]
            if at:
                stream.log(f"{entity}/constrained", rr.Points3D(hand[[f for f, _ in at]], colors=[tint],
                                                                radii=2.5 * HAND_RADIUS_CM, labels=[n for _, n in at],
                                                                show_labels=False), static=True)

    # ------------------------------------------------------------------------------------------- blueprint

    def blueprint(self) -> rrb.Blueprint:
        return rrb.Blueprint(self.container(), rrb.TimePanel(timeline=FRAME, state="collapsed"),
                             rrb.SelectionPanel(state="collapsed"), rrb.BlueprintPanel(state="collapsed"),
                             collapse_panels=False)

    def container(self) -> rrb.Container:
        """Position and velocity per DOF (every method overlaid, targets marked) on the left; the legend, the
        bodies, the hand paths and the constraint table on the right."""
        unit = "rad/s" if self.frame_rate is not None else "rad/frame"

        def plot(quantity: str, dof: str, title: str) -> rrb.TimeSeriesView:
            return rrb.TimeSeriesView(origin=f"{self.base}/{quantity}/{rr.escape_entity_path_part(dof)}", name=title,
                                      plot_legend=rrb.PlotLegend(visible=False))

        positions = [plot("position", d, f"{d} (rad)") for d in self.names]
        velocities = [plot("velocity", d, f"{d} velocity ({unit})") for d in self.names]
        columns = 2 if len(self.names) <= 4 else 3
        curves = rrb.Vertical(rrb.Grid(*positions, grid_columns=columns), rrb.Grid(*velocities, grid_columns=columns),
                              row_shares=[3, 2])
        bodies: list[rrb.View] = []
        if self.skeleton:
            bodies.append(rrb.Spatial3DView(origin=f"{self.base}/skeleton",
                                            name="skeleton: " + " | ".join(self.skeleton)))
        if self.nao:
            bodies.append(rrb.Spatial3DView(origin=f"{self.base}/nao", name="NAO arm: " + " | ".join(self.nao),
                                            eye_controls=nao_eye(len(self.nao))))
        if self.hands:
            bodies.append(rrb.Spatial3DView(origin=f"{self.base}/hand", name="hand paths (cm)"))
        side: list[rrb.View | rrb.Container] = [legend_view(f"{self.base}/legend", len(self.colours) + 1, "methods",
                                                            self.legend_columns)]
        if bodies:
            side.append(rrb.Horizontal(*bodies) if len(bodies) <= 2 else rrb.Grid(*bodies, grid_columns=2))
        if self.residuals:
            side.append(rrb.TextDocumentView(origin=f"{self.base}/constraints", name="constraints"))
        shares = [1, 3, 2][: len(side)] if bodies else [1, 3][: len(side)]
        return rrb.Horizontal(curves, rrb.Vertical(*side, row_shares=shares), column_shares=[3, 2],
                              name=self.plan_id)


def record_evaluation_trial(trial_evaluation: TrialEvaluation, trial: Trial, path: str | Path | None = None, *,
                            rec: rr.RecordingStream | None = None) -> Path | None:
    """Record every method's plan for one held-out trial next to the trial itself (``/plan/{trial name}``).

    The constraint table is the trial's reach task (start, via, end poses) as met by the first method; the hand
    paths, the skeleton and NAO's retargeted arm go through the trial's own skeleton (none without one).
    """
    layout = evaluation_layout(trial_evaluation, trial)
    stream, target = open_stream(layout.blueprint(), "record_plans", path, rec, PLAN_APPLICATION_ID)
    layout.log(stream)
    return close_stream(stream, target)


def evaluation_layout(trial_evaluation: TrialEvaluation, trial: Trial) -> PlanLayout:
    """The recording of one held-out trial's evaluation (see :func:`record_evaluation_trial`)."""
    if trial.name != trial_evaluation.name or trial.n_frames != trial_evaluation.n_frames:
        raise InputError(f"trial {trial.name!r} ({trial.n_frames} frames) is not the evaluated trial "
                         f"{trial_evaluation.name!r} ({trial_evaluation.n_frames} frames)", field="trial")
    if not trial_evaluation.trajectories:
        raise InputError(f"the evaluation of {trial.name!r} kept no trajectories", field="trajectories")
    first = next(iter(trial_evaluation.trajectories.values()))
    hands = {REAL: hand_positions(trial)} | {m: hand_positions(trial, traj)
                                             for m, traj in trial_evaluation.trajectories.items()}
    return PlanLayout.of(trial_evaluation.trajectories, trial.name, trial.data, trial.frame_rate, trial.dof_names,
                         _position_residuals(trial, first), {m: h for m, h in hands.items() if h is not None}, trial)


def plans_blueprint(layouts: Sequence[PlanLayout]) -> rrb.Blueprint:
    """One tab per plan (a single plan: its layout alone)."""
    if len(layouts) == 1:
        return layouts[0].blueprint()
    tabs = [rrb.Tabs(*(layout.container() for layout in layouts))]
    return rrb.Blueprint(*tabs, rrb.TimePanel(timeline=FRAME, state="collapsed"), rrb.SelectionPanel(state="collapsed"),
                         rrb.BlueprintPanel(state="collapsed"), collapse_panels=False)


def record_nao_task(tasks: Mapping[str, NaoTaskResult], path: str | Path | None = None, *,
                    rec: rr.RecordingStream | None = None, plan_id: str = "nao_task") -> Path | None:
    """The thesis's NAO task (table 6.1) planned with each objective: joint angles, velocities, the targets,
    and NAO's arm moving with each plan side by side (``/plan/{plan_id}``)."""
    if not tasks:
        raise InputError("record_nao_task needs at least one planned task", field="tasks")
    plans = {objective: task.plan for objective, task in tasks.items()}
    return record_plans(plans, plan_id=plan_id, path=path, rec=rec)


def plan_recording_bytes(result: PlanResult, plan_id: str, trial: Trial | None = None) -> bytes:
    """One plan's recording (:func:`record_plans`) as the bytes of a finished ``.rrd`` file."""
    return recording_bytes(lambda path: record_plans({"plan": result}, plan_id=plan_id, path=path, trial=trial))


def log_plan(stream: rr.RecordingStream, result: PlanResult, plan_id: str, *, make_active: bool = True) -> None:
    """One plan into an open stream (the service's live recording), with its layout as the active blueprint."""
    layout = PlanLayout.of({"plan": result}, plan_id, None, None, None, None, None, None)
    layout.log(stream)
    stream.send_blueprint(layout.blueprint(), make_active=make_active, make_default=False)


# ----------------------------------------------------------------------------------------------- helpers


def _velocity_of(plan: PlanResult | FloatArray | None, trajectory: FloatArray, frame_rate: float | None) -> FloatArray:
    """A plan's own (analytic) velocities, else the trajectory's finite differences."""
    return plan.velocities if isinstance(plan, PlanResult) else _velocity(trajectory, frame_rate)


def _velocity(trajectory: FloatArray, frame_rate: float | None) -> FloatArray:
    """Finite-difference velocity of a trajectory (n_frames, n_dof): rad/s with a frame rate, else rad/frame."""
    if trajectory.shape[0] < 2:
        return np.zeros_like(trajectory)
    return np.gradient(trajectory, axis=0) * (frame_rate if frame_rate is not None else 1.0)


def _plan_trajectories(plans: Mapping[str, PlanResult | FloatArray], reference: FloatArray | None
                       ) -> dict[str, FloatArray]:
    """Method -> trajectory (n_frames, n_dof), the reference last as ``real``; one DOF count for all."""
    if not plans:
        raise InputError("record_plans needs at least one plan", field="plans")
    out: dict[str, FloatArray] = {}
    for method, plan in plans.items():
        if method in RESERVED_PLAN_PARTS:
            raise InputError(f"method name {method!r} is reserved in the plan tree {RESERVED_PLAN_PARTS}",
                             field="plans")
        out[method] = _checked_curves(plan.trajectory if isinstance(plan, PlanResult) else plan, method)
    if reference is not None:
        out[REAL] = _checked_curves(reference, "reference")
    n_dof = {t.shape[1] for t in out.values()}
    if len(n_dof) > 1:
        raise InputError(f"plans differ in their DOF count: {sorted(n_dof)}", field="plans")
    return out


def _checked_curves(values: object, what: str, n_columns: int | None = None) -> FloatArray:
    array = np.asarray(values, dtype=np.float64)
    if array.ndim != 2 or array.shape[0] < 1 or (n_columns is not None and array.shape[1] != n_columns):
        shape = f"(n_frames, {n_columns})" if n_columns is not None else "(n_frames, n_dof)"
        raise InputError(f"{what}: expected an array {shape}, got shape {array.shape}", field=what)
    if not np.isfinite(array).all():
        raise InputError(f"{what}: values must be finite", field=what)
    return array


def _plan_dof_names(dof_names: Sequence[str] | None, results: list[PlanResult], n_dof: int) -> list[str]:
    names = list(dof_names) if dof_names is not None else list(results[0].dof_names) if results else []
    if not names:
        return [f"dof_{j}" for j in range(n_dof)]
    if len(names) != n_dof:
        raise InputError(f"{len(names)} DOF names for {n_dof} trajectory columns", field="dof_names")
    return names


def _markers(residuals: Sequence[ConstraintResidual]) -> dict[tuple[str, str], list[tuple[int, float]]]:
    """(quantity, joint) -> [(frame, target)] of the position and velocity constraints."""
    out: dict[tuple[str, str], list[tuple[int, float]]] = {}
    for r in residuals:
        if r.kind in ("position", "velocity"):
            out.setdefault((r.kind, r.joint), []).append((int(round(r.frame)), float(r.target)))
    return out


def _position_residuals(trial: Trial, trajectory: FloatArray) -> tuple[ConstraintResidual, ...]:
    """How ``trajectory`` (n_frames, n_dof), rad, meets the position constraints of the trial's reach task."""
    out = []
    for c in reach_task(trial).constraints:
        if c.kind != "position" or c.frame is None:
            continue
        out += [ConstraintResidual(c.name, c.kind, float(c.frame), joint, float(target), float(trajectory[c.frame, j]))
                for j, (joint, target) in enumerate(zip(trial.dof_names, c.values, strict=True))
                if np.isfinite(target)]
    return tuple(out)


def _constrained_frames(residuals: Sequence[ConstraintResidual]) -> list[tuple[int, str]]:
    """(frame, constraint name) of each position constraint, in order, fractional frames rounded."""
    seen: dict[int, str] = {}
    for r in residuals:
        if r.kind == "position":
            seen.setdefault(int(round(r.frame)), r.constraint)
    return list(seen.items())


def _residual_table(residuals: Sequence[ConstraintResidual], method: str) -> str:
    """Markdown table: one row per constrained joint value, target against what ``method`` achieved."""
    head = ["constraint", "kind", "frame", "joint", "target", "achieved", "residual"]
    rows = [[r.constraint, r.kind, f"{r.frame:g}", r.joint, f"{r.target:+.6f}", f"{r.achieved:+.6f}",
             f"{r.residual:.2e}"] for r in residuals]
    lines = ["| " + " | ".join(r) + " |" for r in [head, ["---"] * len(head), *rows]]
    return (f"Constraints met by **{method}** (rad, rad/s, rad/s^2 by kind; max residual "
            f"{max(r.residual for r in residuals):.2e})\n\n" + "\n".join(lines))
