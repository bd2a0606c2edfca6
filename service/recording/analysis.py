"""The analysis as a Rerun recording: every step of ``fpca analyze``, laid out the way the method reads.

Entity tree (timelines: ``frame`` and ``phase`` on the common grid; raw curves on ``frame`` and ``t``)::

    /analysis/data/{stage}/{class}            wide time series: every DOF of every trial of the class
                                              (stage: raw, segmented, normalised, aligned [DTW only]); series
                                              ``trial/dof``, coloured by DOF; raw and segmented NaN-padded
    /analysis/data/legend                     the DOF colours
    /analysis/data/axes                       TextDocument: what the x axes show at each stage
    /analysis/data/outliers                   TextDocument: every flagged trial with its reasons
    /analysis/outliers                        TextLog on timeline ``trial`` (kept for tools that scrub trials)
    /analysis/pca/variance                    labelled bars: variance ratio of every principal posture (+ /values)
    /analysis/pca/postures                    TextDocument, posture x DOF loadings with DOF names and units
    /analysis/pca/postures/posture_{k}        labelled bars: loadings of posture k over the DOF names (+ /values)
    /analysis/pca/skeleton/posture_{k}/{pose} LineStrips3D: the skeleton at the mean pose and mean +/- 2 sd of
                                              posture k (pose: mean, plus, minus), cm, Y up
    /analysis/fpca/{group}/posture_{k}/harmonic_{h}
                                              [mean, mean + 2 sqrt(lambda) xi, mean - 2 sqrt(lambda) xi]
                                              (group: pooled or a class; DECISIONS.md)
    /analysis/fpca/{group}/posture_{k}/variance  BarChart, explained-variance ratio per harmonic
    /analysis/kernels/recovery/{dof}          one trial and its recovery with 1, 2, 5 and all harmonics (fig. 5.1)
    /analysis/recovery_error                  BarChart, mean RMS recovery error for 0..n harmonics
    /analysis/scores                          Points3D, first three pooled scores of posture 0 per trial, by class
    /analysis/clusters/by_class               Points2D, the first two k-means features, by class (+ /legend)
    /analysis/clusters/kmeans                 the same points; class_ids = k-means group on timeline ``k``
    /analysis/clusters/k_{k}                  the same points, static, coloured by the groups at k
    /analysis/clusters/taxonomy               TextDocument, how the groups split from k to k+1
    /analysis/recognition                     TextDocument, the recognition table
    /analysis/recognition/{features}/{protocol}  Tensor (true class x class taken for) + TextDocument table

Postures, harmonics and k-means groups are numbered from 0 in entity paths; labels shown to people count
from 1 as the thesis does. Curves go out with ``send_columns`` as wide entities (names logged once, static):
per-frame ``log`` calls are three orders of magnitude slower.
"""

from __future__ import annotations

from collections.abc import Sequence
from pathlib import Path

import numpy as np
import rerun as rr
import rerun.blueprint as rrb

from fpca.analysis import AnalysisReport
from fpca.arrays import FloatArray
from fpca.motion import MotionSet, Trial
from fpca.motion_kernels import ClassKernels
from fpca.preprocess import align_by_class, length_normalise
from service.recording.body import log_posture_skeletons, posture_eye
from service.recording.stream import (
    BLACK,
    GREY,
    PALETTE,
    PHASE,
    REAL_WIDTH,
    TIME,
    bars_view,
    close_stream,
    colour,
    legend_view,
    log_labelled_bars,
    log_legend,
    open_stream,
    send_curves,
)

APPLICATION_ID = "fpca-analysis"
ROOT = "/analysis"
POOLED = "pooled"
HARMONICS_SHOWN = 5
SPREAD = 2.0  # harmonics drawn as mean +/- 2 sqrt(lambda) xi: two standard deviations of the score
RECOVERY_HARMONICS = (1, 2, 5)
RECOVERED_TRIAL = 0  # the trial the motion kernels tab recovers (its name goes in the key's title)
MEAN_COLOUR, PLUS_COLOUR, MINUS_COLOUR = GREY, (255, 127, 14), (31, 119, 180)
STAGES = ("raw", "segmented", "normalised", "aligned")
STAGE_TITLES = {"raw": "raw (as recorded)", "segmented": "segmented", "normalised": "length-normalised",
                "aligned": "DTW-aligned"}  # short: four side by side in a 1600 px window (the class is the sub-tab)
# k-means groups get colours of their own (Dark2), so "blue" never means a class in one view and a group in the next
GROUP_PALETTE: tuple[tuple[int, int, int], ...] = ((27, 158, 119), (217, 95, 2), (117, 112, 179), (231, 41, 138),
                                                  (102, 166, 30), (230, 171, 2), (166, 118, 29), (60, 60, 60))
