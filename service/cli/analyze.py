"""``fpca analyze``: preprocess, learn motion kernels, find outliers, evaluate recognition, report it all."""

from __future__ import annotations

import argparse
import json
import sys
import time
from collections.abc import Callable
from dataclasses import dataclass
from pathlib import Path
from typing import TYPE_CHECKING

import numpy as np

from service.cli.options import (
    add_arm_options,
    add_recording_options,
    arm_selection,
    non_negative,
    positive,
    positive_or_none,
    recording_target,
    show_progress,
)
from service.cli.sources import load_motion_set

if TYPE_CHECKING:
    from fpca.analysis import AnalysisConfig, AnalysisReport
    from fpca.io.arm import ArmSelection
    from fpca.motion import MotionSet
    from service.recording import RecordingTarget


@dataclass(frozen=True)
class AnalyzeOptions:
    """What ``fpca analyze`` was asked to do."""

    source: str
    config: AnalysisConfig
    motion: str = "raise-up-right-hand"
    styles: tuple[str, ...] | None = None
    data: str | None = None
    out: Path | None = None
    rerun: RecordingTarget | None = None
    json: bool = False
    progress: bool = False
    arm: ArmSelection | None = None

    @classmethod
    def from_args(cls, ns: argparse.Namespace) -> AnalyzeOptions:
        from fpca.analysis import AnalysisConfig

        config = AnalysisConfig(
            n_postures=positive_or_none(ns.n_postures, "--n-postures"),
            n_harmonics=positive(ns.n_harmonics, "--n-harmonics"), n_basis=positive(ns.n_basis, "--n-basis"),
            lam=None if ns.lam is None else non_negative(ns.lam, "--lam"),
            n_frames=positive_or_none(ns.n_frames, "--n-frames"), segment=not ns.no_segment, dtw=ns.dtw,
            remove_outliers=ns.remove_outliers, recognition=not ns.no_recognition,
            repetitions=positive(ns.repetitions, "--repetitions"), seed=ns.seed)
        return cls(source=ns.source, config=config, motion=ns.motion,
                   styles=tuple(ns.styles) if ns.styles else None, data=ns.data,
                   out=Path(ns.out) if ns.out else None, rerun=recording_target(ns.rerun, ns.spawn),
                   json=ns.json, progress=ns.progress, arm=arm_selection(ns))


def register(sub: argparse._SubParsersAction[argparse.ArgumentParser]) -> None:
    a = sub.add_parser("analyze", help="preprocess, learn motion kernels, find outliers, evaluate recognition")
    a.add_argument("source", help="dataset name (bandai, west) or a folder / file of .bvh[.gz] or glove .csv")
    a.add_argument("--motion", default="raise-up-right-hand", help="Bandai motion (raise-up-right-hand, ...)")
    a.add_argument("--styles", nargs="+", help="only these Bandai styles")
    a.add_argument("--data", help="data root (default: $FPCA_DATA, ../shared/data, the cache)")
    a.add_argument("--out", help="write the kernel set and analysis.json to this folder")
    a.add_argument("--n-harmonics", type=int, default=20, help="harmonics per posture (planning needs many)")
    a.add_argument("--n-postures", type=int, help="principal postures to keep (default: up to 99.9%% of the "
                   "variance; planning with constraints on every joint needs all of them)")
    a.add_argument("--n-basis", type=int, default=30, help="B-spline basis functions per curve (default 30)")
    a.add_argument("--lam", type=float, help="roughness penalty (default: GCV per posture)")
    a.add_argument("--n-frames", type=int, help="common length (default: median trial length)")
    a.add_argument("--no-segment", action="store_true", help="skip automatic movement segmentation")
    a.add_argument("--dtw", action="store_true", help="align trials within each class by DTW")
    a.add_argument("--remove-outliers", action="store_true", help="drop flagged trials before learning")
    a.add_argument("--no-recognition", action="store_true", help="skip the recognition protocols")
    a.add_argument("--repetitions", type=int, default=20, help="seen-class random splits")
    a.add_argument("--seed", type=int, default=0, help="random seed of the splits and k-means (default 0)")
    add_recording_options(a, "every step")
    a.add_argument("--json", action="store_true", help="machine-readable output")
    add_arm_options(a)
    a.add_argument("--progress", action="store_true", help="show progress even when not on a terminal")
    a.set_defaults(run=lambda ns: run(AnalyzeOptions.from_args(ns)))


def run(opts: AnalyzeOptions) -> int:
    progress = show_progress(opts.progress, opts.json)
    ms, info = load_motion_set(opts.source, motion=opts.motion, styles=opts.styles, data=opts.data,
                               progress=progress, arm=opts.arm)
    return analyze_and_report(ms, info, opts.config, out=opts.out, rerun=opts.rerun, as_json=opts.json,
                              progress=progress)


