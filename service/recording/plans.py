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

from collections import deque
from collections.abc import Mapping, Sequence
from datetime import UTC, datetime
from pathlib import Path
from typing import TYPE_CHECKING

import numpy as np
import rerun as rr
import rerun.blueprint as rrb

from fpca.arrays import FloatArray
from fpca.errors import InputError
from fpca.io.arm_export import resample_motion
from fpca.motion import Trial
from fpca.motion_kernels import ClassKernels
from fpca.planning.baselines import baseline
from fpca.planning.constraints import ConstraintResidual, PlanResult
from fpca.planning.evaluation import EvaluationConfig, TrialEvaluation, reach_task
from fpca.planning.promp_peer import ProMPPeer, promp_available
from fpca.preprocess import resample
from fpca.registration.landmarks import hand_positions
from fpca.robot import NAO_JOINT_NAMES
from service.recording.body import log_nao_bodies, log_trial_bodies, nao_eye, skeleton_of
from service.recording.samples import checked_samples, log_samples
from service.recording.stream import (
    BLACK,
    FRAME,
    OTHER_WIDTH,
    PHASE,
    PLAN_WIDTH,
    REAL_WIDTH,
    TIME,
    Colour,
    close_stream,
    colour,
    legend_view,
    log_legend,
    method_colours,
    open_stream,
    send_curves,
    send_markers,
    stream_bytes,
)

if TYPE_CHECKING:
    from fpca.robot.nao_task import NaoTaskResult

PLAN_APPLICATION_ID = "fpca-plan"
PLAN_ROOT = "/plan"
REAL = "real"
RESERVED_PLAN_PARTS = (REAL, "constraints")  # the other names sit at the leaves, beside a method
REAL_COLOUR = BLACK
TARGET_COLOUR: Colour = (0, 0, 0)
HAND_RADIUS_CM = 0.4
COMPARED = ("quintic", "promp", "mean")  # the baselines every plan recording shows beside the plan
PROMP_SAMPLES = 40  # motions drawn in the class's score region to imitate a ProMP when no trials are at hand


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
    return record_layout(PlanLayout.of(plans, plan_id, reference, frame_rate, dof_names, residuals, hand_paths,
                                       trial), path, rec)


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
        self.samples: FloatArray | None = None  # sampled plans (n, n_frames, n_dof), rad: a fan around the plan
        methods = list(trajectories)
        self.colours = method_colours(methods)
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
                    width = REAL_WIDTH if method == REAL else PLAN_WIDTH if method == self.achieved_by else OTHER_WIDTH
                    send_curves(stream, f"{base}/{quantity}/{part}/{rr.escape_entity_path_part(method)}",
                                values[:, j:j + 1], [method], [self.colours[method]], self.frame_rate, [width])
        for (quantity, dof), points in _markers(self.residuals).items():
            if dof in self.names:
                frames, targets = zip(*points, strict=True)
                send_markers(stream, f"{base}/{quantity}/{rr.escape_entity_path_part(dof)}/constraints", list(frames),
                             list(targets), n_frames, "constraint targets", TARGET_COLOUR, self.frame_rate)
        if self.samples is not None:
            log_samples(stream, base, self.samples, self.names, self.frame_rate)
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

    @property
    def timeline(self) -> str:
        """The time axis of the plots: ``t`` (seconds) with a frame rate, else ``phase`` (normalised time)."""
        return TIME if self.frame_rate is not None else PHASE

    def blueprint(self) -> rrb.Blueprint:
        return rrb.Blueprint(self.container(), *_panels(self.timeline), collapse_panels=False)

    def container(self) -> rrb.Container:
        """Position and velocity per DOF (every method overlaid, targets marked) on the left; the legend, the
        bodies, the hand paths and the constraint table on the right."""
        unit = "rad/s" if self.frame_rate is not None else "rad/frame"

        def plot(quantity: str, dof: str, title: str) -> rrb.TimeSeriesView:
            return rrb.TimeSeriesView(origin=f"{self.base}/{quantity}/{rr.escape_entity_path_part(dof)}", name=title,
                                      plot_legend=rrb.PlotLegend(visible=False))

        x = "s" if self.frame_rate is not None else "normalised time"
        positions = [plot("position", d, f"{d} (rad) over {x}") for d in self.names]
        velocities = [plot("velocity", d, f"{d} velocity ({unit}) over {x}") for d in self.names]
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
        if bodies:  # two side by side; a third (the hand paths) below them, full width
            side.append(rrb.Horizontal(*bodies) if len(bodies) <= 2 else
                        rrb.Vertical(rrb.Horizontal(*bodies[:2]), rrb.Horizontal(*bodies[2:])))
        if self.residuals:
            side.append(rrb.TextDocumentView(origin=f"{self.base}/constraints", name="constraints"))
        shares = [1, 3, 2][: len(side)] if bodies else [1, 3][: len(side)]
        return rrb.Horizontal(curves, rrb.Vertical(*side, row_shares=shares), column_shares=[3, 2],
                              name=self.plan_id)


