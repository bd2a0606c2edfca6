"""The analysis as a Rerun recording: what ``fpca analyze`` found, laid out the way the method reads.

Entity tree (timeline ``frame`` is the index on the common, length-normalised frame grid)::

    /analysis/pca/variance                      BarChart, variance ratio of every principal posture
    /analysis/pca/postures                      TextDocument, posture x DOF loadings with DOF names
    /analysis/pca/postures/posture_{k}          BarChart, loadings of kept posture k over the DOF
    /analysis/trials/{class}                    one wide time series: every DOF of every trial of the class
    /analysis/fpca/posture_{k}/mean             mean function mu_k on the grid
    /analysis/fpca/posture_{k}/harmonic_{l}     harmonic xi_kl on the grid (first few)
    /analysis/fpca/posture_{k}/variance         BarChart, explained-variance ratio per harmonic
    /analysis/scores                            Points3D, first three pooled scores of posture 0 per trial
    /analysis/recovery_error                    BarChart, mean RMS recovery error for 0..n harmonics
    /analysis/outliers                          TextLog, one entry per flagged trial (timeline ``trial``)
    /analysis/recognition                       TextDocument, the recognition table

Postures and harmonics are numbered from 0 everywhere here (the thesis's tables count from 1).
Curves go out with ``send_columns`` as wide entities (names logged once as static ``SeriesLines``):
per-frame ``log`` calls are three orders of magnitude slower. Everything else is static.

Plans (:func:`record_plans`; timelines ``frame`` and ``t``, seconds from the first frame)::

    /plan/{id}/{method}                         one wide time series per method: its joint trajectory, rad
    /plan/{id}/real                             the recorded trajectory the plans are compared with
    /plan/{id}/constraints                      TextDocument, target vs achieved per constrained joint value
    /plan/{id}/hand                             ViewCoordinates (Bandai is Y-up)
    /plan/{id}/hand/{method}                    LineStrips3D, the hand path of the method, cm
    /plan/{id}/hand/{method}/constrained        Points3D, the hand at the position-constrained frames
"""

from __future__ import annotations

import tempfile
from collections.abc import Callable, Mapping, Sequence
from pathlib import Path

import numpy as np
import rerun as rr
import rerun.blueprint as rrb

from fpca.analysis import AnalysisReport
from fpca.arrays import FloatArray
from fpca.errors import InputError
from fpca.motion import MotionSet, Trial
from fpca.motion_kernels import ClassKernels
from fpca.planning.constraints import ConstraintResidual, PlanResult
from fpca.planning.evaluation import TrialEvaluation, hand_positions, reach_task
from fpca.preprocess import length_normalise

APPLICATION_ID = "fpca-analysis"
ROOT = "/analysis"
HARMONICS_SHOWN = 5
FRAME = "frame"
TIME = "t"
PLAN_APPLICATION_ID = "fpca-plan"
PLAN_ROOT = "/plan"
REAL = "real"
RESERVED_PLAN_PARTS = (REAL, "constraints", "hand")
# Tableau-like, distinct on the viewer's dark background; the recording itself is grey.
METHOD_COLOURS = ((31, 119, 180), (255, 127, 14), (44, 160, 44), (214, 39, 40), (148, 103, 189),
                  (140, 86, 75), (227, 119, 194), (188, 189, 34), (23, 190, 207))
REAL_COLOUR = (200, 200, 200)
HAND_RADIUS_CM = 0.4


def make_recording(application_id: str = APPLICATION_ID, recording_id: str | None = None) -> rr.RecordingStream:
    """A recording stream of its own (never the global one), so concurrent jobs cannot mix their data."""
    return rr.RecordingStream(application_id, recording_id=recording_id)


