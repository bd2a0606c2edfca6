"""Benchmark: our smoothing + FPCA against scikit-fda's BasisSmoother + FPCA, on the same curves.

Run ``python bench/bench_fpca.py [--repeats N]``. For each data set it times (median over N runs,
each run averaging enough calls to last a few milliseconds):

- ``ours (warm)``: ``fit_fpca_from_samples`` with the basis built once (design, Gram, penalty and
  smoothing map cached): the hot path of kernel learning.
- ``ours (cold)``: the same including building the basis and every matrix from scratch.
- ``scikit-fda``: ``FDataGrid`` + ``BasisSmoother(...).fit_transform`` + ``FPCA(K).fit``, as called.

Both run with one BLAS thread by default (``--blas-threads``). It also checks that both give the same
explained-variance ratios, so the timing compares equal work.
``compare_fpca`` is the reusable core (other benchmarks import it).
"""

from __future__ import annotations

import argparse
import os
import statistics
import sys
import timeit
from collections.abc import Callable
from pathlib import Path
from typing import Any

import numpy as np
import skfda
from numpy.typing import NDArray
from skfda.misc.operators import LinearDifferentialOperator
from skfda.misc.regularization import L2Regularization
from skfda.preprocessing.dim_reduction import FPCA
from skfda.preprocessing.smoothing import BasisSmoother
from skfda.representation.basis import BSplineBasis as SkBSplineBasis
from threadpoolctl import threadpool_limits

from fpca.functional import BSplineBasis, FunctionalPCA, Smoother, fit_fpca_from_samples
from fpca.io.curves_csv import read_curves_csv

FloatArray = NDArray[np.float64]
DATA_DIR = Path(os.environ.get("FPCA_DATA") or Path(__file__).resolve().parents[2] / "shared" / "data") / "fda"
TARGET_SPEEDUP = 50.0


def _median_seconds(call: Callable[[], object], repeats: int, budget_s: float = 0.005) -> float:
    """Median wall time of one call, over ``repeats`` runs of enough calls to fill ``budget_s``."""
    call()  # warm caches and imports outside the timing
    once = timeit.timeit(call, number=1)
    number = max(1, int(budget_s / max(once, 1e-9)))
    runs = timeit.repeat(call, repeat=repeats, number=number)
    return statistics.median(runs) / number


def _skfda_fit(t: FloatArray, Y: FloatArray, domain: tuple[float, float], n_basis: int, lam: float, k: int) -> FPCA:
    basis = SkBSplineBasis(domain_range=domain, n_basis=n_basis, order=4)
    smoother = BasisSmoother(
        basis,
        smoothing_parameter=lam,
        regularization=L2Regularization(LinearDifferentialOperator(2)),
        return_basis=True,
    )
    fd = smoother.fit_transform(skfda.FDataGrid(Y.T, t, domain_range=domain))
    return FPCA(n_components=k).fit(fd)


def _ours_cold(t: FloatArray, Y: FloatArray, domain: tuple[float, float], n_basis: int, lam: float, k: int) -> None:
    basis = BSplineBasis(n_basis, domain)
    FunctionalPCA(n_components=k).fit(Smoother(basis, t).smooth(Y, lam))


def compare_fpca(
    t: FloatArray,
    Y: FloatArray,
    n_basis: int,
    lam: float,
    K: int,
    repeats: int = 7,
    domain: tuple[float, float] | None = None,
    blas_threads: int | None = 1,
) -> dict[str, Any]:
    """Time our smoothing + FPCA against scikit-fda's on curves ``Y`` sampled at ``t``.

    Parameters
    ----------
    t : array, shape (n_samples,)
    Y : array, shape (n_samples, n_curves)
    n_basis : int
        Cubic B-spline basis size (uniform knots) for both libraries.
    lam : float
        Smoothing parameter (2nd-derivative penalty) for both.
    K : int
        Number of components.
    repeats : int
        Runs whose median is reported.
    domain : (a, b) or None
        Basis domain; defaults to ``(t[0], t[-1])``.
    blas_threads : int or None
        BLAS threads for both libraries while timing; None leaves the process setting alone.

    Returns
    -------
    dict
        ``ours_warm_ms``, ``ours_cold_ms``, ``skfda_ms`` (median per fit), ``speedup_warm``,
        ``speedup_cold`` (skfda / ours), ``max_ratio_diff`` (max relative difference of the
        explained-variance ratios), and the problem size.
    """
    if blas_threads is None:
        return _compare(t, Y, n_basis, lam, K, repeats, domain)
    with threadpool_limits(limits=blas_threads, user_api="blas"):
        return _compare(t, Y, n_basis, lam, K, repeats, domain)