def analyze_and_report(ms: MotionSet, info: dict[str, object], config: AnalysisConfig, *, out: Path | None,
                       rerun: RecordingTarget | None, as_json: bool, progress: bool) -> int:
    """Run the analysis of ``ms``; write the kernel set (``out``), send a recording (``rerun``); print the report."""
    from fpca.analysis import analyze
    from fpca.io.atomic import atomic_write_text

    started = time.perf_counter()
    report = analyze(ms, config, progress=_step_printer(progress), info=info)
    elapsed = time.perf_counter() - started
    if out is not None:
        report.kernel_set.save(out)
        atomic_write_text(out / "analysis.json", json.dumps(report.to_dict(), indent=2))
    if rerun is not None:
        _record(report, ms, rerun)
    if as_json:
        print(json.dumps({**report.to_dict(), "kernels_dir": str(out) if out else None}, indent=2))
    else:
        print(render_report(ms, report, elapsed, out))
    return 0


def _step_printer(enabled: bool) -> Callable[[str], None] | None:
    if not enabled:
        return None

    def say(step: str) -> None:
        print(f"  ... {step}", file=sys.stderr, flush=True)

    return say


def _record(report: AnalysisReport, ms: MotionSet, target: RecordingTarget) -> None:
    """Every step, with the trials as read and as preprocessed, to the file and/or the live viewer."""
    from fpca.analysis import preprocess
    from service.recording import APPLICATION_ID, analysis_blueprint, log_analysis
    from service.recording.stream import record_to

    prepared = preprocess(ms, report.config)
    record_to(target, APPLICATION_ID, analysis_blueprint(report, prepared, ms),
              lambda rec: log_analysis(rec, report, prepared, ms))
    if target.path is not None:
        print(f"Rerun recording written to {target.path} (open with `fpca view {target.path}`)", file=sys.stderr)
    if target.url is not None or target.spawn:
        print(f"Rerun recording streamed to {target.describe()}", file=sys.stderr)


def render_report(ms: MotionSet, report: AnalysisReport, elapsed: float, out: Path | None) -> str:
    """The human-readable analysis summary."""
    from fpca.classify import confusion_text
    from fpca.postures import format_variance_table

    kern = report.kernels
    counts = ", ".join(f"{c} {ms.labels.count(c)}" for c in ms.classes)
    lengths = [t.n_frames for t in ms]
    in_deg = set(ms.units) == {"rad"}
    unit = "deg" if in_deg else "/".join(sorted(set(ms.units)))
    scale = float(np.degrees(1.0)) if in_deg else 1.0
    lines = [
        f"Motion set: {len(ms)} trials, {len(ms.classes)} classes ({counts})",
        f"DOF: {', '.join(ms.dof_names)} [{', '.join(sorted(set(ms.units)))}]",
        f"Frames {min(lengths)}-{max(lengths)} (median {int(np.median(lengths))}) -> length-normalised to "
        f"{kern.n_frames_}; segmentation {'on' if report.config.segment else 'off'}, "
        f"DTW {'on' if report.config.dtw else 'off'}",
        "",
        "Principal postures (variance of all stacked frames; cf. thesis table 4.1):",
        format_variance_table(report.posture_table),
        f"kept {kern.pooled_.n_postures} posture(s)",
        "",
        "Functional PCA per principal posture (pooled; % variance of the first harmonics):",
    ]
    for k, ratios in enumerate(report.fpc_variance()):
        first = "  ".join(f"{100 * r:5.1f}" for r in ratios[:6])
        lines.append(f"  posture {k + 1}: {first}   (lambda {kern.lams_[k]:.3g}, {len(ratios)} kept)")
    rec = "  ".join(f"{n}:{scale * e:.2f}" for n, e in enumerate(report.recovery_error))
    lines += ["", f"Recovery RMS error ({unit}) by number of harmonics per posture:", f"  {rec}", "",
              "Outliers (robust score distance and reconstruction residual, per class):",
              "  " + report.outliers.summary().replace("\n", "\n  "),
              "  (reported only; pass --remove-outliers to drop them)" if not report.config.remove_outliers
              else "  (removed before learning the kernels)", ""]
    if report.recognition:
        lines += ["Recognition by nearest class centroid (accuracy mean ± std):", report.recognition_text(), ""]
        seen = report.recognition["fPC scores"][0]
        lines += [f"Confusion matrix, fPC scores, {seen.protocol} (rows: true class, summed over splits):",
                  confusion_text(seen), ""]
        for name, results in report.recognition.items():
            for r in results:
                if r.note:
                    lines.append(f"  note ({name}, {r.protocol}): {r.note}")
        if report.hierarchy is not None:
            lines += ["", "k-means groups in fPC-score space (k = 2..8):", report.hierarchy.taxonomy_text()]
    if out is not None:
        lines += ["", f"Kernels written to {out}/ (kernel set {report.kernel_set.digest[:12]})"]
    timing = ", ".join(f"{k} {v:.2f}s" for k, v in report.timings.items())
    lines.append(f"Done in {elapsed:.1f} s ({timing})")
    return "\n".join(lines)