FPCA_KEY = ("mean", "mean + 2 sd x harmonic", "mean - 2 sd x harmonic")  # sd = sqrt(lambda), the score's
FPCA_KEY_STEP = 8.0  # the key's entries apart (legend units): one short row over six plots; at 2.0 they overlapped


def record_analysis(report: AnalysisReport, motion_set_after_preprocess: MotionSet | None = None, *,
                    raw: MotionSet | None = None, path: str | Path | None = None, recording_id: str | None = None,
                    rec: rr.RecordingStream | None = None) -> Path | None:
    """Log an analysis report (and optionally its trials at each preprocessing stage) to Rerun.

    Parameters
    ----------
    report : the result of :func:`fpca.analysis.analyze`
    motion_set_after_preprocess : the trials the kernels were learned from (segmented and length-normalised);
        resampled to the report's frame grid if their lengths differ. None: no ``/analysis/data``.
    raw : the trials as read (before segmentation), for the ``raw`` and ``segmented`` stages
    path : write a complete ``.rrd`` file here (the stream's sinks are closed at the end).
    recording_id : for a new stream; ignored when ``rec`` is given.
    rec : log into this stream instead of a new one. Without ``path`` its sinks are left open and the
        blueprint is sent as the default one; the caller flushes.

    Returns
    -------
    The ``.rrd`` path when ``path`` was given, else None.
    """
    stream, target = open_stream(analysis_blueprint(report, motion_set_after_preprocess, raw), "record_analysis",
                                 path, rec, APPLICATION_ID, recording_id)
    log_analysis(stream, report, motion_set_after_preprocess, raw)
    return close_stream(stream, target)


def log_analysis(stream: rr.RecordingStream, report: AnalysisReport, prepared: MotionSet | None = None,
                 raw: MotionSet | None = None) -> None:
    """Every step of the analysis into ``stream`` (no blueprint, no sinks touched). Curves on the common grid go
    on ``t`` too (seconds at the recordings' frame rate over the common length) when the trials as read share one
    rate."""
    rate = frame_rate_of(raw) or frame_rate_of(prepared)  # normalising changes each trial's own rate
    aligned = None  # the trials the kernels were learned from: DTW-aligned with --dtw (as fpca.analysis.analyze)
    if prepared is not None:
        n_frames = report.kernels.n_frames_
        if any(t.n_frames != n_frames for t in prepared):
            prepared = length_normalise(prepared, n_frames)
        if report.config.dtw:
            aligned = align_by_class(prepared, window=report.config.dtw_window)
        log_data(stream, report, prepared, raw, rate, aligned)
    log_outliers(stream, report)
    log_principal_postures(stream, report)
    if prepared is not None:
        skeleton_of = next((t for t in [*(raw or ()), *prepared] if "bvh" in t.meta and "arm" in t.meta), None)
        if skeleton_of is not None:
            log_posture_skeletons(stream, f"{ROOT}/pca/skeleton", report.kernels.postures_, skeleton_of)
    log_motion_kernels(stream, report.kernels.pooled_, report.kernels.grid_, POOLED, rate)
    for label, kernels in report.kernels.classes_.items():
        log_motion_kernels(stream, kernels, report.kernels.grid_, label, rate)
    log_legend(stream, f"{ROOT}/fpca/legend", FPCA_KEY, [MEAN_COLOUR, PLUS_COLOUR, MINUS_COLOUR], columns=3,
               step_x=FPCA_KEY_STEP)
    log_recovery(stream, report, aligned if aligned is not None else prepared, rate=rate)
    log_scores(stream, report)
    log_clusters(stream, report)
    log_recognition(stream, report)


# ----------------------------------------------------------------------------------------------- data


def frame_rate_of(trials: MotionSet | None) -> float | None:
    """The trials' common frame rate (Hz), or None without trials or with several rates."""
    rates = {t.frame_rate for t in trials or ()}
    return rates.pop() if len(rates) == 1 else None


