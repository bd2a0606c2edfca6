"""Benchmark: building the motion kernels of the whole Bandai raise-up-right-hand set.

Run ``python bench/bench_kernels.py [--repeats N]`` (``make bench``). Times, in one run on this machine:

- reading the 371 BVH files (parse + 4-DOF extraction), for scale;
- the kernel build from the read trials: length normalisation, principal postures, GCV, pooled and
  per-style FPCA (the ``MotionKernels.fit`` that ``fpca analyze`` runs), without and with DTW alignment;
- our FPCA against scikit-fda's on the *same* curves (each posture's projected curves, same basis and
  lambda), printed as the ratio scikit-fda / ours.

Targets: the build without DTW under 1 s; our FPCA at least 50x faster than scikit-fda's fit as called.
One BLAS thread throughout (the CLI and service set the same).
"""

from __future__ import annotations

import argparse
import sys
from pathlib import Path

from threadpoolctl import threadpool_limits

sys.path.insert(0, str(Path(__file__).resolve().parent))
from bench_fpca import compare_fpca  # noqa: E402
from timing import median_seconds  # noqa: E402

from fpca.datasets.bandai import load_bandai  # noqa: E402
from fpca.motion import MotionSet  # noqa: E402
from fpca.motion_kernels import MotionKernels  # noqa: E402
from fpca.preprocess import align_by_class, length_normalise  # noqa: E402


def _build(ms: MotionSet, dtw: bool) -> MotionKernels:
    prepared = length_normalise(ms, 75)
    if dtw:
        prepared = align_by_class(prepared, window=0.1)
    return MotionKernels(n_harmonics=10, n_basis=30).fit(prepared)


def main(argv: list[str] | None = None) -> int:
    p = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    p.add_argument("--repeats", type=int, default=5)
    p.add_argument("--data", default=None)
    args = p.parse_args(argv)
    with threadpool_limits(1, user_api="blas"):
        read_s = median_seconds(lambda: load_bandai(args.data, "raise-up-right-hand"), max(1, args.repeats // 2))
        ms = load_bandai(args.data, "raise-up-right-hand")
        plain_s = median_seconds(lambda: _build(ms, dtw=False), args.repeats)
        dtw_s = median_seconds(lambda: _build(ms, dtw=True), max(1, args.repeats // 2))
        kernels = _build(ms, dtw=False)
        data = length_normalise(ms, kernels.n_frames_).as_array()
        projected = (data - kernels.postures_.mean_posture_) @ kernels.postures_.postures_.T  # (n, T, K)
        rows = [compare_fpca(kernels.grid_, projected[:, :, k].T, kernels.basis_.n_basis, kernels.lams_[k],
                             kernels.n_harmonics, repeats=args.repeats, domain=(0.0, 1.0), blas_threads=None)
                for k in range(projected.shape[2])]
    print(f"Bandai raise-up-right-hand: {len(ms)} trials x {kernels.n_frames_} frames x {ms.n_dof} DOF, "
          f"{len(ms.classes)} styles, {kernels.n_harmonics} harmonics, {kernels.basis_.n_basis} B-splines")
    print(f"{'step':44s} {'median':>10s}")
    print(f"{'read 371 BVH files (for scale)':44s} {read_s * 1e3:8.1f} ms")
    print(f"{'build kernels, no DTW':44s} {plain_s * 1e3:8.1f} ms   target < 1000 ms: "
          f"{'met' if plain_s < 1.0 else 'NOT met'}")
    print(f"{'build kernels, with DTW (per style)':44s} {dtw_s * 1e3:8.1f} ms   ({dtw_s / plain_s:.1f}x no-DTW)")
    print()
    print(f"{'FPCA on posture curves':24s} {'ours warm':>10s} {'ours cold':>10s} {'scikit-fda':>11s} "
          f"{'ratio warm':>11s} {'ratio cold':>11s} {'max EVR diff':>13s}")
    for k, r in enumerate(rows):
        print(f"{f'posture {k + 1} ({projected.shape[0]} curves)':24s} {r['ours_warm_ms']:8.2f}ms "
              f"{r['ours_cold_ms']:8.2f}ms {r['skfda_ms']:9.1f}ms {r['speedup_warm']:10.0f}x "
              f"{r['speedup_cold']:10.0f}x {r['max_ratio_diff']:13.1e}")
    worst = min(r["speedup_cold"] for r in rows)
    print(f"\nworst ratio scikit-fda / ours (cold, basis built each call): {worst:.0f}x; target >= 50x: "
          f"{'met' if worst >= 50 else 'NOT met'}")
    return 0


if __name__ == "__main__":
    sys.exit(main())
