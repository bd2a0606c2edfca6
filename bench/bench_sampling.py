"""Benchmark: a plan request with 20 sampled plans against the same request without, in the same run.

Run ``python bench/bench_sampling.py [--requests N] [--samples 20]``. A kernel set built from the Bandai
"normal" raises as the service builds it (:func:`fpca.kernel_build.class_planning_kernels`, 29 harmonics, the
class's median length); requests are the thesis task of real trials (start, via at 0.3 of the movement and end
poses, zero velocity at all three, 30 fps, the class's length), timed one by one through the service's own
document path (:func:`service.core.plans.plan_checked`, :func:`service.core.wire.plan_document`,
:func:`service.core.plans.drawn_samples` / :func:`~service.core.plans.with_samples`: what HTTP and Zenoh answer,
without the transport), the plain and the sampled request alternating so that both see the same machine:

1. equality-only (the closed form; the samples: the conditional Gaussian, exact);
2. joint limits on every frame: the recorded range of the class shrunk by 10 % of its span at each side and
   widened per request to its own poses (they bind: the samples need rejection or hit-and-run);

Warm: one untimed request of each kind first. One BLAS thread.
"""

from __future__ import annotations

import argparse
import os
import sys
import time
from collections import Counter
from collections.abc import Callable

import numpy as np
from threadpoolctl import threadpool_limits

from fpca.datasets.bandai import load_bandai
from fpca.kernel_build import BuildConfig, class_planning_kernels
from fpca.planning import ClassPlanner, Constraint, PlanRequest, position, velocity
from fpca.planning.sampling import sample_plan
from fpca.preprocess import length_normalise
from service.core.plans import drawn_samples, plan_checked, with_samples
from service.core.wire import plan_document
from service.schemas import KernelSetRef, SamplesIn

LABEL = "normal"


def task(trial: np.ndarray, n: int) -> tuple[Constraint, ...]:
    via, zero = round(0.3 * (n - 1)), np.zeros(trial.shape[1])
    frames = (0, via, n - 1)
    return (*(position(trial[f], f) for f in frames), *(velocity(zero, f) for f in frames))


def limits(trials: np.ndarray, trial: np.ndarray, n: int) -> np.ndarray:
    lo, hi = trials.min(axis=(0, 1)), trials.max(axis=(0, 1))
    span = hi - lo
    frames = [0, round(0.3 * (n - 1)), n - 1]
    lo = np.minimum(lo + 0.1 * span, trial[frames].min(axis=0) - 1e-3)
    hi = np.maximum(hi - 0.1 * span, trial[frames].max(axis=0) + 1e-3)
    return np.column_stack([lo, hi])


def timed(call: Callable[[], object]) -> float:
    start = time.perf_counter()
    call()
    return time.perf_counter() - start


def main(argv: list[str] | None = None) -> int:
    parser = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    parser.add_argument("--requests", type=int, default=200)
    parser.add_argument("--samples", type=int, default=20)
    parser.add_argument("--data", default=os.environ.get("FPCA_DATA", "../shared/data"))
    args = parser.parse_args(argv)
    ms = load_bandai(args.data, "raise-up-right-hand", styles=(LABEL,))
    n = int(np.median([t.n_frames for t in ms]))
    kernels = class_planning_kernels(ms, LABEL, BuildConfig(29, 30), n)
    trials = np.stack([t.data for t in length_normalise(ms, n)])
    planner = ClassPlanner(kernels)
    ref = KernelSetRef(name="bench", digest="-")
    samples = SamplesIn(n=args.samples, seed=0)
    rng = np.random.default_rng(0)
    print(f"{LABEL}: {len(trials)} trials, {n} frames, {kernels.n_postures} x {kernels.n_harmonics} weights; "
          f"{args.requests} requests per case, {args.samples} samples; one BLAS thread")
    print(f"{'case':34s} {'plain ms':>9s} {'sampled ms':>11s} {'ratio':>6s} {'p99 plain':>10s} {'p99 sampled':>12s}"
          "  sample method")
    with threadpool_limits(1):
        for case in ("equality-only", "joint limits on every frame"):
            requests = []
            for i in rng.integers(0, len(trials), args.requests):
                lim = limits(trials, trials[i], n) if case != "equality-only" else None
                requests.append(PlanRequest(n, task(trials[i], n), frame_rate=30.0, joint_limits=lim))

            def plain(r: PlanRequest) -> bytes:
                return plan_document(plan_checked(planner, r), LABEL, ref)

            def sampled(r: PlanRequest) -> bytes:
                result = plan_checked(planner, r)
                return with_samples(plan_document(result, LABEL, ref), drawn_samples(planner, r, result, samples))

            plain(requests[0])
            sampled(requests[0])
            t_plain, t_sampled = [], []
            for r in requests:
                t_plain.append(timed(lambda: plain(r)))  # noqa: B023 - called at once, in this iteration
                t_sampled.append(timed(lambda: sampled(r)))  # noqa: B023
            methods = Counter(sample_plan(planner, r, planner.plan(r), args.samples, 0).method for r in requests[:20])
            mp, msd = 1e3 * np.median(t_plain), 1e3 * np.median(t_sampled)
            print(f"{case:34s} {mp:9.3f} {msd:11.3f} {msd / mp:6.1f} {1e3 * np.percentile(t_plain, 99):10.3f} "
                  f"{1e3 * np.percentile(t_sampled, 99):12.3f}  {dict(methods)} (of 20)")
    return 0


if __name__ == "__main__":
    sys.exit(main())
