"""The ``fpca`` command line: an adapter from arguments and files to ``fpca`` calls and back to text/JSON.

Every failure the user can cause ends as one line on stderr (``error: <file>, line N: <what>``) and exit
status 2; an unexpected failure prints a short message (``--debug`` shows the traceback) and exits 1.
"""

from __future__ import annotations

import argparse
import json
import sys
import time
from collections.abc import Callable, Sequence
from pathlib import Path
from typing import Any

import numpy as np

from fpca.errors import FpcaError, InputError

DEMO_OUT = Path("out") / "demo"


def _limit_blas_threads() -> None:
    """One BLAS/OpenMP thread: the matrices here are small, and threaded OpenBLAS makes each call ~8 ms slower."""
    try:
        from threadpoolctl import threadpool_limits

        threadpool_limits(1)
    except ImportError:  # pragma: no cover - threadpoolctl comes with scikit-learn
        pass


# ------------------------------------------------------------------------------------------ data sources


def load_motion_set(source: str, *, motion: str, styles: Sequence[str] | None, data: str | None,
                    progress: bool) -> tuple[Any, dict[str, object]]:
    """A MotionSet from a dataset name (``bandai``, ``west``) or a folder/file of recordings."""
    from fpca.datasets.bandai import load_bandai
    from fpca.datasets.west import load_west

    if source in {"bandai", "bandai-namco-2"}:
        ms = load_bandai(data, motion, styles, progress=progress)
        return ms, {"source": "bandai-namco-2", "motion": motion}
    if source in {"west", "west-cyberglove"}:
        return load_west(data), {"source": "west-cyberglove"}
    return load_recordings(Path(source), progress=progress), {"source": str(source)}


def load_recordings(path: Path, progress: bool = False) -> Any:
    """Every ``.bvh``/``.bvh.gz``/``.csv`` under a folder (or one file); the label is the parent folder name,
    or the style of a Bandai-style name (``dataset-2_{motion}_{style}_{id}``)."""
    from fpca.io.arm import read_arm_trial
    from fpca.io.glove_csv import read_glove_csv
    from fpca.motion import MotionSet

    if not path.exists():
        raise InputError("no such file or folder", source=path)
    files = [path] if path.is_file() else sorted(
        p for p in path.rglob("*") if p.name.endswith((".bvh", ".bvh.gz", ".csv")))
    if not files:
        raise InputError("no .bvh, .bvh.gz or .csv recordings found", source=path)
    trials = []
    for f in _progress(files, "reading", progress):
        label = _label_for(f, path)
        trials.append(read_glove_csv(f, label=label) if f.suffix == ".csv" else read_arm_trial(str(f), label=label))
    return MotionSet(trials)


def _label_for(file: Path, root: Path) -> str:
    parts = file.name.split("_")
    if len(parts) >= 4 and file.name.startswith("dataset-"):
        return parts[-2]
    return file.parent.name if file.parent != root or root.is_file() else "all"


def _progress(items: Sequence[Any], desc: str, enabled: bool) -> Any:
    if not enabled:
        return items
    from tqdm import tqdm

    return tqdm(items, desc=desc, unit="file", leave=False)


# ------------------------------------------------------------------------------------------ analyze


def cmd_analyze(args: argparse.Namespace) -> int:
    show_progress = not args.json and sys.stderr.isatty() or args.progress
    ms, info = load_motion_set(args.source, motion=args.motion, styles=args.styles, data=args.data,
                               progress=show_progress)
    return _analyze(ms, info, args, show_progress)