def log_data(rec: rr.RecordingStream, report: AnalysisReport, prepared: MotionSet, raw: MotionSet | None,
             rate: float | None = None, aligned: MotionSet | None = None) -> None:
    """The trials at every preprocessing stage, one wide entity per class and stage, coloured by DOF (all stages
    on ``t``: raw and segmented at their own length, the rest on the common length at ``rate``). ``prepared`` is on
    the report's frame grid; ``aligned``, its DTW alignment, when the analysis aligned."""
    n_frames = report.kernels.n_frames_
    stages: dict[str, Sequence[Trial]] = {}
    if raw is not None:
        by_name = {t.name: t for t in raw}
        originals = [by_name.get(t.name) for t in prepared]
        if all(o is not None for o in originals):
            stages["raw"] = [o for o in originals if o is not None]
            stages["segmented"] = [_segmented(o, t) for o, t in zip(stages["raw"], prepared, strict=True)]
    stages["normalised"] = list(prepared)
    if aligned is not None:
        stages["aligned"] = list(aligned)
    dof = prepared.dof_names
    for stage, trials in stages.items():
        for label in prepared.classes:
            members = [t for t in trials if t.label == label]
            _send_ragged(rec, f"{ROOT}/data/{stage}/{rr.escape_entity_path_part(label)}", members, dof,
                         members[0].frame_rate if stage in ("raw", "segmented") and members else rate)
    log_legend(rec, f"{ROOT}/data/legend", [f"{d} ({u})" for d, u in zip(dof, prepared.units, strict=True)],
               [colour(j) for j in range(len(dof))])
    note = (f"**x: seconds.** Raw and segmented trials at their own length; length-normalised"
            f"{' and DTW-aligned' if 'aligned' in stages else ''} trials on the common {n_frames} frames"
            + (f" at {rate:g} Hz." if rate else "."))
    rec.log(f"{ROOT}/data/axes", rr.TextDocument(note, media_type=rr.MediaType.MARKDOWN), static=True)


def _segmented(raw: Trial, prepared: Trial) -> Trial:
    """The raw trial cut to the movement the preprocessing kept (``meta["segment"]``), else the whole trial."""
    cut = prepared.meta.get("segment")
    if isinstance(cut, tuple) and len(cut) == 2:
        return raw.with_data(raw.data[int(cut[0]):int(cut[1])])
    return raw


def _send_ragged(rec: rr.RecordingStream, entity: str, trials: Sequence[Trial], dof: Sequence[str],
                 rate: float | None) -> None:
    """Trials of different lengths as one wide entity (max_frames, n_trials * n_dof), NaN past each trial's end."""
    if not trials:
        return
    n = max(t.n_frames for t in trials)
    values = np.full((n, len(trials) * len(dof)), np.nan)
    for i, t in enumerate(trials):
        values[: t.n_frames, i * len(dof):(i + 1) * len(dof)] = t.data
    send_curves(rec, entity, values, [f"{t.name}/{d}" for t in trials for d in dof],
                [colour(j) for _ in trials for j in range(len(dof))], frame_rate=rate,
                widths=[1.0] * values.shape[1])


def log_outliers(rec: rr.RecordingStream, report: AnalysisReport) -> None:
    """The flagged trials with their reasons: a static table, and one warning per trial on timeline ``trial``."""
    flagged = report.outliers.flagged
    rows = [f"- **{f.name}** ({f.label}): {'; '.join(f.reasons)}" for f in flagged]
    text = (f"**{len(flagged)} outlier(s)** of {len(report.kernels.trial_names_)} trials "
            f"({'removed before learning' if report.config.remove_outliers else 'reported only'})\n\n"
            + "\n".join(rows))
    rec.log(f"{ROOT}/data/outliers", rr.TextDocument(text, media_type=rr.MediaType.MARKDOWN), static=True)
    if not flagged:
        return
    lines = [f"{f.name} [{f.label}]: " + "; ".join(f.reasons) if f.label else f"{f.name}: " + "; ".join(f.reasons)
             for f in flagged]
    rec.send_columns(f"{ROOT}/outliers", indexes=[rr.TimeColumn("trial", sequence=[f.index for f in flagged])],
                     columns=rr.TextLog.columns(text=lines, level=[rr.TextLogLevel.WARN] * len(flagged)))


# ----------------------------------------------------------------------------------------------- postures


def posture_names(n: int) -> list[str]:
    return [f"posture {k + 1}" for k in range(n)]


def log_principal_postures(rec: rr.RecordingStream, report: AnalysisReport) -> None:
    """Variance ratio of every posture, and the kept postures' loadings (unitless, rows of unit length)."""
    ratios = np.array([row.variance_ratio for row in report.posture_table])
    log_labelled_bars(rec, f"{ROOT}/pca/variance", ratios, posture_names(ratios.size), "{:.1%}",
                      [colour(k) for k in range(ratios.size)])
    pooled = report.kernels.pooled_
    short, _ = shared_suffix_dropped(pooled.dof_names)
    for k, loading in enumerate(pooled.postures):
        log_labelled_bars(rec, f"{ROOT}/pca/postures/posture_{k}", loading, short, "{:+.2f}",
                          [colour(j) for j in range(len(pooled.dof_names))])
    rec.log(f"{ROOT}/pca/postures", rr.TextDocument(_loadings_table(pooled, ratios),
                                                    media_type=rr.MediaType.MARKDOWN), static=True)