def _compare(
    t: FloatArray,
    Y: FloatArray,
    n_basis: int,
    lam: float,
    K: int,
    repeats: int,
    domain: tuple[float, float] | None,
) -> dict[str, Any]:
    dom = (float(t[0]), float(t[-1])) if domain is None else domain
    basis = BSplineBasis(n_basis, dom)
    ours, _ = fit_fpca_from_samples(t, Y, basis, lam, K)
    theirs = _skfda_fit(t, Y, dom, n_basis, lam, K)
    warm = _median_seconds(lambda: fit_fpca_from_samples(t, Y, basis, lam, K), repeats)
    cold = _median_seconds(lambda: _ours_cold(t, Y, dom, n_basis, lam, K), repeats)
    sk = _median_seconds(lambda: _skfda_fit(t, Y, dom, n_basis, lam, K), repeats, budget_s=0.0)
    ratio_diff = np.abs(ours.explained_variance_ratio_ / theirs.explained_variance_ratio_ - 1.0)
    return {
        "n_samples": int(t.size),
        "n_curves": int(Y.shape[1]),
        "n_basis": n_basis,
        "lam": lam,
        "K": K,
        "ours_warm_ms": warm * 1e3,
        "ours_cold_ms": cold * 1e3,
        "skfda_ms": sk * 1e3,
        "speedup_warm": sk / warm,
        "speedup_cold": sk / cold,
        "max_ratio_diff": float(np.max(ratio_diff)),
    }


def _resampled_pinch(n_curves: int = 75, n_samples: int = 100, seed: int = 0) -> tuple[FloatArray, FloatArray]:
    """Real pinch curves recombined: each new curve is a random convex mix of two recorded ones,
    resampled to ``n_samples`` times over the same 0.3 s (shape (n_samples, n_curves), N)."""
    t, Y, _ = read_curves_csv(DATA_DIR / "pinch_N.csv")
    rng = np.random.default_rng(seed)
    grid = np.linspace(t[0], t[-1], n_samples)
    pairs = rng.integers(0, Y.shape[1], size=(n_curves, 2))
    weights = rng.uniform(0.0, 1.0, size=n_curves)
    mixed = Y[:, pairs[:, 0]] * weights + Y[:, pairs[:, 1]] * (1.0 - weights)
    return grid, np.column_stack([np.interp(grid, t, mixed[:, i]) for i in range(n_curves)])


def _cases() -> list[tuple[str, FloatArray, FloatArray, tuple[float, float], int, float]]:
    cases = []
    for name, domain, n_basis, lam in [
        ("pinch_N.csv", (0.0, 0.3), 25, 1e-6),
        ("gait_hip_deg.csv", (0.0, 1.0), 12, 1e-5),
        ("gait_knee_deg.csv", (0.0, 1.0), 12, 1e-6),
    ]:
        t, Y, _ = read_curves_csv(DATA_DIR / name)
        cases.append((name, t, Y, domain, n_basis, lam))
    t, Y = _resampled_pinch()
    cases.append(("pinch resampled 75x100", t, Y, (0.0, 0.3), 30, 1e-6))
    t, Y, _ = read_curves_csv(DATA_DIR / "handwrit_x_m.csv")
    cases.append(("handwrit_x_m.csv", t, Y, (0.0, 2300.0), 80, 1e2))
    return cases


def main(argv: list[str] | None = None) -> int:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--repeats", type=int, default=7, help="runs per timing (median reported)")
    parser.add_argument("--components", type=int, default=4)
    parser.add_argument(
        "--blas-threads",
        type=int,
        default=1,
        help="BLAS threads for both libraries (0: the library default). These matrices are small: "
        "extra BLAS threads only add hand-off cost, and thrash when the other cores are busy",
    )
    args = parser.parse_args(argv)
    threads = args.blas_threads if args.blas_threads > 0 else None
    setting = f"{threads} BLAS thread(s)" if threads else "default BLAS threads"
    return _run(args.repeats, args.components, threads, setting)


def _run(repeats: int, components: int, threads: int | None, setting: str) -> int:
    print(f"median of {repeats} runs, K = {components}, {setting}")
    header = (
        f"{'data':<24} {'N x n':>9} {'basis':>5} {'ours warm':>10} {'ours cold':>10} {'scikit-fda':>11} "
        f"{'x warm':>8} {'x cold':>7} {'evr diff':>9}"
    )
    print(header)
    print("-" * len(header))
    worst = np.inf
    for name, t, Y, domain, n_basis, lam in _cases():
        r = compare_fpca(t, Y, n_basis, lam, components, repeats, domain, threads)
        worst = min(worst, r["speedup_warm"])
        print(
            f"{name:<24} {r['n_curves']:>4}x{r['n_samples']:<4} {n_basis:>5} {r['ours_warm_ms']:>8.3f}ms "
            f"{r['ours_cold_ms']:>8.3f}ms {r['skfda_ms']:>9.1f}ms {r['speedup_warm']:>7.0f}x "
            f"{r['speedup_cold']:>6.0f}x {r['max_ratio_diff']:>9.1e}"
        )
    verdict = "meets" if worst >= TARGET_SPEEDUP else "MISSES"
    print(f"\nslowest warm speed-up {worst:.0f}x: {verdict} the {TARGET_SPEEDUP:.0f}x target")
    return 0


if __name__ == "__main__":
    sys.exit(main())