def comparison_plans(result: PlanResult, kernels: ClassKernels | None = None,
                     demonstrations: Sequence[FloatArray] | None = None, *, seed: int = 0) -> dict[str, FloatArray]:
    """The baselines a plan is shown beside (:data:`COMPARED`), each (n_frames, n_dof), rad, on the plan's frames.

    - ``quintic``: minimum-jerk segments through the plan's position constraints (:func:`baseline`);
    - ``promp``: the ProMP peer conditioned on the same poses, imitated from ``demonstrations`` (trials, each
      (n_frames_i, n_dof)), else from :data:`PROMP_SAMPLES` motions drawn uniformly in the class's score region
      (a kernel set holds no trials); left out without the optional ``movement_primitives``;
    - ``mean``: the class mean motion (all scores zero), from ``kernels``.

    quintic and ProMP need full poses at the first and last frames (:func:`plan_knots`); a plan without them
    gets only the mean.
    """
    n = result.trajectory.shape[0]
    out: dict[str, FloatArray] = {}
    knots = plan_knots(result)
    if knots is not None:
        frames, poses = knots
        out["quintic"] = baseline("quintic", frames, poses, n)
        demos = list(demonstrations) if demonstrations is not None else (
            list(_score_region_samples(kernels, n, seed)) if kernels is not None else [])
        if len(demos) >= 2 and promp_available():
            peer = ProMPPeer(demos, EvaluationConfig.promp_weights, n)
            out["promp"] = peer.plan([f / (n - 1) for f in frames], poses, n)
    if kernels is not None:
        out["mean"] = kernels.mean_trajectory(np.linspace(0.0, 1.0, n))
    return out


def plan_knots(result: PlanResult) -> tuple[list[int], FloatArray] | None:
    """(frames, poses (n_knots, n_dof), rad) of the plan's position constraints that pin every DOF on a whole
    frame, in frame order; None unless the first and the last frame are among them."""
    names = list(result.dof_names)
    n = result.trajectory.shape[0]
    by_frame: dict[int, dict[str, float]] = {}
    for r in result.residuals:
        if r.kind == "position" and float(r.frame).is_integer():
            by_frame.setdefault(int(r.frame), {})[r.joint] = r.target
    frames = sorted(f for f, pose in by_frame.items() if names and all(d in pose for d in names))
    if not frames or frames[0] != 0 or frames[-1] != n - 1:
        return None
    return frames, np.array([[by_frame[f][d] for d in names] for f in frames])


def _score_region_samples(kernels: ClassKernels, n_frames: int, seed: int) -> FloatArray:
    """:data:`PROMP_SAMPLES` motions with scores uniform in the class's score box, (n, n_frames, n_dof), rad."""
    rng = np.random.default_rng(seed)
    scores = rng.uniform(kernels.score_min, kernels.score_max, size=(PROMP_SAMPLES, *kernels.score_min.shape))
    return kernels.trajectories(scores, np.linspace(0.0, 1.0, n_frames))


