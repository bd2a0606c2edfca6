"""Benchmark: streaming a whole analysis to a Rerun recording, against per-frame logging of the trials.

Run ``python bench/bench_recording.py``. Same run, same data (the 371 Bandai raises): ``record_analysis``
(wide entities, ``send_columns``) against the naive peer that logs each trial's curves one frame at a time
with ``rec.log(..., rr.Scalars(...))``. Prints medians and the ratio.
"""

from __future__ import annotations

import sys
import tempfile
from pathlib import Path

import rerun as rr
from threadpoolctl import threadpool_limits

sys.path.insert(0, str(Path(__file__).resolve().parent))
from timing import median_seconds  # noqa: E402

from fpca.analysis import AnalysisConfig, analyze, preprocess  # noqa: E402
from fpca.datasets.bandai import load_bandai  # noqa: E402
from service.recording import make_recording, record_analysis  # noqa: E402


def main() -> int:
    with threadpool_limits(1):
        ms = load_bandai(None, "raise-up-right-hand")
        config = AnalysisConfig(recognition=False)
        report = analyze(ms, config)
        prepared = preprocess(ms, config)
    data = prepared.as_array()
    with tempfile.TemporaryDirectory() as tmp:
        def ours() -> None:
            rec = make_recording(recording_id="bench")
            record_analysis(report, prepared, path=Path(tmp) / "ours.rrd", rec=rec)

        def per_frame() -> None:
            rec = make_recording(recording_id="bench-naive")
            rec.save(str(Path(tmp) / "naive.rrd"))
            for i, trial in enumerate(prepared):
                for f in range(data.shape[1]):
                    rec.set_time("frame", sequence=f)
                    rec.log(f"/analysis/trials/{trial.label}/{i}", rr.Scalars(data[i, f]))
            rec.flush()
            rec.disconnect()

        t_ours = median_seconds(ours, 5, warmup=False)
        t_naive = median_seconds(per_frame, 3, warmup=False)
    print(f"{len(prepared)} trials x {data.shape[1]} frames x {data.shape[2]} DOF")
    print(f"record_analysis (whole analysis, send_columns): {t_ours * 1e3:8.1f} ms")
    print(f"per-frame rec.log of the trials only (peer):    {t_naive * 1e3:8.1f} ms")
    print(f"ratio peer / ours: {t_naive / t_ours:.1f}x")
    return 0


if __name__ == "__main__":
    sys.exit(main())