def record_analysis(report: AnalysisReport, motion_set_after_preprocess: MotionSet | None = None, *,
                    path: str | Path | None = None, recording_id: str | None = None,
                    rec: rr.RecordingStream | None = None) -> Path | None:
    """Log an analysis report (and optionally its preprocessed trials) to Rerun.

    Parameters
    ----------
    report : the result of :func:`fpca.analysis.analyze`
    motion_set_after_preprocess : the trials the kernels were learned from (segmented and length-normalised);
        resampled to the report's frame grid if their lengths differ. None: no ``/analysis/trials``.
    path : write a complete ``.rrd`` file here (the stream's sinks are closed at the end).
    recording_id : for a new stream; ignored when ``rec`` is given.
    rec : log into this stream instead of a new one. Without ``path`` its sinks are left open and the
        blueprint is sent as the default one; the caller flushes.

    Returns
    -------
    The ``.rrd`` path when ``path`` was given, else None.
    """
    stream, target = _open(analysis_blueprint(report.kernels.pooled_.n_postures), "record_analysis", path, rec,
                           APPLICATION_ID, recording_id)
    log_principal_postures(stream, report)
    if motion_set_after_preprocess is not None:
        log_trials(stream, motion_set_after_preprocess, report.kernels.n_frames_)
    log_motion_kernels(stream, report.kernels.pooled_, report.kernels.grid_)
    log_scores(stream, report)
    log_recovery_error(stream, report.recovery_error)
    log_outliers(stream, report)
    stream.log(f"{ROOT}/recognition", rr.TextDocument(_monospace(report.recognition_text()),
                                                      media_type=rr.MediaType.MARKDOWN), static=True)
    return _close(stream, target)


def _open(blueprint: rrb.Blueprint, caller: str, path: str | Path | None, rec: rr.RecordingStream | None,
          application_id: str, recording_id: str | None = None) -> tuple[rr.RecordingStream, Path | None]:
    """The stream to log into, writing to ``path`` if given, with ``blueprint`` as its default layout."""
    if path is None and rec is None:
        raise InputError(f"{caller} needs a file path or a recording stream to log into", field="path")
    stream = rec if rec is not None else make_recording(application_id, recording_id)
    target = Path(path) if path is not None else None
    if target is not None:
        stream.save(target, default_blueprint=blueprint)
    else:
        stream.send_blueprint(blueprint, make_active=False, make_default=True)
    return stream, target


def _close(stream: rr.RecordingStream, target: Path | None) -> Path | None:
    """Finish the file, if there is one; a caller's own stream without a file is left open."""
    if target is None:
        return None
    stream.flush()
    stream.disconnect()  # closing the file sink writes the footer; without it the file is unreadable by RrdReader
    return target


def analysis_blueprint(n_postures: int) -> rrb.Blueprint:
    """Opens on the posture variance, the harmonics of each posture, the score space and the text."""
    harmonics = [rrb.TimeSeriesView(origin=f"{ROOT}/fpca/posture_{k}", name=f"posture {k}: mean + harmonics")
                 for k in range(n_postures)]
    return rrb.Blueprint(
        rrb.Horizontal(
            rrb.Vertical(
                rrb.BarChartView(origin=f"{ROOT}/pca/variance", name="principal-posture variance"),
                rrb.Tabs(*harmonics, rrb.TimeSeriesView(origin=f"{ROOT}/trials", name="trials")),
                row_shares=[1, 2],
            ),
            rrb.Vertical(
                rrb.Spatial3DView(origin=f"{ROOT}/scores", name="scores of posture 0"),
                rrb.Tabs(rrb.TextDocumentView(origin=f"{ROOT}/recognition", name="recognition"),
                         rrb.TextLogView(origin=f"{ROOT}/outliers", name="outliers")),
            ),
        ),
        collapse_panels=False,
    )


def log_principal_postures(rec: rr.RecordingStream, report: AnalysisReport) -> None:
    """Variance ratio of every posture, and the kept postures' loadings (unitless, rows of unit length)."""
    ratios = np.array([row.variance_ratio for row in report.posture_table])
    rec.log(f"{ROOT}/pca/variance", rr.BarChart(ratios, abscissa=np.arange(ratios.size)), static=True)
    pooled = report.kernels.pooled_
    dof = np.arange(len(pooled.dof_names))
    for k, loading in enumerate(pooled.postures):
        rec.log(f"{ROOT}/pca/postures/posture_{k}", rr.BarChart(loading, abscissa=dof), static=True)
    rec.log(f"{ROOT}/pca/postures", rr.TextDocument(_loadings_table(pooled, ratios),
                                                    media_type=rr.MediaType.MARKDOWN), static=True)


def log_trials(rec: rr.RecordingStream, motion_set: MotionSet, n_frames: int) -> None:
    """Every trial's joint curves, one wide entity per class; series named ``trial/dof`` (DOF units)."""
    if any(t.n_frames != n_frames for t in motion_set):
        motion_set = length_normalise(motion_set, n_frames)
    data = motion_set.as_array()  # (n_trials, n_frames, n_dof)
    labels = np.asarray(motion_set.labels)
    names = [t.name for t in motion_set]
    for label in motion_set.classes:
        members = np.flatnonzero(labels == label)
        curves = data[members].transpose(1, 0, 2).reshape(n_frames, -1)  # (n_frames, n_members * n_dof)
        series = [f"{names[i]}/{d}" for i in members for d in motion_set.dof_names]
        _send_curves(rec, f"{ROOT}/trials/{rr.escape_entity_path_part(label)}", curves, series)