def _analyze(ms: Any, info: dict[str, object], args: argparse.Namespace, show_progress: bool) -> int:
    from fpca.analysis import AnalysisConfig, analyze

    config = AnalysisConfig(n_postures=getattr(args, "n_postures", None), n_harmonics=args.n_harmonics,
                            n_basis=args.n_basis, lam=args.lam, n_frames=args.n_frames,
                            segment=not args.no_segment, dtw=args.dtw,
                            remove_outliers=args.remove_outliers, recognition=not args.no_recognition,
                            repetitions=args.repetitions, seed=args.seed)
    started = time.perf_counter()
    report = analyze(ms, config, progress=_step_printer(show_progress), info=info)
    elapsed = time.perf_counter() - started
    out = Path(args.out) if args.out else None
    if out is not None:
        report.kernel_set.save(out)
        (out / "analysis.json").write_text(json.dumps(report.to_dict(), indent=2))
    if args.rerun:
        _record(report, args.rerun)
    if args.json:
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


def _record(report: Any, path: str) -> None:
    try:
        from service.recording import record_analysis
    except ImportError as exc:  # pragma: no cover - rerun-sdk is a core dependency
        raise InputError(f"cannot write a Rerun recording ({exc})") from None
    record_analysis(report, path=path)
    print(f"Rerun recording written to {path} (open with `rerun {path}`)", file=sys.stderr)


def render_report(ms: Any, report: Any, elapsed: float, out: Path | None) -> str:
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


# ------------------------------------------------------------------------------------------ fda


def cmd_fda(args: argparse.Namespace) -> int:
    from fpca.fda_report import fda_report

    if args.lam is not None and args.gcv:
        raise InputError("give either --lam or --gcv, not both", field="lam")
    result = fda_report(args.csv, domain=(args.domain[0], args.domain[1]), n_basis=args.n_basis, order=args.order,
                        lam=args.lam, gcv=args.gcv or args.lam is None, components=args.components, grid=args.grid)
    if args.json:
        print(json.dumps(result))
    else:
        ratios = ", ".join(f"{100 * r:.2f}%" for r in result["explained_variance_ratio"])
        print(f"{args.csv}: {len(result['scores'])} curves, lambda {result['lam']:.4g}; "
              f"explained variance {ratios}")
    return 0


# ------------------------------------------------------------------------------------------ demo


def cmd_demo(args: argparse.Namespace) -> int:
    """The main job on the embedded defaults: analysis of the Bandai raise-up-right-hand set, a held-out
    evaluation of the planner, a novel motion exported as BVH, and the thesis's NAO task."""
    from fpca.datasets.location import data_root, fetch

    try:
        root = data_root(args.data, dataset="bandai-namco-2")
    except FpcaError:
        if args.data:
            raise
        print("The Bandai data is not here: downloading it from its public source into the cache "
              "(every file checked against its SHA-256) ...", file=sys.stderr, flush=True)
        root = fetch("bandai-namco-2", progress=True, log=lambda m: print(m, file=sys.stderr))
    from fpca.datasets.bandai import load_bandai
    from service.demo import demo_evaluation, demo_nao_task, novel_motion, render_novel

    print(f"Demo: motion kernels of the Bandai raise-up-right-hand set, all 7 styles (data: {root})", flush=True)
    out = Path(args.out)
    ms = load_bandai(root, "raise-up-right-hand", progress=True)
    ns = argparse.Namespace(n_harmonics=20, n_basis=30, lam=None, n_frames=None, no_segment=False, dtw=False,
                            remove_outliers=False, no_recognition=False, repetitions=20, seed=0, out=str(out),
                            json=False, rerun=args.rerun or str(out / "analysis.rrd"))
    _analyze(ms, {"source": "bandai-namco-2", "motion": "raise-up-right-hand"}, ns, True)
    print("\n" + "=" * 100 + "\nPlanning: held-out evaluation (30% of each style held out, seed 0)", flush=True)
    report, train, test = demo_evaluation(ms, out)
    print(render_evaluation(report, train, test, None))
    print()
    print(render_novel(novel_motion(ms, out)))
    print()
    print(demo_nao_task(ms, out))
    print(f"\nEverything is in {out}/ (kernels, analysis.rrd, evaluation.json, BVH, NAO trajectories)")
    return 0


# ------------------------------------------------------------------------------------------ evaluate