def shared_suffix_dropped(names: Sequence[str]) -> tuple[list[str], str]:
    """The names without the ``_word`` they all end with (``shoulder_x_right`` -> ``shoulder_x``: bar labels that fit
    under their bars), and that word ("" when they share none or it would leave a name empty)."""
    tails = {n.rsplit("_", 1)[-1] for n in names if "_" in n}
    if len(names) < 2 or len(tails) != 1 or not all("_" in n for n in names):
        return list(names), ""
    return [n.rsplit("_", 1)[0] for n in names], tails.pop()


def _loadings_table(kernels: ClassKernels, ratios: FloatArray) -> str:
    """Markdown table: one row per kept posture (its variance %), one column per DOF (name and unit)."""
    head = ["posture", "variance %", *(f"{n} ({u})" for n, u in zip(kernels.dof_names, kernels.units, strict=True))]
    rows = [[str(k + 1), f"{100 * ratios[k]:.2f}", *(f"{x:+.3f}" for x in loading)]
            for k, loading in enumerate(kernels.postures)]
    lines = ["| " + " | ".join(r) + " |" for r in [head, ["---"] * len(head), *rows]]
    return "Principal postures (unit-length rows in joint space)\n\n" + "\n".join(lines)


# ----------------------------------------------------------------------------------------------- FPCA


def harmonic_bands(kernels: ClassKernels, grid: FloatArray, k: int, n_shown: int = HARMONICS_SHOWN) -> FloatArray:
    """Mean and mean +/- 2 sqrt(lambda_kl) xi_kl of posture k's first harmonics on ``grid``.

    Returns
    -------
    array, shape (n_shown, n_frames, 3): [mean, plus, minus] per harmonic (DOF units of the posture).
    """
    pk = kernels.posture_kernels[k]
    design = kernels.basis.design(grid)  # (n_frames, n_basis)
    mean = design @ pk.mean
    n = min(n_shown, pk.n_harmonics)
    harmonics = pk.harmonics[:n] @ design.T  # (n, n_frames)
    spread = SPREAD * np.sqrt(np.maximum(pk.eigenvalues[:n], 0.0))[:, None] * harmonics
    return np.stack([np.broadcast_to(mean, spread.shape), mean + spread, mean - spread], axis=-1)


def log_motion_kernels(rec: rr.RecordingStream, kernels: ClassKernels, grid: FloatArray, group: str,
                       rate: float | None = None) -> None:
    """Each posture's first harmonics as mean +/- 2 sqrt(lambda) harmonic, and the harmonic variance."""
    base = f"{ROOT}/fpca/{rr.escape_entity_path_part(group)}"
    for k, pk in enumerate(kernels.posture_kernels):
        bands = harmonic_bands(kernels, grid, k)
        for h, band in enumerate(bands):
            send_curves(rec, f"{base}/posture_{k}/harmonic_{h}", band,
                        ["mean", f"+2 sd of harmonic {h + 1}", f"-2 sd of harmonic {h + 1}"],
                        [MEAN_COLOUR, PLUS_COLOUR, MINUS_COLOUR], frame_rate=rate, widths=[2.0, 1.5, 1.5])
        ratio = pk.explained_variance_ratio
        rec.log(f"{base}/posture_{k}/variance", rr.BarChart(ratio, abscissa=np.arange(1, ratio.size + 1)),
                static=True)


def log_recovery(rec: rr.RecordingStream, report: AnalysisReport, prepared: MotionSet | None = None,
                 trial: int = RECOVERED_TRIAL, rate: float | None = None) -> None:
    """One trial (thick black, under the rest, when ``prepared`` holds it: the trials the kernels were learned from,
    DTW-aligned when the analysis aligned) and its recovery with 1, 2, 5 and all harmonics per posture, per DOF
    (thesis fig. 5.1); their colour key; and the mean RMS recovery error (DOF units) for 0..n harmonics."""
    kernels = report.kernels
    pooled, grid = kernels.pooled_, kernels.grid_
    counts = [n for n in RECOVERY_HARMONICS if n < pooled.n_harmonics] + [pooled.n_harmonics]
    recovered = np.stack([pooled.trajectories(kernels.scores_[trial], grid, n_harmonics=n) for n in counts])
    name = kernels.trial_names_[trial]
    original = next((t for t in prepared or () if t.name == name and t.n_frames == grid.size), None)
    key = [f"{n} fPC{'s' if n > 1 else ''}" for n in counts]
    key_colours = [colour(i + 1) for i in range(len(counts))]
    for j, dof in enumerate(pooled.dof_names):
        curves = recovered[:, :, j].T  # (n_frames, len(counts))
        names, colours, widths = key, key_colours, [1.5] * len(counts)
        if original is not None:
            curves = np.column_stack([original.data[:, j], curves])
            names, colours, widths = [name, *names], [BLACK, *colours], [REAL_WIDTH, *widths]
        send_curves(rec, f"{ROOT}/kernels/recovery/{rr.escape_entity_path_part(dof)}", curves, names, colours,
                    frame_rate=rate, widths=widths)
    if original is not None:
        key, key_colours = ["recorded trial", *key], [BLACK, *key_colours]  # its name: the key's title
    log_legend(rec, f"{ROOT}/kernels/legend", key, key_colours, columns=len(key))
    error = report.recovery_error
    rec.log(f"{ROOT}/recovery_error", rr.BarChart(error, abscissa=np.arange(error.size)), static=True)