def log_motion_kernels(rec: rr.RecordingStream, kernels: ClassKernels, grid: FloatArray,
                       n_shown: int = HARMONICS_SHOWN) -> None:
    """Mean function and first harmonics of each posture on ``grid`` (n_frames,), and harmonic variance."""
    design = kernels.basis.design(grid)  # (n_frames, n_basis)
    for k, pk in enumerate(kernels.posture_kernels):
        base = f"{ROOT}/fpca/posture_{k}"
        _send_curves(rec, f"{base}/mean", (design @ pk.mean)[:, None], [f"posture {k} mean"])
        for h in range(min(n_shown, pk.n_harmonics)):
            _send_curves(rec, f"{base}/harmonic_{h}", (design @ pk.harmonics[h])[:, None], [f"harmonic {h}"])
        ratio = pk.explained_variance_ratio
        rec.log(f"{base}/variance", rr.BarChart(ratio, abscissa=np.arange(ratio.size)), static=True)


def log_scores(rec: rr.RecordingStream, report: AnalysisReport) -> None:
    """Each trial as a point at its first three pooled scores of posture 0, coloured by class."""
    kernels = report.kernels
    scores = kernels.scores_[:, 0, :3]
    positions = np.zeros((scores.shape[0], 3))
    positions[:, : scores.shape[1]] = scores  # fewer than three harmonics: the rest stay on the plane
    classes = list(dict.fromkeys(kernels.labels_))
    class_ids = np.array([classes.index(label) for label in kernels.labels_])
    rec.log(f"{ROOT}/scores", rr.AnnotationContext([rr.AnnotationInfo(id=i, label=c) for i, c in enumerate(classes)]),
            static=True)
    radius = 0.01 * float(np.ptp(positions[:, 0])) or 0.01
    rec.log(f"{ROOT}/scores", rr.Points3D(positions, class_ids=class_ids, labels=list(kernels.trial_names_),
                                          radii=radius, show_labels=False), static=True)


def log_recovery_error(rec: rr.RecordingStream, recovery_error: FloatArray) -> None:
    """Mean RMS error (DOF units) of recovering the trials with 0, 1, ..., n harmonics."""
    rec.log(f"{ROOT}/recovery_error", rr.BarChart(recovery_error, abscissa=np.arange(recovery_error.size)),
            static=True)


def log_outliers(rec: rr.RecordingStream, report: AnalysisReport) -> None:
    """One warning per flagged trial, on timeline ``trial`` (the trial's index), with its reasons."""
    flagged = report.outliers.flagged
    if not flagged:
        return
    text = [f"{f.name} [{f.label}]: " + "; ".join(f.reasons) if f.label else f"{f.name}: " + "; ".join(f.reasons)
            for f in flagged]
    rec.send_columns(f"{ROOT}/outliers", indexes=[rr.TimeColumn("trial", sequence=[f.index for f in flagged])],
                     columns=rr.TextLog.columns(text=text, level=[rr.TextLogLevel.WARN] * len(flagged)))


# ----------------------------------------------------------------------------------------------- plans


