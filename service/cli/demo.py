"""``fpca demo``: the main job on the embedded defaults (see :mod:`service.demo` for its planning part)."""

from __future__ import annotations

import argparse
import sys
from dataclasses import dataclass
from pathlib import Path

from fpca.errors import FpcaError
from service.cli.options import add_recording_options, recording_target

DEMO_OUT = Path("out") / "demo"
DEMO_MOTION = "raise-up-right-hand"


@dataclass(frozen=True)
class DemoOptions:
    data: str | None = None
    out: Path = DEMO_OUT
    rerun: str | None = None  # default: OUT/analysis.rrd
    spawn: bool = False

    @classmethod
    def from_args(cls, ns: argparse.Namespace) -> DemoOptions:
        recording_target(ns.rerun, ns.spawn)  # checked now, before minutes of work
        return cls(data=ns.data, out=Path(ns.out), rerun=ns.rerun, spawn=ns.spawn)


def register(sub: argparse._SubParsersAction[argparse.ArgumentParser]) -> None:
    d = sub.add_parser("demo", help="the offline tour: analysis, held-out evaluation, BVH and NAO exports "
                                    "into out/demo/")
    d.add_argument("--data", help="data root (default: $FPCA_DATA, ../shared/data, the cache)")
    d.add_argument("--out", default=str(DEMO_OUT), help=f"output folder (default {DEMO_OUT})")
    add_recording_options(d, "the analysis", "OUT/analysis.rrd; the plans go to OUT/*.rrd")
    d.set_defaults(run=lambda ns: run(DemoOptions.from_args(ns)))


def run(opts: DemoOptions) -> int:
    """Analysis of the Bandai raise-up-right-hand set, a held-out evaluation of the planner, a novel motion
    exported as BVH, and the thesis's NAO task."""
    from fpca.analysis import AnalysisConfig
    from fpca.datasets.bandai import load_bandai
    from fpca.datasets.location import data_root, fetch
    from service.cli.analyze import analyze_and_report
    from service.cli.evaluate import render_evaluation
    from service.demo import demo_evaluation, demo_nao_task, novel_motion, render_novel

    try:
        root = data_root(opts.data, dataset="bandai-namco-2")
    except FpcaError:
        if opts.data:
            raise
        print("The Bandai data is not here: downloading it from its public source into the cache "
              "(every file checked against its SHA-256) ...", file=sys.stderr, flush=True)
        root = fetch("bandai-namco-2", progress=True, log=lambda m: print(m, file=sys.stderr))
    print(f"Demo: motion kernels of the Bandai {DEMO_MOTION} set, all 7 styles (data: {root})", flush=True)
    out = opts.out
    ms = load_bandai(root, DEMO_MOTION, progress=True)
    analyze_and_report(ms, {"source": "bandai-namco-2", "motion": DEMO_MOTION},
                       AnalysisConfig(n_harmonics=20, n_basis=30, repetitions=20, seed=0), out=out,
                       rerun=recording_target(opts.rerun or str(out / "analysis.rrd"), opts.spawn), as_json=False,
                       progress=True)
    print("\n" + "=" * 100 + "\nPlanning: held-out evaluation (30% of each style held out, seed 0)", flush=True)
    report, train, test = demo_evaluation(ms, out)
    print(render_evaluation(report, train, test, None))
    print()
    print(render_novel(novel_motion(ms, out)))
    print()
    print(demo_nao_task(ms, out))
    print(f"\nEverything is in {out}/ (kernels, analysis.rrd, evaluation.json, BVH, NAO trajectories)")
    return 0