# ----------------------------------------------------------------------------------------------- clusters


def _class_context(classes: Sequence[str]) -> rr.AnnotationContext:
    return rr.AnnotationContext([rr.AnnotationInfo(id=i, label=c, color=colour(i)) for i, c in enumerate(classes)])


def log_scores(rec: rr.RecordingStream, report: AnalysisReport) -> None:
    """Each trial as a point at its first three pooled scores of posture 0, coloured by class."""
    kernels = report.kernels
    scores = kernels.scores_[:, 0, :3]
    positions = np.zeros((scores.shape[0], 3))
    positions[:, : scores.shape[1]] = scores  # fewer than three harmonics: the rest stay on the plane
    classes = list(dict.fromkeys(kernels.labels_))
    class_ids = np.array([classes.index(label) for label in kernels.labels_])
    rec.log(f"{ROOT}/scores", _class_context(classes), static=True)
    radius = 0.01 * float(np.ptp(positions[:, 0])) or 0.01
    rec.log(f"{ROOT}/scores", rr.Points3D(positions, class_ids=class_ids, labels=list(kernels.trial_names_),
                                          radii=radius, show_labels=False), static=True)


def cluster_plane(report: AnalysisReport) -> FloatArray:
    """Trials in the plane of the first two k-means features (posture 1's first two fPC scores), shape
    (n_trials, 2), with y negated so that up is positive in a 2D view."""
    features = report.kernels.features(report.config.class_harmonics, report.config.class_postures)
    return np.column_stack([features[:, 0], -features[:, 1]])


def log_clusters(rec: rr.RecordingStream, report: AnalysisReport) -> None:
    """The trials in score space by class and by k-means group (k = 2..8), with legends and axis names."""
    kernels = report.kernels
    plane = cluster_plane(report)
    classes = list(dict.fromkeys(kernels.labels_))
    class_ids = np.array([classes.index(label) for label in kernels.labels_])
    radius = 0.012 * float(np.ptp(plane, axis=0).max()) or 0.01
    base = f"{ROOT}/clusters"
    rec.log(f"{base}/by_class", _class_context(classes), static=True)
    rec.log(f"{base}/by_class", rr.Points2D(plane, class_ids=class_ids, radii=radius, labels=list(kernels.trial_names_),
                                            show_labels=False), static=True)
    log_legend(rec, f"{base}/legend/classes", classes, [colour(i) for i in range(len(classes))])
    hierarchy = report.hierarchy
    if hierarchy is None:
        return
    n_groups = max(hierarchy.ks)
    groups = [f"group {g}" for g in range(n_groups)]  # numbered as the taxonomy text numbers them
    log_legend(rec, f"{base}/legend/groups", groups, [group_colour(g) for g in range(n_groups)])
    context = rr.AnnotationContext([rr.AnnotationInfo(id=g, label=groups[g], color=group_colour(g))
                                    for g in range(n_groups)])
    rec.log(f"{base}/kmeans", context, static=True)
    rec.log(f"{base}/kmeans", rr.Points2D.from_fields(positions=plane, radii=radius), static=True)
    labels = np.concatenate([hierarchy.labels[k] for k in hierarchy.ks])
    rec.send_columns(f"{base}/kmeans", indexes=[rr.TimeColumn("k", sequence=list(hierarchy.ks))],
                     columns=rr.Points2D.columns(class_ids=labels).partition([hierarchy.n_trials] * len(hierarchy.ks)))
    for k in hierarchy.ks:
        rec.log(f"{base}/k_{k}", context, static=True)
        rec.log(f"{base}/k_{k}", rr.Points2D(plane, class_ids=hierarchy.labels[k], radii=radius), static=True)
    rec.log(f"{base}/taxonomy", rr.TextDocument(_monospace(hierarchy.taxonomy_text()),
                                                media_type=rr.MediaType.MARKDOWN), static=True)