def cmd_evaluate(args: argparse.Namespace) -> int:
    from fpca.planning.evaluation import EvaluationConfig, evaluate, holdout_split

    progress = not args.json and sys.stderr.isatty() or args.progress
    train, _ = load_motion_set(args.train, motion=args.motion, styles=args.styles, data=args.data, progress=progress)
    if args.test:
        test, _ = load_motion_set(args.test, motion=args.motion, styles=args.styles, data=args.data,
                                  progress=progress)
        if args.holdout is not None:
            raise InputError("give --test or --holdout, not both", field="holdout")
    else:
        train, test = holdout_split(train, args.holdout if args.holdout is not None else 0.3, args.seed)
    config = EvaluationConfig(n_harmonics=args.n_harmonics, score_bounds=args.score_bounds,
                              local_variance=args.local_variance)
    report = evaluate(train, test, config, progress=_trial_bar(len(test), progress))
    out = Path(args.out) if args.out else None
    if out is not None:
        _write_evaluation(report, test, out)
    if args.json:
        print(json.dumps(report.to_dict()))
        return 0
    print(render_evaluation(report, train, test, out))
    return 0


def _trial_bar(total: int, enabled: bool) -> Callable[[int, int], None] | None:
    if not enabled:
        return None
    from tqdm import tqdm

    bar = tqdm(total=total, desc="evaluating", unit="trial", leave=False)

    def tick(done: int, _total: int) -> None:
        bar.update(done - bar.n)
        if done == _total:
            bar.close()

    return tick


def render_evaluation(report: Any, train: Any, test: Any, out: Path | None) -> str:
    lines = [f"Held-out evaluation: {len(train)} training and {len(test)} test trials, "
             f"{len(test.classes)} classes; constraints = start, via (max hand height) and end poses, zero velocity "
             "at all three; each test trial's own length and frame rate.",
             "SSE: joint angles (rad^2); hand RMSE through FK of the trial's own skeleton; max resid: largest miss "
             "of the six constraints (rad or rad/s); peak t: hand-speed peak as a fraction of the movement; "
             "straight: first-PC share of the hand path; jerk: integral of squared joint jerk (rad^2/s^5).", "",
             "All classes:", report.table(), ""]
    lines.append("Per class: median SSE relative to quintic's / median hand RMSE (cm):")
    width = max(10, *(len(c) for c in test.classes))
    lines.append(f"  {'class':{width}s} " + " ".join(f"{m:>13s}" for m in report.methods))
    for label in sorted(set(test.labels)):
        s = report.summary(label)
        cells = " ".join(f"{s[m]['sse_vs_quintic']:6.3f}/{s[m]['median_hand_rmse_cm']:5.1f}"
                         if np.isfinite(s[m]["median_hand_rmse_cm"]) else f"{s[m]['sse_vs_quintic']:6.3f}/    -"
                         for m in report.methods)
        lines.append(f"  {label:{width}s} {cells}")
    failed = sum(len(t.failures) for t in report.trials)
    if failed:
        first = next(message for t in report.trials for message in t.failures.values())
        lines.append(f"\n{failed} plan(s) failed; first: {first}")
    if out is not None:
        lines.append(f"\nWritten to {out}/: evaluation.json, side-by-side BVH (real/optimal/mean/cubic/linear) "
                     "of one test trial per class")
    return "\n".join(lines)


def _write_evaluation(report: Any, test: Any, out: Path) -> None:
    from fpca.io.arm_export import motion_with_arm_dof, side_by_side
    from fpca.io.atomic import atomic_write_text
    from fpca.io.bvh import BvhMotion, write_bvh

    atomic_write_text(out / "evaluation.json", json.dumps(report.to_dict()))
    done: set[str] = set()
    for trial, result in zip(test, report.trials, strict=True):
        motion = trial.meta.get("bvh")
        if trial.label in done or not isinstance(motion, BvhMotion):
            continue
        shown = {"real": motion} | {m: motion_with_arm_dof(motion, result.trajectories[m], trial.meta.get("arm"))
                                    for m in ("optimal", "mean", "cubic", "linear") if m in result.trajectories}
        write_bvh(side_by_side(shown), out / f"{trial.name}_side_by_side.bvh")
        done.add(trial.label)


