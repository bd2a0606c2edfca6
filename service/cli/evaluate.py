"""``fpca evaluate``: the held-out comparison of the planner with the baselines and ProMP."""

from __future__ import annotations

import argparse
import json
from collections.abc import Callable
from dataclasses import dataclass
from pathlib import Path
from typing import TYPE_CHECKING

import numpy as np

from fpca.errors import InputError
from service.cli.options import (
    add_arm_options,
    add_recording_options,
    arm_selection,
    fraction,
    non_negative,
    positive,
    recording_target,
    show_progress,
)
from service.cli.sources import load_motion_set

if TYPE_CHECKING:
    from fpca.io.arm import ArmSelection
    from fpca.motion import MotionSet
    from fpca.planning.evaluation import EvaluationReport
    from service.recording import RecordingTarget

DEFAULT_HOLDOUT = 0.3
MAX_SAMPLES = 100  # as a plan request's samples.n (fpca.planning.sampling.MAX_SAMPLES; not imported: it loads scipy)


@dataclass(frozen=True)
class EvaluateOptions:
    train: str
    test: str | None = None
    holdout: float = DEFAULT_HOLDOUT
    seed: int = 0
    motion: str = "raise-up-right-hand"
    styles: tuple[str, ...] | None = None
    data: str | None = None
    n_harmonics: int = 29
    local_variance: float = 0.1
    score_bounds: bool = False
    out: Path | None = None
    rerun: RecordingTarget | None = None
    json: bool = False
    progress: bool = False
    arm: ArmSelection | None = None
    samples: int = 0
    sample_seed: int | None = None  # None: --seed

    @classmethod
    def from_args(cls, ns: argparse.Namespace) -> EvaluateOptions:
        if ns.test and ns.holdout is not None:
            raise InputError("give --test or --holdout, not both")
        holdout = fraction(ns.holdout, "--holdout")
        return cls(train=ns.train, test=ns.test, holdout=DEFAULT_HOLDOUT if holdout is None else holdout,
                   seed=ns.seed, motion=ns.motion, styles=tuple(ns.styles) if ns.styles else None, data=ns.data,
                   n_harmonics=positive(ns.n_harmonics, "--n-harmonics"),
                   local_variance=non_negative(ns.local_variance, "--local-variance"),
                   score_bounds=ns.score_bounds, out=Path(ns.out) if ns.out else None,
                   rerun=recording_target(ns.rerun, ns.spawn), json=ns.json, progress=ns.progress,
                   arm=arm_selection(ns), samples=_samples(ns.samples),
                   sample_seed=None if ns.sample_seed is None else non_negative(ns.sample_seed, "--sample-seed"))


def register(sub: argparse._SubParsersAction[argparse.ArgumentParser]) -> None:
    e = sub.add_parser("evaluate", help="held-out comparison of the planner with baselines and ProMP")
    e.add_argument("--train", required=True, help="dataset name (bandai, west) or folder of recordings")
    e.add_argument("--test", help="test recordings (default: hold out --holdout of --train per class)")
    e.add_argument("--holdout", type=float,
                   help=f"fraction of each class held out when --test is not given ({DEFAULT_HOLDOUT})")
    e.add_argument("--seed", type=int, default=0, help="random seed of the held-out split (default 0)")
    e.add_argument("--motion", default="raise-up-right-hand", help="Bandai motion (default raise-up-right-hand)")
    e.add_argument("--styles", nargs="+", help="only these Bandai styles (default: all 7)")
    e.add_argument("--data", help="data root")
    e.add_argument("--n-harmonics", type=int, default=29,
                   help="harmonics per posture, capped by the class's trial count (default 29)")
    e.add_argument("--local-variance", type=float, default=0.1, help="local share of the score prior")
    e.add_argument("--score-bounds", action="store_true", help="keep plans inside the class's score region")
    e.add_argument("--out", help="write evaluation.json and side-by-side BVH files here")
    add_recording_options(e, "one test trial per class (every method, the skeleton and NAO's arm)")
    e.add_argument("--json", action="store_true", help="machine-readable output")
    add_arm_options(e)
    e.add_argument("--progress", action="store_true", help="show progress even when not on a terminal")
    e.add_argument("--samples", type=int, default=0, metavar="N",
                   help="also score N sampled plans per test trial (and N conditioned ProMP samples) as forecasts: "
                        f"energy score, closest sample, jerk and lateral hand speed (1..{MAX_SAMPLES}; default 0: off)")
    e.add_argument("--sample-seed", type=int, metavar="SEED",
                   help="seed of the sampled plans (default: --seed)")
    e.set_defaults(run=lambda ns: run(EvaluateOptions.from_args(ns)))