def group_colour(group: int) -> tuple[int, int, int]:
    """The colour of k-means group ``group`` (:data:`GROUP_PALETTE`, not the class palette)."""
    return GROUP_PALETTE[group % len(GROUP_PALETTE)]


# ----------------------------------------------------------------------------------------------- recognition


PROTOCOL_NOTES = {
    "seen_class": "Each split trains on part of every class's trials and recognises the rest; rows: true class, "
                  "columns: the class it was taken for, summed over the splits (the diagonal is right).",
    "unseen_class": "Leave one class out: k-means is fitted without it and each of its trials joins a group; a "
                    "trial counts as right when it joins the group of the trials it grouped with when every class "
                    "was seen. The matrix shows which known class a new motion is taken for (the majority class "
                    "of the group it joins): its own class was never trained, so **the diagonal is empty by "
                    "construction** and says nothing about the accuracy.",
    "kfold": "Stratified cross-validation: every trial is recognised once by a model trained on the other folds; "
             "rows: true class, columns: the class it was taken for (the diagonal is right).",
}


def protocol_entity(features: str, protocol: str) -> str:
    return f"{ROOT}/recognition/{rr.escape_entity_path_part(features)}/{rr.escape_entity_path_part(protocol)}"


def log_recognition(rec: rr.RecordingStream, report: AnalysisReport) -> None:
    """The accuracy table, and each protocol's confusion matrix as a tensor and as a table with class names."""
    rec.log(f"{ROOT}/recognition", rr.TextDocument(_monospace(report.recognition_text()),
                                                   media_type=rr.MediaType.MARKDOWN), static=True)
    for features, results in report.recognition.items():
        for r in results:
            entity = protocol_entity(features, r.protocol)
            rec.log(entity, rr.Tensor(np.asarray(r.confusion), dim_names=["true class", "taken for"]), static=True)
            names = [str(c) for c in r.classes]
            head = ["true \\ taken for", *names]
            rows = [[names[i], *(str(int(v)) for v in row)] for i, row in enumerate(np.asarray(r.confusion))]
            lines = ["| " + " | ".join(x) + " |" for x in [head, ["---"] * len(head), *rows]]
            note = PROTOCOL_NOTES.get(r.protocol, "") + (f" ({r.note})" if r.note else "")
            text = (f"**{features}, {r.protocol.replace('_', ' ')}**: accuracy {100 * r.accuracy_mean:.1f} "
                    f"± {100 * r.accuracy_std:.1f} % over {r.n_splits} splits. {note}\n\n" + "\n".join(lines))
            rec.log(entity, rr.TextDocument(text, media_type=rr.MediaType.MARKDOWN), static=True)


def _monospace(text: str) -> str:
    """A plain-text table as a Markdown code block, so its columns stay aligned."""
    return f"```\n{text}\n```"


# ----------------------------------------------------------------------------------------------- blueprint


def analysis_blueprint(report: AnalysisReport, prepared: MotionSet | None = None, raw: MotionSet | None = None,
                       active_tab: str | None = None, timeline: str | None = None) -> rrb.Blueprint:
    """One tab per step (data, principal postures, functional PCA, motion kernels, clusters, recognition); each
    tab shows its step laid out for the number of classes (one sub-tab per class where a row per class would not
    fit). The time axis is ``t`` (seconds) when the trials share a frame rate, else ``phase``; ``timeline``
    overrides it (``k``: the k-means view steps through k)."""
    tabs: list[rrb.Container] = []
    if prepared is not None:
        tabs.append(_data_tab(report, prepared, raw))
    tabs += [_postures_tab(report, prepared is not None), _fpca_tab(report), _kernels_tab(report, prepared),
             _clusters_tab(report), _recognition_tab(report)]
    names = [str(t.name) for t in tabs]
    if active_tab is not None and active_tab not in names:
        raise ValueError(f"no tab {active_tab!r}; the tabs are {names}")
    active = None if active_tab is None else names.index(active_tab)
    axis = timeline or (TIME if (frame_rate_of(raw) or frame_rate_of(prepared)) is not None else PHASE)
    return rrb.Blueprint(rrb.Tabs(*tabs, active_tab=active), rrb.TimePanel(timeline=axis, state="collapsed"),
                         rrb.SelectionPanel(state="collapsed"), rrb.BlueprintPanel(state="collapsed"),
                         collapse_panels=False)


def _no_legend() -> rrb.PlotLegend:
    return rrb.PlotLegend(visible=False)


