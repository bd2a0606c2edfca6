"""Benchmark: what the Rerun recordings cost against the analysis they record, and how big they are.

Run ``python bench/bench_recording.py`` (``--repetitions N`` for the recognition splits; the CLI's default is 20).
Same run, same data (the 371 Bandai raises):

- the analysis (``fpca.analysis.analyze`` with ``fpca analyze``'s defaults) once, against ``record_analysis``
  (every step, bulk ``send_columns``; median of 3) -> the recording's share of the analysis time (target <= 10 %);
- the naive peer that logs each trial's curves one frame at a time with ``rec.log(..., rr.Scalars(...))``;
- the size of each recording kind (analysis, one evaluation trial, one plan, the NAO task) and the share of it
  that is the blueprint (the same blueprint saved alone as ``.rbl``).
"""

from __future__ import annotations

import argparse
import sys
import tempfile
import time
from pathlib import Path

import rerun as rr
from threadpoolctl import threadpool_limits

sys.path.insert(0, str(Path(__file__).resolve().parent))
from timing import median_seconds  # noqa: E402

from fpca.analysis import AnalysisConfig, analyze, preprocess  # noqa: E402
from fpca.datasets.bandai import load_bandai  # noqa: E402
from fpca.planning.evaluation import evaluate, holdout_split  # noqa: E402
from service.demo import demo_nao_task, novel_motion  # noqa: E402
from service.recording import (  # noqa: E402
    APPLICATION_ID,
    PLAN_APPLICATION_ID,
    analysis_blueprint,
    make_recording,
    record_analysis,
    record_evaluation_trial,
)
from service.recording.plans import evaluation_layout  # noqa: E402


def main() -> int:
    p = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    p.add_argument("--repetitions", type=int, default=20, help="seen-class recognition splits (CLI default 20)")
    args = p.parse_args()
    with threadpool_limits(1):
        ms = load_bandai(None, "raise-up-right-hand")
        config = AnalysisConfig(n_harmonics=20, repetitions=args.repetitions)  # what `fpca analyze` runs
        started = time.perf_counter()
        report = analyze(ms, config)
        t_analysis = time.perf_counter() - started
        prepared = preprocess(ms, config)
    data = prepared.as_array()
    with tempfile.TemporaryDirectory() as tmp_dir:
        tmp = Path(tmp_dir)

        def ours() -> None:
            record_analysis(report, prepared, raw=ms, path=tmp / "analysis.rrd", rec=make_recording(recording_id="b"))

        def per_frame() -> None:
            rec = make_recording(recording_id="bench-naive")
            rec.save(str(tmp / "naive.rrd"))
            for i, trial in enumerate(prepared):
                for f in range(data.shape[1]):
                    rec.set_time("frame", sequence=f)
                    rec.log(f"/analysis/trials/{trial.label}/{i}", rr.Scalars(data[i, f]))
            rec.flush()
            rec.disconnect()

        t_ours = median_seconds(ours, 3, warmup=False)
        t_naive = median_seconds(per_frame, 1, warmup=False)
        analysis_blueprint(report, prepared, ms).save(APPLICATION_ID, tmp / "analysis.rbl")
        train, test = holdout_split(ms, 0.3, 0)
        trial_evaluation = evaluate(train, test.subset([0])).trials[0]  # one held-out trial, as the demo records
        record_evaluation_trial(trial_evaluation, test[0], tmp / f"evaluation_{test[0].name}.rrd")
        evaluation_layout(trial_evaluation, test[0]).blueprint().save(PLAN_APPLICATION_ID, tmp / "trial.rbl")
        novel_motion(ms, tmp)
        demo_nao_task(ms, tmp)
        sizes: dict[str, tuple[Path, Path | None]] = {"analysis": (tmp / "analysis.rrd", tmp / "analysis.rbl")}
        sizes |= {"evaluation trial": (next(tmp.glob("evaluation_*.rrd")), tmp / "trial.rbl"),
                  "single plan": (next(tmp.glob("novel_*.rrd")), None), "NAO task": (tmp / "nao_task.rrd", None)}
        print(f"{len(prepared)} trials x {data.shape[1]} frames x {data.shape[2]} DOF "
              f"(recognition with {args.repetitions} seen-class splits)")
        print(f"analysis (fpca analyze's computation):            {t_analysis:8.2f} s")
        print(f"record_analysis (every step, send_columns):        {t_ours:8.2f} s  "
              f"= {100 * t_ours / t_analysis:.1f} % of the analysis (target <= 10 %)")
        print(f"per-frame rec.log of the normalised trials (peer): {t_naive:8.2f} s  = {t_naive / t_ours:.1f}x ours")
        for name, (rrd, rbl) in sizes.items():
            size = rrd.stat().st_size
            share = f", blueprint {rbl.stat().st_size / 1024:.0f} KB = {100 * rbl.stat().st_size / size:.1f} %" \
                if rbl is not None else ""
            print(f"  {name:17s} {size / 1024:9.0f} KB{share}")
    return 0


if __name__ == "__main__":
    sys.exit(main())