def run(opts: EvaluateOptions) -> int:
    from fpca.planning.evaluation import EvaluationConfig, evaluate, holdout_split

    progress = show_progress(opts.progress, opts.json)
    train, _ = load_motion_set(opts.train, motion=opts.motion, styles=opts.styles, data=opts.data, progress=progress,
                               arm=opts.arm)
    if opts.test:
        test, _ = load_motion_set(opts.test, motion=opts.motion, styles=opts.styles, data=opts.data,
                                  progress=progress, arm=opts.arm)
    else:
        train, test = holdout_split(train, opts.holdout, opts.seed)
    config = EvaluationConfig(n_harmonics=opts.n_harmonics, score_bounds=opts.score_bounds,
                              local_variance=opts.local_variance, samples=opts.samples,
                              sample_seed=opts.seed if opts.sample_seed is None else opts.sample_seed)
    report = evaluate(train, test, config, progress=_trial_bar(len(test), progress))
    if opts.out is not None:
        _write_evaluation(report, test, opts.out)
    if opts.rerun is not None:
        _record(report, test, opts.rerun)
    if opts.json:
        print(json.dumps(report.to_dict()))
    else:
        print(render_evaluation(report, train, test, opts.out))
    return 0


def _samples(n: int) -> int:
    if not 0 <= n <= MAX_SAMPLES:
        raise InputError(f"--samples: {n} is outside 0..{MAX_SAMPLES}")
    return n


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


def render_evaluation(report: EvaluationReport, train: MotionSet, test: MotionSet, out: Path | None) -> str:
    lines = [f"Held-out evaluation: {len(train)} training and {len(test)} test trials, "
             f"{len(test.classes)} classes; constraints = start, via (max hand height) and end poses, zero velocity "
             "at all three; each test trial's own length and frame rate.",
             "SSE: joint angles (rad^2); hand RMSE through FK of the trial's own skeleton; max resid: largest miss "
             "of the six constraints (rad or rad/s); peak t: hand-speed peak as a fraction of the movement; "
             "straight: first-PC share of the hand path; jerk: integral of squared joint jerk (rad^2/s^5).", "",
             "All classes:", report.table(), ""]
    if report.config.samples:
        lines += [report.sampling_table(), ""]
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


def _record(report: EvaluationReport, test: MotionSet, target: RecordingTarget) -> None:
    """The first test trial of each class, one blueprint tab per trial."""
    import sys

    import rerun as rr

    from service.recording import PLAN_APPLICATION_ID
    from service.recording.plans import evaluation_layout, plans_blueprint
    from service.recording.stream import record_to

    shown: dict[str, int] = {}
    for i, (trial, result) in enumerate(zip(test, report.trials, strict=True)):
        if result.trajectories:
            shown.setdefault(trial.label, i)
    layouts = [evaluation_layout(report.trials[i], test[i]) for i in shown.values()]
    if not layouts:
        raise InputError("no test trial kept its trajectories: nothing to record", field="rerun")

    def write(rec: rr.RecordingStream) -> None:
        for layout in layouts:
            layout.log(rec)

    record_to(target, PLAN_APPLICATION_ID, plans_blueprint(layouts), write)
    print(f"Rerun recording of {len(layouts)} test trial(s) sent to {target.describe()}", file=sys.stderr)


def _write_evaluation(report: EvaluationReport, test: MotionSet, out: Path) -> None:
    from fpca.io.arm import ArmJoints
    from fpca.io.arm_export import motion_with_arm_dof, side_by_side
    from fpca.io.atomic import atomic_write_text
    from fpca.io.bvh import BvhMotion, write_bvh

    atomic_write_text(out / "evaluation.json", json.dumps(report.to_dict()))
    done: set[str] = set()
    for trial, result in zip(test, report.trials, strict=True):
        motion = trial.meta.get("bvh")
        if trial.label in done or not isinstance(motion, BvhMotion):
            continue
        arm = trial.meta.get("arm")
        joints = arm if isinstance(arm, ArmJoints | str) else None
        shown = {"real": motion} | {m: motion_with_arm_dof(motion, result.trajectories[m], joints)
                                    for m in ("optimal", "mean", "cubic", "linear") if m in result.trajectories}
        write_bvh(side_by_side(shown), out / f"{trial.name}_side_by_side.bvh")
        done.add(trial.label)
