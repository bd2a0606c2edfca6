"""Training-data diagnostic of the sampling prior (docs/sampling.md): the jerk of unconstrained draws of a class's
score prior, with and without its local term, against the class's training trials and their own fitted curves.

Run ``python tools/sampling_prior_diagnostic.py [--data DIR]``. Only the training side of ``fpca evaluate``'s
split (seed 0, 30 % held out) is read: nothing here looks at held-out trials.
"""

from __future__ import annotations

import argparse
import os
import sys

import numpy as np

from fpca.datasets.bandai import load_bandai
from fpca.kernel_build import BuildConfig, class_planning_kernels
from fpca.planning.evaluation import holdout_split
from fpca.planning.metrics import jerk_cost
from fpca.planning.prior import score_prior


def main(argv: list[str] | None = None) -> int:
    parser = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    parser.add_argument("--data", default=os.environ.get("FPCA_DATA", "../shared/data"))
    parser.add_argument("--draws", type=int, default=200)
    args = parser.parse_args(argv)
    print("median jerk (rad^2/s^5): training trials, their fitted curves, prior draws with / without the local term")
    for motion in ("raise-up-right-hand", "wave-right-hand"):
        train, _ = holdout_split(load_bandai(args.data, motion), 0.3, 0)
        for label in ("normal", "active"):
            trials = train.of_class(label)
            n = int(np.median([t.n_frames for t in trials]))
            kernels = class_planning_kernels(train, label, BuildConfig(29, 30), n)
            t, rng = np.linspace(0, 1, n), np.random.default_rng(0)
            real = np.median([jerk_cost(trial.data, trial.frame_rate) for trial in trials])
            fitted = np.median([jerk_cost(kernels.trajectories(s, t), 30.0) for s in kernels.scores])
            draws = []
            for local in (0.1, 0.0):
                W = rng.multivariate_normal(kernels.centroid.reshape(-1), score_prior(kernels, 0.1, local), args.draws)
                draws.append(np.median([jerk_cost(kernels.trajectories(w.reshape(kernels.centroid.shape), t), 30.0)
                                        for w in W]))
            print(f"{motion:20s} {label:8s} {real:10.3g} {fitted:10.3g} {draws[0]:10.3g} {draws[1]:10.3g}")
    return 0


if __name__ == "__main__":
    sys.exit(main())