# ------------------------------------------------------------------------------------------ plan


def cmd_plan(args: argparse.Namespace) -> int:
    from fpca.kernel_set import KernelSet
    from fpca.planning.planner import Planner
    from service.plan_io import read_request, request_from_dict, write_result

    ks = KernelSet.load(args.kernels)
    any_class = ks[ks.labels[0]] if ks.labels else ks["*"]
    n_dof = len(any_class.dof_names)
    nao = _nao_limits(any_class.dof_names)
    if args.request:
        label, request = read_request(args.request, n_dof, nao)
    else:
        label, request = request_from_dict(_request_from_flags(args, n_dof), n_dof, source="command line",
                                           nao_limits=nao)
    label = args.label or label
    if label is None:
        raise InputError(f"name the motion class (--class); known: {', '.join(ks.labels)}", field="class")
    result = Planner(ks[label]).plan(request)
    if args.out:
        out = Path(args.out)
        if out.suffix == ".bvh" or out.name.endswith(".bvh.gz"):
            _write_plan_bvh(result, out, args.reference)
        else:
            write_result(result, out)
    if args.json or not args.out:
        print(json.dumps(result.to_dict()))
    else:
        print(f"planned {result.n_frames} frames for {label!r} ({result.method}, {result.solve_time_s * 1e3:.2f} ms, "
              f"max residual {result.max_residual:.2e}) -> {args.out}")
    return 0


def _nao_limits(dof_names: Sequence[str]) -> Any:
    from fpca.robot.nao import NAO_RIGHT

    return NAO_RIGHT.limits if tuple(dof_names) == tuple(NAO_RIGHT.joint_names) else None


def _pose(text: str, n_dof: int, what: str) -> list[float | None]:
    parts = text.split(",")
    if len(parts) != n_dof:
        raise InputError(f"{what}: {len(parts)} values for {n_dof} joints (comma-separated, 'nan' = free)",
                         field=what)
    try:
        return [None if p.strip().lower() in {"nan", ""} else float(p) for p in parts]
    except ValueError:
        raise InputError(f"{what}: not a number in {text!r}", field=what) from None


def _request_from_flags(args: argparse.Namespace, n_dof: int) -> dict[str, Any]:
    from service.plan_io import read_json

    if args.n_frames is None or args.start is None or args.end is None:
        raise InputError("give --request FILE.json, or --n-frames, --start and --end (and optional --via)",
                         field="request")
    cons: list[dict[str, Any]] = [{"kind": "position", "frame": 0, "values": _pose(args.start, n_dof, "--start"),
                                   "name": "start"},
                                  {"kind": "position", "frame": args.n_frames - 1, "name": "end",
                                   "values": _pose(args.end, n_dof, "--end")}]
    for i, via in enumerate(args.via or []):
        frame, _, values = via.partition(":")
        if not frame.strip().isdigit():
            raise InputError(f"--via {via!r}: expected FRAME:v1,v2,...", field="--via")
        cons.append({"kind": "position", "frame": int(frame), "values": _pose(values, n_dof, "--via"),
                     "name": f"via {i + 1}"})
    if args.zero_velocity:
        cons += [{"kind": "velocity", "frame": c["frame"], "values": [0.0] * n_dof, "name": f"{c['name']} velocity"}
                 for c in list(cons)]
    doc: dict[str, Any] = {"n_frames": args.n_frames, "constraints": cons, "objective": args.objective,
                           "score_bounds": not args.no_score_bounds, "units": "deg" if args.degrees else "rad"}
    if args.frame_rate:
        doc["frame_rate"] = args.frame_rate
    if args.joint_limits:
        doc["joint_limits"] = "nao" if args.joint_limits == "nao" else read_json(Path(args.joint_limits))
    return doc


