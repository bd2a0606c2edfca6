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
"""

from __future__ import annotations

from pathlib import Path

import numpy as np
import rerun as rr
import rerun.blueprint as rrb

from fpca.analysis import AnalysisReport
from fpca.errors import InputError
from fpca.kernels import ClassKernels
from fpca.motion import FloatArray, MotionSet
from fpca.preprocess import length_normalise

APPLICATION_ID = "fpca-analysis"
ROOT = "/analysis"
HARMONICS_SHOWN = 5
FRAME = "frame"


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
    if path is None and rec is None:
        raise InputError("record_analysis needs a file path or a recording stream to log into", field="path")
    stream = rec if rec is not None else make_recording(recording_id=recording_id)
    blueprint = analysis_blueprint(report.kernels.pooled_.n_postures)
    target = Path(path) if path is not None else None
    if target is not None:
        stream.save(target, default_blueprint=blueprint)
    else:
        stream.send_blueprint(blueprint, make_active=False, make_default=True)
    log_principal_postures(stream, report)
    if motion_set_after_preprocess is not None:
        log_trials(stream, motion_set_after_preprocess, report.kernels.n_frames_)
    log_motion_kernels(stream, report.kernels.pooled_, report.kernels.grid_)
    log_scores(stream, report)
    log_recovery_error(stream, report.recovery_error)
    log_outliers(stream, report)
    stream.log(f"{ROOT}/recognition", rr.TextDocument(_monospace(report.recognition_text()),
                                                      media_type=rr.MediaType.MARKDOWN), static=True)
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
    for k, pk in enumerate(kernels.kernels):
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


def _send_curves(rec: rr.RecordingStream, entity: str, values: FloatArray, names: list[str]) -> None:
    """Curves ``values`` (n_frames, n_series) as one wide entity on the ``frame`` timeline."""
    n_frames, n_series = values.shape
    rec.log(entity, rr.SeriesLines(names=names), static=True)
    rec.send_columns(entity, indexes=[rr.TimeColumn(FRAME, sequence=np.arange(n_frames))],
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