def reference_on(trial: Trial, n_frames: int, frame_rate: float) -> Trial:
    """The recorded trial resampled to a plan's ``n_frames`` (its skeleton's channels too), so the recorded
    motion, its skeleton and hand path line up frame by frame with the plan's."""
    if trial.n_frames == n_frames:
        return trial
    found = skeleton_of(trial)
    meta: dict[str, object] = {} if found is None else {"bvh": resample_motion(found[0], n_frames)}
    return trial.with_data(resample(trial.data, n_frames), frame_rate, **meta)


def plan_comparison(result: PlanResult, plan_id: str, *, kernels: ClassKernels | None = None,
                    trial: Trial | None = None, demonstrations: Sequence[FloatArray] | None = None,
                    method: str = "plan", samples: FloatArray | None = None) -> PlanLayout:
    """One plan's layout beside its baselines (:func:`comparison_plans`) and, with a recorded ``trial`` of its
    DOF, the recorded motion (resampled to the plan's frames: ``real``), the skeleton and the hand paths; with
    ``samples`` (n, n_frames, n_dof), rad, the sampled plans as a fan around the plan."""
    n = result.trajectory.shape[0]
    plans: dict[str, PlanResult | FloatArray] = {method: result}
    plans |= comparison_plans(result, kernels, demonstrations)
    reference = None
    if trial is not None and trial.n_dof == result.trajectory.shape[1]:
        trial = reference_on(trial, n, result.frame_rate)
        reference = trial.data
    elif trial is not None:
        trial = None
    hands: dict[str, FloatArray] = {}
    if trial is not None:
        found = {m: hand_positions(trial, p.trajectory if isinstance(p, PlanResult) else p) for m, p in plans.items()}
        hands = {REAL: h} if (h := hand_positions(trial)) is not None else {}
        hands |= {m: x for m, x in found.items() if x is not None}
    layout = PlanLayout.of(plans, plan_id, reference, result.frame_rate, result.dof_names or None, None,
                           hands or None, trial)
    if samples is not None:
        layout.samples = checked_samples(samples, layout.names)
    return layout


def record_evaluation_trial(trial_evaluation: TrialEvaluation, trial: Trial, path: str | Path | None = None, *,
                            rec: rr.RecordingStream | None = None) -> Path | None:
    """Record every method's plan for one held-out trial next to the trial itself (``/plan/{trial name}``).

    The constraint table is the trial's reach task (start, via, end poses) as met by the first method; the hand
    paths, the skeleton and NAO's retargeted arm go through the trial's own skeleton (none without one).
    """
    return record_layout(evaluation_layout(trial_evaluation, trial), path, rec)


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
    return rrb.Blueprint(*tabs, *_panels(layouts[0].timeline), collapse_panels=False)


def record_nao_task(tasks: Mapping[str, NaoTaskResult], path: str | Path | None = None, *,
                    rec: rr.RecordingStream | None = None, plan_id: str = "nao_task",
                    kernels: ClassKernels | None = None,
                    demonstrations: Sequence[FloatArray] | None = None) -> Path | None:
    """The thesis's NAO task (table 6.1) planned with each objective beside the baselines of the first
    (:func:`comparison_plans` of ``kernels``, the NAO-joint kernels, and ``demonstrations``): joint angles,
    velocities, the targets, and NAO's arm moving with the plans side by side (``/plan/{plan_id}``)."""
    if not tasks:
        raise InputError("record_nao_task needs at least one planned task", field="tasks")
    plans: dict[str, PlanResult | FloatArray] = {objective: task.plan for objective, task in tasks.items()}
    first = next(iter(tasks.values())).plan
    plans |= comparison_plans(first, kernels, demonstrations)
    return record_plans(plans, plan_id=plan_id, path=path, rec=rec)