def record_plans(plans: Mapping[str, PlanResult | FloatArray], *, plan_id: str, reference: FloatArray | None = None,
                 hand_paths: Mapping[str, FloatArray] | None = None, path: str | Path | None = None,
                 rec: rr.RecordingStream | None = None, frame_rate: float | None = None,
                 dof_names: Sequence[str] | None = None,
                 residuals: Sequence[ConstraintResidual] | None = None) -> Path | None:
    """Log the plans of one task, by method, under ``/plan/{plan_id}/`` with a layout that compares them.

    Parameters
    ----------
    plans : method name -> a :class:`PlanResult` or a trajectory array (n_frames, n_dof), rad (a baseline)
    plan_id : names the task in the entity tree
    reference : the recorded trajectory (n_frames, n_dof), rad, logged as ``real``
    hand_paths : method name (``real`` for the recording) -> hand positions (n_frames, 3), cm, Y up
    path, rec : as in :func:`record_analysis`
    frame_rate : Hz, for the ``t`` timeline; default the first PlanResult's (none: ``frame`` only)
    dof_names : series names; default the first PlanResult's, else ``dof_0``, ``dof_1``, ...
    residuals : the constraint table; default the first PlanResult's residuals

    Returns
    -------
    The ``.rrd`` path when ``path`` was given, else None.
    """
    trajectories = _plan_trajectories(plans, reference)
    results = [p for p in plans.values() if isinstance(p, PlanResult)]
    n_dof = next(iter(trajectories.values())).shape[1]
    names = _plan_dof_names(dof_names, results, n_dof)
    if frame_rate is None and results:
        frame_rate = results[0].frame_rate
    if residuals is None and results:
        residuals = results[0].residuals
    achieved_by = next((m for m, p in plans.items() if isinstance(p, PlanResult)), next(iter(plans)))
    hands = _checked_hand_paths(hand_paths or {})
    base = f"{PLAN_ROOT}/{rr.escape_entity_path_part(plan_id)}"
    stream, target = _open(plan_blueprint(base, list(trajectories), names, bool(hands)), "record_plans", path, rec,
                           PLAN_APPLICATION_ID)
    for i, (method, trajectory) in enumerate(trajectories.items()):
        _send_curves(stream, f"{base}/{rr.escape_entity_path_part(method)}", trajectory,
                     [f"{method}/{d}" for d in names], frame_rate, _method_colour(method, i))
    if residuals:
        stream.log(f"{base}/constraints", rr.TextDocument(_residual_table(residuals, achieved_by),
                                                          media_type=rr.MediaType.MARKDOWN), static=True)
    if hands:
        log_hand_paths(stream, f"{base}/hand", hands, list(trajectories), residuals or ())
    return _close(stream, target)


def record_evaluation_trial(trial_evaluation: TrialEvaluation, trial: Trial, path: str | Path | None = None, *,
                            rec: rr.RecordingStream | None = None) -> Path | None:
    """Record every method's plan for one held-out trial next to the trial itself (``/plan/{trial name}``).

    The constraint table is the trial's reach task (start, via, end poses) as met by the first method, and the
    hand paths go through the trial's own skeleton (none for trials without one).
    """
    if trial.name != trial_evaluation.name or trial.n_frames != trial_evaluation.n_frames:
        raise InputError(f"trial {trial.name!r} ({trial.n_frames} frames) is not the evaluated trial "
                         f"{trial_evaluation.name!r} ({trial_evaluation.n_frames} frames)", field="trial")
    if not trial_evaluation.trajectories:
        raise InputError(f"the evaluation of {trial.name!r} kept no trajectories", field="trajectories")
    first = next(iter(trial_evaluation.trajectories.values()))
    hands = {REAL: hand_positions(trial)} | {m: hand_positions(trial, traj)
                                             for m, traj in trial_evaluation.trajectories.items()}
    return record_plans(trial_evaluation.trajectories, plan_id=trial.name, reference=trial.data,
                        hand_paths={m: h for m, h in hands.items() if h is not None}, path=path, rec=rec,
                        frame_rate=trial.frame_rate, dof_names=trial.dof_names,
                        residuals=_position_residuals(trial, first))


def plan_blueprint(base: str, methods: list[str], dof_names: Sequence[str], hand: bool) -> rrb.Blueprint:
    """One time-series view per DOF with every method overlaid (each method's other DOF hidden), the hand
    paths in 3D and the constraint table."""
    curves = [f"{base}/{rr.escape_entity_path_part(m)}" for m in methods]
    only = np.eye(len(dof_names), dtype=bool)
    per_dof = [rrb.TimeSeriesView(origin=base, contents=curves, name=d,
                                  overrides={e: rr.SeriesLines.from_fields(visible_series=only[j]) for e in curves})
               for j, d in enumerate(dof_names)]
    side: list[rrb.View] = [rrb.TextDocumentView(origin=f"{base}/constraints", name="constraints")]
    if hand:
        side.insert(0, rrb.Spatial3DView(origin=f"{base}/hand", name="hand paths"))
    return rrb.Blueprint(rrb.Horizontal(rrb.Grid(*per_dof), rrb.Vertical(*side), column_shares=[3, 2]),
                         collapse_panels=False)