def _write_plan_bvh(result: Any, out: Path, reference: str | None) -> None:
    from fpca.io.arm_export import write_arm_bvh
    from fpca.io.bvh import read_bvh

    if not reference:
        raise InputError("a .bvh output needs --reference BVH (the skeleton to write the arm motion into)",
                         field="reference")
    write_arm_bvh(out, read_bvh(reference), result.trajectory, frame_time=1.0 / result.frame_rate)


# ------------------------------------------------------------------------------------------ data


def cmd_data(args: argparse.Namespace) -> int:
    from fpca.datasets.location import data_root, fetch, verify

    if args.action == "where":
        print(data_root(args.data))
    elif args.action == "verify":
        problems = verify(args.data)
        for p in problems:
            print(p)
        print(f"{len(problems)} problem(s)")
        return 1 if problems else 0
    elif args.action == "fetch":
        if not args.dataset:
            raise InputError("name the dataset to fetch: bandai-namco-2, west-cyberglove or fda", field="dataset")
        print(fetch(args.dataset, progress=True, log=lambda m: print(m, file=sys.stderr)))
    return 0


# ------------------------------------------------------------------------------------------ parser


def build_parser() -> argparse.ArgumentParser:
    p = argparse.ArgumentParser(prog="fpca", description="Humanlike motion kernels from motion capture.")
    p.add_argument("--debug", action="store_true", help="show tracebacks of unexpected errors")
    sub = p.add_subparsers(dest="command", required=True)

    a = sub.add_parser("analyze", help="preprocess, learn motion kernels, find outliers, evaluate recognition")
    a.add_argument("source", help="dataset name (bandai, west) or a folder / file of .bvh[.gz] or glove .csv")
    a.add_argument("--motion", default="raise-up-right-hand", help="Bandai motion (raise-up-right-hand, ...)")
    a.add_argument("--styles", nargs="+", help="only these Bandai styles")
    a.add_argument("--data", help="data root (default: $FPCA_DATA, ../shared/data, the cache)")
    a.add_argument("--out", help="write the kernel set and analysis.json to this folder")
    a.add_argument("--n-harmonics", type=int, default=20, help="harmonics per posture (planning needs many)")
    a.add_argument("--n-postures", type=int, help="principal postures to keep (default: up to 99.9%% of the "
                   "variance; planning with constraints on every joint needs all of them)")
    a.add_argument("--n-basis", type=int, default=30)
    a.add_argument("--lam", type=float, help="roughness penalty (default: GCV per posture)")
    a.add_argument("--n-frames", type=int, help="common length (default: median trial length)")
    a.add_argument("--no-segment", action="store_true", help="skip automatic movement segmentation")
    a.add_argument("--dtw", action="store_true", help="align trials within each class by DTW")
    a.add_argument("--remove-outliers", action="store_true", help="drop flagged trials before learning")
    a.add_argument("--no-recognition", action="store_true", help="skip the recognition protocols")
    a.add_argument("--repetitions", type=int, default=20, help="seen-class random splits")
    a.add_argument("--seed", type=int, default=0)
    a.add_argument("--rerun", metavar="FILE.rrd", help="also write a Rerun recording of every step")
    a.add_argument("--json", action="store_true", help="machine-readable output")
    a.add_argument("--progress", action="store_true", help="show progress even when not on a terminal")
    a.set_defaults(func=cmd_analyze)

    f = sub.add_parser("fda", help="FPCA of curves in a CSV (first column time, one column per curve)")
    f.add_argument("csv")
    f.add_argument("--domain", nargs=2, type=float, required=True, metavar=("A", "B"))
    f.add_argument("--n-basis", type=int, required=True)
    f.add_argument("--order", type=int, default=4)
    f.add_argument("--lam", type=float)
    f.add_argument("--gcv", action="store_true", help="choose lambda by GCV (the default without --lam)")
    f.add_argument("--components", type=int, required=True)
    f.add_argument("--grid", type=int, default=101, help="points of the output grid, ends included")
    f.add_argument("--json", action="store_true")
    f.set_defaults(func=cmd_fda)

    d = sub.add_parser("demo", help="the main job on the embedded defaults (real Bandai data)")
    d.add_argument("--data", help="data root")
    d.add_argument("--out", default=str(DEMO_OUT), help=f"output folder (default {DEMO_OUT})")
    d.add_argument("--rerun", metavar="FILE.rrd", default=None,
                   help="where to write the Rerun recording (default OUT/analysis.rrd)")
    d.set_defaults(func=cmd_demo)

    e = sub.add_parser("evaluate", help="held-out comparison of the planner with baselines and ProMP")
    e.add_argument("--train", required=True, help="dataset name (bandai, west) or folder of recordings")
    e.add_argument("--test", help="test recordings (default: hold out --holdout of --train per class)")
    e.add_argument("--holdout", type=float, help="fraction of each class held out when --test is not given (0.3)")
    e.add_argument("--seed", type=int, default=0)
    e.add_argument("--motion", default="raise-up-right-hand")
    e.add_argument("--styles", nargs="+")
    e.add_argument("--data", help="data root")
    e.add_argument("--n-harmonics", type=int, default=29)
    e.add_argument("--local-variance", type=float, default=0.1, help="local share of the score prior")
    e.add_argument("--score-bounds", action="store_true", help="keep plans inside the class's score region")
    e.add_argument("--out", help="write evaluation.json and side-by-side BVH files here")
    e.add_argument("--json", action="store_true")
    e.add_argument("--progress", action="store_true")
    e.set_defaults(func=cmd_evaluate)

    pl = sub.add_parser("plan", help="plan a humanlike trajectory from a kernel set")
    pl.add_argument("kernels", help="kernel set folder (from fpca analyze --out) or kernel_set.npz")
    pl.add_argument("--class", dest="label", help="motion class")
    pl.add_argument("--request", help="plan request JSON (see service/plan_io.py)")
    pl.add_argument("--n-frames", type=int)
    pl.add_argument("--frame-rate", type=float)
    pl.add_argument("--start", help="start pose v1,v2,... (rad; 'nan' leaves a joint free)")
    pl.add_argument("--via", action="append", help="FRAME:v1,v2,... (repeatable)")
    pl.add_argument("--end", help="end pose")
    pl.add_argument("--zero-velocity", action="store_true", help="zero velocity at every constrained frame")
    pl.add_argument("--degrees", action="store_true", help="poses and limits in degrees")
    pl.add_argument("--objective", default="velocity", choices=["velocity", "map", "mix"])
    pl.add_argument("--no-score-bounds", action="store_true")
    pl.add_argument("--joint-limits", help="JSON file of [lower, upper] pairs, or 'nao'")
    pl.add_argument("--out", help="output .json, .csv or .bvh (with --reference)")
    pl.add_argument("--reference", help="BVH whose skeleton a .bvh output uses")
    pl.add_argument("--json", action="store_true")
    pl.set_defaults(func=cmd_plan)

    g = sub.add_parser("data", help="locate, verify or fetch the public datasets")
    g.add_argument("action", choices=["where", "verify", "fetch"])
    g.add_argument("dataset", nargs="?")
    g.add_argument("--data", help="data root")
    g.set_defaults(func=cmd_data)
    return p


def main(argv: Sequence[str] | None = None) -> int:
    parser = build_parser()
    args = parser.parse_args(argv)
    _limit_blas_threads()
    try:
        return int(args.func(args))
    except FpcaError as exc:
        print(f"error: {exc}", file=sys.stderr)
        return 2
    except KeyboardInterrupt:
        print("interrupted", file=sys.stderr)
        return 130
    except Exception as exc:  # noqa: BLE001 - the last line of defence: no traceback for users
        if args.debug:
            raise
        print(f"internal error: {type(exc).__name__}: {exc} (run with --debug for details; please report it)",
              file=sys.stderr)
        return 1


if __name__ == "__main__":
    sys.exit(main())