def _units(units: Sequence[str]) -> str:
    return "/".join(dict.fromkeys(units))


def _data_tab(report: AnalysisReport, prepared: MotionSet, raw: MotionSet | None) -> rrb.Container:
    """One sub-tab per class with its stages side by side (raw, segmented, length-normalised), or, with the
    DTW-aligned stage as a fourth, in two rows of two: four columns left a plot ~290 px wide, too narrow for a tick
    every second on a 7 s wave (its x axis showed only "+0s")."""
    stages = (["raw", "segmented"] if raw is not None else []) + ["normalised"] + (["aligned"] if report.config.dtw
                                                                                 else [])
    unit = _units(prepared.units)
    per_class = [rrb.Grid(*(rrb.TimeSeriesView(origin=f"{ROOT}/data/{s}/{rr.escape_entity_path_part(c)}",
                                               name=f"{STAGE_TITLES[s]}, {unit}", plot_legend=_no_legend())
                            for s in stages), grid_columns=stage_columns(len(stages)), name=c)
                 for c in prepared.classes]
    side = rrb.Vertical(legend_view(f"{ROOT}/data/legend", prepared.n_dof, "DOF colours"),
                        rrb.TextDocumentView(origin=f"{ROOT}/data/axes", name="x axes"),
                        rrb.TextDocumentView(origin=f"{ROOT}/data/outliers", name="outliers"), row_shares=[2, 1, 5])
    return rrb.Horizontal(rrb.Tabs(*per_class), side, column_shares=[5, 1], name="data")


def stage_columns(n_stages: int) -> int:
    """Columns of the data tab's per-class grid: up to three stages side by side, four in two rows of two."""
    return n_stages if n_stages <= 3 else 2


def _postures_tab(report: AnalysisReport, skeleton: bool) -> rrb.Container:
    pooled = report.kernels.pooled_
    ratios = np.array([row.variance_ratio for row in report.posture_table])
    suffix = shared_suffix_dropped(pooled.dof_names)[1]
    over = f"the DOF (all *_{suffix})" if suffix else "the DOF"
    loadings = [bars_view(f"{ROOT}/pca/postures/posture_{k}", len(pooled.dof_names), pooled.postures[k],
                          f"posture {k + 1}: loadings over {over}") for k in range(pooled.n_postures)]
    left = rrb.Vertical(bars_view(f"{ROOT}/pca/variance", ratios.size, ratios, "variance by principal posture"),
                        rrb.Grid(*loadings, grid_columns=2), row_shares=[1, 2])
    right: list[rrb.View] = [rrb.TextDocumentView(origin=f"{ROOT}/pca/postures", name="loadings")]
    if skeleton:
        right.insert(0, rrb.Spatial3DView(origin=f"{ROOT}/pca/skeleton", name="postures on the skeleton: mean "
                                          "(grey), +2 sd (orange), -2 sd (blue)",
                                          eye_controls=posture_eye(len(report.kernels.postures_.postures_))))
    return rrb.Horizontal(left, rrb.Vertical(*right, row_shares=[3, 1][: len(right)]), name="principal postures")


def _fpca_tab(report: AnalysisReport) -> rrb.Container:
    """One sub-tab per group (pooled, each class): a row per posture, its harmonics on one y scale, the key on
    top."""
    groups = [POOLED, *report.kernels.classes_]
    grid = report.kernels.grid_
    per_group = []
    for g in groups:
        kernels = report.kernels.pooled_ if g == POOLED else report.kernels.classes_[g]
        base = f"{ROOT}/fpca/{rr.escape_entity_path_part(g)}"
        rows: list[rrb.Container | rrb.View] = [legend_view(f"{ROOT}/fpca/legend", 3, "key (sd: sqrt(lambda), the "
                                                            "score's; x: normalised time as s of the common length)",
                                                            3, FPCA_KEY_STEP)]
        for k, pk in enumerate(kernels.posture_kernels):
            bands = harmonic_bands(kernels, grid, k)
            low, high = float(bands.min()), float(bands.max())
            pad = 0.05 * (high - low) or 0.1
            axis = rrb.ScalarAxis(range=(low - pad, high + pad))
            views: list[rrb.View] = [
                rrb.TimeSeriesView(origin=f"{base}/posture_{k}/harmonic_{h}",
                                   name=f"P{k + 1} fPC {h + 1} ({100 * pk.explained_variance_ratio[h]:.0f}%)",
                                   plot_legend=_no_legend(), axis_y=axis) for h in range(bands.shape[0])]
            views.append(rrb.BarChartView(origin=f"{base}/posture_{k}/variance", name=f"P{k + 1} variance by fPC",
                                          plot_legend=_no_legend()))
            rows.append(rrb.Horizontal(*views))
        per_group.append(rrb.Vertical(*rows, row_shares=[0.7] + [2.0] * (len(rows) - 1), name=g))
    return rrb.Tabs(*per_group, name="functional PCA")