def log_hand_paths(rec: rr.RecordingStream, base: str, hands: Mapping[str, FloatArray], methods: list[str],
                   residuals: Sequence[ConstraintResidual]) -> None:
    """Each hand path (n_frames, 3), cm, as a line strip, with points where positions were constrained."""
    rec.log(base, rr.ViewCoordinates.RIGHT_HAND_Y_UP, static=True)
    constrained = _constrained_frames(residuals)
    for method, hand in hands.items():
        entity = f"{base}/{rr.escape_entity_path_part(method)}"
        colour = _method_colour(method, methods.index(method) if method in methods else len(methods))
        rec.log(entity, rr.LineStrips3D([hand], colors=[colour], radii=HAND_RADIUS_CM, labels=[method]), static=True)
        at = [(f, name) for f, name in constrained if f < len(hand)]
        if at:
            rec.log(f"{entity}/constrained", rr.Points3D(hand[[f for f, _ in at]], colors=[colour],
                                                         radii=2.5 * HAND_RADIUS_CM, labels=[n for _, n in at],
                                                         show_labels=False), static=True)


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


def _checked_hand_paths(hand_paths: Mapping[str, FloatArray]) -> dict[str, FloatArray]:
    return {method: _checked_curves(hand, f"hand path {method!r}", 3) for method, hand in hand_paths.items()}


def _plan_dof_names(dof_names: Sequence[str] | None, results: list[PlanResult], n_dof: int) -> list[str]:
    names = list(dof_names) if dof_names is not None else list(results[0].dof_names) if results else []
    if not names:
        return [f"dof_{j}" for j in range(n_dof)]
    if len(names) != n_dof:
        raise InputError(f"{len(names)} DOF names for {n_dof} trajectory columns", field="dof_names")
    return names


def _method_colour(method: str, index: int) -> tuple[int, int, int]:
    return REAL_COLOUR if method == REAL else METHOD_COLOURS[index % len(METHOD_COLOURS)]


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


def _send_curves(rec: rr.RecordingStream, entity: str, values: FloatArray, names: list[str],
                 frame_rate: float | None = None, colour: tuple[int, int, int] | None = None) -> None:
    """Curves ``values`` (n_frames, n_series) as one wide entity on the ``frame`` timeline, and on ``t``
    (seconds) when ``frame_rate`` (Hz) is given; ``colour`` (RGB) for every series, else the viewer's."""
    n_frames, n_series = values.shape
    colours = [colour] * n_series if colour is not None else None
    rec.log(entity, rr.SeriesLines(names=names, colors=colours), static=True)
    frames = np.arange(n_frames)
    indexes = [rr.TimeColumn(FRAME, sequence=frames)]
    if frame_rate is not None:
        indexes.append(rr.TimeColumn(TIME, duration=frames / frame_rate))
    rec.send_columns(entity, indexes=indexes,
                     columns=rr.Scalars.columns(scalars=np.ascontiguousarray(values).reshape(-1))
                     .partition([n_series] * n_frames))


def _loadings_table(kernels: ClassKernels, ratios: FloatArray) -> str:
    """Markdown table: one row per kept posture (its variance %), one column per DOF (name and unit)."""
    head = ["posture", "variance %", *(f"{n} ({u})" for n, u in zip(kernels.dof_names, kernels.units, strict=True))]
    rows = [[str(k), f"{100 * ratios[k]:.2f}", *(f"{x:+.3f}" for x in loading)]
            for k, loading in enumerate(kernels.postures)]
    lines = ["| " + " | ".join(r) + " |" for r in [head, ["---"] * len(head), *rows]]
    return "Principal postures (unit-length rows in joint space)\n\n" + "\n".join(lines)


def _monospace(text: str) -> str:
    """A plain-text table as a Markdown code block, so its columns stay aligned."""
    return f"```\n{text}\n```"


def plan_recording_bytes(result: PlanResult, plan_id: str) -> bytes:
    """One plan's recording (:func:`record_plans`) as the bytes of a finished ``.rrd`` file."""
    return _recording_bytes(lambda path: record_plans({"plan": result}, plan_id=plan_id, path=path))


def analysis_recording_bytes(report: AnalysisReport, motion_set_after_preprocess: MotionSet | None = None) -> bytes:
    """A build's analysis recording (:func:`record_analysis`) as ``.rrd`` bytes."""
    return _recording_bytes(lambda path: record_analysis(report, motion_set_after_preprocess, path=path))


def _recording_bytes(write: Callable[[Path], object]) -> bytes:
    with tempfile.TemporaryDirectory(prefix="fpca-rrd-") as tmp:
        path = Path(tmp) / "recording.rrd"
        write(path)
        return path.read_bytes()