def plan_recording_bytes(result: PlanResult, plan_id: str, trial: Trial | None = None,
                         kernels: ClassKernels | None = None, samples: FloatArray | None = None) -> bytes:
    """One plan's recording beside its baselines (:func:`plan_comparison`, with its ``samples``' fan) as the bytes
    of a finished ``.rrd``."""
    layout = plan_comparison(result, plan_id, kernels=kernels, trial=trial, samples=samples)
    return stream_bytes(PLAN_APPLICATION_ID, layout.blueprint(), layout.log)


def record_layout(layout: PlanLayout, path: str | Path | None = None, rec: rr.RecordingStream | None = None
                  ) -> Path | None:
    """Write a plan layout (its blueprint as the default) to ``path`` (closed at the end) or into ``rec``."""
    stream, target = open_stream(layout.blueprint(), "record_plans", path, rec, PLAN_APPLICATION_ID)
    layout.log(stream)
    return close_stream(stream, target)


LIVE_PLANS_KEPT = 5
LIVE_LOG = "/plans"  # TextLog on timeline ``plan``: one line per live plan (its title and how it was solved); also
# at the start of ``t``, ``phase`` and ``frame``, so the whole history shows whichever timeline the plots are on


class LivePlanHistory:
    """The service's live plans: each under its own entity ``/plan/{title}``, titled by number, kernel set,
    version, class and the time (UTC) it was made; the live layout keeps the last ``keep`` as tabs (newest first
    and active) above the log of every plan on the ``plan`` timeline. Not thread-safe: the live stream's lock
    (``LiveRecording.log``) serialises calls."""

    def __init__(self, keep: int = LIVE_PLANS_KEPT) -> None:
        self.layouts: deque[PlanLayout] = deque(maxlen=keep)
        self.count = 0

    def log(self, stream: rr.RecordingStream, result: PlanResult, plan_id: str,
            kernels: ClassKernels | None = None, at: datetime | None = None,
            samples: FloatArray | None = None) -> PlanLayout:
        """Log one plan (``plan_id``: ``name@version/class``) beside its baselines (and its samples' fan) and show
        it first."""
        self.count += 1
        when = (at or datetime.now(UTC)).strftime("%H:%M:%S UTC")
        title = f"#{self.count} {plan_id} {when}"
        layout = plan_comparison(result, title, kernels=kernels, samples=samples)
        layout.log(stream)
        line = (f"{title}: {result.n_frames} frames at {result.frame_rate:g} Hz, objective {result.objective}, "
                f"{result.method} in {1e3 * result.solve_time_s:.2f} ms, max residual {result.max_residual:.1e}")
        at_start = [rr.TimeColumn(TIME, duration=[0.0]), rr.TimeColumn(PHASE, duration=[0.0]),
                    rr.TimeColumn(FRAME, sequence=[0])]
        stream.send_columns(LIVE_LOG, indexes=[rr.TimeColumn("plan", sequence=[self.count]), *at_start],
                            columns=rr.TextLog.columns(text=[line], level=[rr.TextLogLevel.INFO]))
        self.layouts.appendleft(layout)
        stream.send_blueprint(self.blueprint(), make_active=True, make_default=True)
        return layout

    def blueprint(self) -> rrb.Blueprint:
        """The last plans as tabs (newest first, active) over the plan log."""
        tabs = rrb.Tabs(*(layout.container() for layout in self.layouts), active_tab=0)
        log = rrb.TextLogView(origin=LIVE_LOG, name=f"every live plan (timeline 'plan'; last {self.layouts.maxlen} "
                                                    "as tabs above)")
        return rrb.Blueprint(rrb.Vertical(tabs, log, row_shares=[3, 1]), *_panels(self.layouts[0].timeline),
                             collapse_panels=False)


# ----------------------------------------------------------------------------------------------- helpers


def _panels(timeline: str) -> tuple[rrb.TimePanel, rrb.SelectionPanel, rrb.BlueprintPanel]:
    """The panels of every plan layout: the time panel on ``timeline``, all collapsed (the views get the room)."""
    return (rrb.TimePanel(timeline=timeline, state="collapsed"), rrb.SelectionPanel(state="collapsed"),
            rrb.BlueprintPanel(state="collapsed"))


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