def _kernels_tab(report: AnalysisReport, prepared: MotionSet | None) -> rrb.Container:
    pooled = report.kernels.pooled_
    unit = _units(pooled.units)
    views = [rrb.TimeSeriesView(origin=f"{ROOT}/kernels/recovery/{rr.escape_entity_path_part(d)}",
                                name=f"{d} ({u}): recovered with 1, 2, 5, all fPCs", plot_legend=_no_legend())
             for d, u in zip(pooled.dof_names, pooled.units, strict=True)]
    n_keys = len([n for n in RECOVERY_HARMONICS if n < pooled.n_harmonics]) + 1 + (prepared is not None)
    trial = f"recorded trial: {report.kernels.trial_names_[RECOVERED_TRIAL]}; " if prepared is not None else ""
    key = legend_view(f"{ROOT}/kernels/legend", n_keys, f"key ({trial}x: s of the common length)", n_keys)
    return rrb.Vertical(key, rrb.Grid(*views, grid_columns=2),
                        rrb.BarChartView(origin=f"{ROOT}/recovery_error",
                                         name=f"mean RMS recovery error ({unit}) by fPCs per posture",
                                         plot_legend=_no_legend()),
                        row_shares=[0.4, 3, 1], name="motion kernels")


def _clusters_tab(report: AnalysisReport) -> rrb.Container:
    """The trials by class (2D and 3D), by k-means group on the ``k`` timeline and at every k, each colour scheme
    with its key beside the views; the taxonomy."""
    base = f"{ROOT}/clusters"
    plane = cluster_plane(report)
    low, high = plane.min(axis=0), plane.max(axis=0)
    span = high - low
    cloud = rrb.VisualBounds2D(x_range=[low[0] - 0.05 * span[0], high[0] + 0.05 * span[0]],
                               y_range=[low[1] - 0.05 * span[1], high[1] + 0.05 * span[1]])
    classes = list(dict.fromkeys(report.kernels.labels_))
    views: list[rrb.View] = [rrb.Spatial2DView(origin=f"{base}/by_class", name="class: P1 fPC 1 (x), 2 (y)",
                                               visual_bounds=cloud),
                             rrb.Spatial3DView(origin=f"{ROOT}/scores", name="by class: P1 fPC 1-3")]
    keys: list[rrb.View] = [legend_view(f"{base}/legend/classes", len(classes), "classes")]
    side: list[rrb.View] = []
    if report.hierarchy is not None:
        ks = list(report.hierarchy.ks)
        views.append(rrb.Spatial2DView(origin=f"{base}/kmeans", name="k-means (k: time panel)",
                                       visual_bounds=cloud))
        views += [rrb.Spatial2DView(origin=f"{base}/k_{k}", name=f"k-means, k = {k}", visual_bounds=cloud)
                  for k in ks]
        keys.append(legend_view(f"{base}/legend/groups", max(ks), "groups"))
        side.append(rrb.TextDocumentView(origin=f"{base}/taxonomy", name="k-means taxonomy (k to k + 1)"))
    grid = rrb.Grid(*views, grid_columns=4)
    column = rrb.Vertical(rrb.Horizontal(*keys), *side, row_shares=[1, 2][: 1 + len(side)])
    return rrb.Horizontal(grid, column, column_shares=[3, 1], name="clusters")


def _recognition_tab(report: AnalysisReport) -> rrb.Container:
    """The accuracy table on top; per features a sub-tab with the protocols' matrices in a 2-column grid, each with
    its note (one above the other cut the last rows of a 7-class matrix; three side by side its last column)."""
    summary = rrb.TextDocumentView(origin=f"{ROOT}/recognition", contents=["$origin"], name="recognition")
    per_features = [rrb.Grid(*(rrb.TextDocumentView(origin=protocol_entity(f, r.protocol), contents=["$origin"],
                                                    name=f"{f}: {r.protocol.replace('_', ' ')}")
                               for r in results), grid_columns=2, name=f)
                    for f, results in report.recognition.items() if results]
    if not per_features:
        return rrb.Vertical(summary, name="recognition")
    return rrb.Vertical(summary, rrb.Tabs(*per_features), row_shares=[1, 4], name="recognition")


__all__ = ["APPLICATION_ID", "ROOT", "analysis_blueprint", "harmonic_bands", "log_analysis", "record_analysis",
           "PALETTE"]
