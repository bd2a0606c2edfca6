"""Benchmark: plan latency of the optimal humanlike planner, next to the ProMP peer, on the Bandai raises.

Run ``PYTHONPATH=. python bench/bench_planner.py [--requests N] [--n-frames 60 75 90] [--n-harmonics 29]
[--profile]`` from the tree's root (a script's own folder comes first on sys.path: without PYTHONPATH the venv's
installed ``fpca`` is timed, which may be another tree's). Kernels of the
"normal" raise-up-right-hand style (``--n-harmonics``, default 29; 30 B-splines, 75 frames); one Planner,
warm (one untimed request per number of frames first), then ``--requests`` requests drawn at random
(trial x n_frames) and timed one by one around ``Planner.plan``. Each request is the thesis task: positions
at the start, at a via frame (``round(0.3 * (n - 1))``) and at the end, velocities at the same three frames,
30 fps. Cases:

1. equality-only (no score bounds, no limits): real trials' poses, zero velocities: the closed form;
2a. score bounds on, the same real-trial requests (the closed form leaves the score box for most);
2b. score bounds on, poses and velocities read off trajectories sampled uniformly inside the score box
    (feasible by construction);
3. joint limits on every frame: the class's recorded range shrunk by 10% of its span at each side,
   widened per request just enough (1e-3 rad) to contain that request's own constrained poses.

Through the warp (objective ``warp``: amplitude-phase kernels of the same trials, landmark-registered, and the
class's most likely warp through the via frame; :class:`fpca.planning.warp_planner.WarpPlanner`):

1w. case 1's requests through the warp (one via fraction: one warp per n_frames);
3w. case 3's requests through the warp;
1v / 1vw. case 1 with a via frame of its own per request (drawn in 0.25-0.6 of the movement), linear time (map) and
    through the warp: most requests then need their own constraint rows and gain, and through the warp also
    their own grid (the matrices of every frame at its warped time).

The peer (movement_primitives' ProMP, imitated from the same trials) is conditioned on the same three
poses of each request and asked for its mean trajectory on the same n_frames; it meets no velocities,
bounds or limits. Targets on this machine: median <= 0.3 ms with score bounds, <= 1 ms with joint limits,
<= 0.5 ms through the warp.
``--profile`` adds where the time goes inside ``Planner.plan`` (inclusive time of its stages per plan).
One BLAS thread throughout.
"""

from __future__ import annotations

import argparse
import sys
import time
from collections import Counter
from collections.abc import Callable, Sequence
from dataclasses import dataclass, replace
from typing import Any

import numpy as np
from numpy.typing import NDArray
from threadpoolctl import threadpool_limits

from fpca.datasets.bandai import load_bandai
from fpca.kernel_build import BuildConfig, class_phase_kernels
from fpca.motion_kernels import ClassKernels, MotionKernels
from fpca.planning.constraints import PlanError, PlanRequest, PlanResult, position, velocity
from fpca.planning.planner import Planner
from fpca.planning.promp_peer import ProMPPeer, promp_available
from fpca.planning.warp_planner import WarpPlanner
from fpca.preprocess import length_normalise
from fpca.preprocess.normalise import resample

FloatArray = NDArray[np.float64]
AnyPlanner = Planner | WarpPlanner
LABEL = "normal"
FRAME_RATE = 30.0
VIA_FRACTION = 0.3
LIMIT_SHRINK = 0.1  # of the recorded span, at each side
LIMIT_MARGIN = 1e-3  # rad kept between a constrained pose and its widened limit
TARGETS_MS = {"2a": 0.3, "2b": 0.3, "3": 1.0, "1w": 0.5}
VIA_RANGE = (0.25, 0.6)  # via fractions of cases 1v / 1vw
STAGES = ("frames", "grid", "_checked_limits", "_structure", "_build_layout", "hessian", "_factor",
          "_closed_form", "_gain", "_active_set_of", "_bounds", "_solve_qp", "_piqp", "_polish", "_violated_frames",
          "_result")


@dataclass(frozen=True)
class Task:
    """One request's task: poses (3, n_dof) rad and velocities (3, n_dof) rad/s at start / via / end."""

    n_frames: int
    poses: FloatArray
    velocities: FloatArray
    via_fraction: float = VIA_FRACTION

    @property
    def frames(self) -> tuple[int, int, int]:
        return 0, round(self.via_fraction * (self.n_frames - 1)), self.n_frames - 1

    @property
    def times(self) -> list[float]:
        return [f / (self.n_frames - 1) for f in self.frames]


@dataclass(frozen=True)
class Case:
    key: str
    title: str
    requests: tuple[PlanRequest, ...]
    tasks: tuple[Task, ...]


@dataclass(frozen=True)
class Timing:
    """Per-request wall times (s) and the planner's results, in request order."""

    seconds: FloatArray
    results: tuple[PlanResult, ...] = ()

    @property
    def median_ms(self) -> float:
        return float(np.median(self.seconds) * 1e3)

    @property
    def p99_ms(self) -> float:
        return float(np.percentile(self.seconds, 99) * 1e3)


# ---------------------------------------------------------------------------------------- requests
def request(task: Task, score_bounds: bool = False, joint_limits: FloatArray | None = None,
            objective: str = "velocity") -> PlanRequest:
    cons = [position(p, f, name) for p, f, name in zip(task.poses, task.frames, ("start", "via", "end"), strict=True)]
    cons += [velocity(v, f) for v, f in zip(task.velocities, task.frames, strict=True)]
    return PlanRequest(task.n_frames, constraints=tuple(cons), frame_rate=FRAME_RATE, objective=objective,
                       score_bounds=score_bounds, joint_limits=joint_limits)


def real_tasks(trials: Sequence[FloatArray], draws: Sequence[tuple[int, int]],
               via_fractions: Sequence[float] | None = None) -> list[Task]:
    """Poses of real trials (resampled to each draw's n_frames), zero velocities; draws = (trial, n_frames)."""
    tasks = []
    for k, (i, n) in enumerate(draws):
        x = resample(trials[i], n)
        via = VIA_FRACTION if via_fractions is None else via_fractions[k]
        task = Task(n, np.zeros((3, x.shape[1])), np.zeros((3, x.shape[1])), via)
        tasks.append(Task(n, x[list(task.frames)], task.velocities, via))
    return tasks


def sampled_tasks(mk: MotionKernels, ck: ClassKernels, n_frames: Sequence[int], rng: np.random.Generator) -> list[Task]:
    """Poses and velocities of trajectories whose scores are drawn uniformly inside the class's score box."""
    scores = mk.sample_scores(LABEL, len(n_frames), rng)
    tasks = []
    for s, n in zip(scores, n_frames, strict=True):
        probe = Task(n, np.zeros(0), np.zeros(0))
        tau = np.array(probe.times)
        duration = (n - 1) / FRAME_RATE
        tasks.append(Task(n, ck.trajectories(s, tau), ck.trajectories(s, tau, deriv=1) / duration))
    return tasks


def shrunk_limits(trials: Sequence[FloatArray]) -> FloatArray:
    """The class's recorded joint range shrunk by LIMIT_SHRINK of its span at each side, (n_dof, 2) rad."""
    frames = np.concatenate(trials)
    lo, hi = frames.min(axis=0), frames.max(axis=0)
    span = hi - lo
    return np.stack([lo + LIMIT_SHRINK * span, hi - LIMIT_SHRINK * span], axis=1)


def limits_containing(limits: FloatArray, task: Task) -> FloatArray:
    out = limits.copy()
    out[:, 0] = np.minimum(out[:, 0], task.poses.min(axis=0) - LIMIT_MARGIN)
    out[:, 1] = np.maximum(out[:, 1], task.poses.max(axis=0) + LIMIT_MARGIN)
    return out


def build_cases(mk: MotionKernels, ck: ClassKernels, trials: Sequence[FloatArray], n_requests: int,
                n_frames: Sequence[int], rng: np.random.Generator) -> list[Case]:
    draws = [(int(rng.integers(len(trials))), int(rng.choice(n_frames))) for _ in range(n_requests)]
    real = real_tasks(trials, draws)
    sampled = sampled_tasks(mk, ck, [n for _, n in draws], rng)
    varied = real_tasks(trials, draws, rng.uniform(*VIA_RANGE, size=len(draws)).tolist())
    limits = shrunk_limits(trials)
    return [
        Case("1", "equality only (closed form)", tuple(request(t) for t in real), tuple(real)),
        Case("2a", "score bounds, real-trial constraints", tuple(request(t, True) for t in real), tuple(real)),
        Case("2b", "score bounds, sampled-in-box constraints", tuple(request(t, True) for t in sampled),
             tuple(sampled)),
        Case("3", "joint limits on all frames", tuple(request(t, False, limits_containing(limits, t)) for t in real),
             tuple(real)),
        Case("1v", "equality only, a via frame per request", tuple(request(t, objective="map") for t in varied),
             tuple(varied)),
    ]


def warp_cases(cases: Sequence[Case]) -> list[Case]:
    """Cases 1, 3 and 1v through the warp (the same tasks, objective ``warp``)."""
    by_key = {c.key: c for c in cases}
    out = []
    for key, new, title in (("1", "1w", "equality only, through the warp"),
                            ("3", "3w", "joint limits on all frames, through the warp"),
                            ("1v", "1vw", "a via frame per request, through the warp")):
        case = by_key[key]
        out.append(Case(new, title, tuple(replace(r, objective="warp") for r in case.requests), case.tasks))
    return out


# ---------------------------------------------------------------------------------------- timing
def feasible_only(planner: AnyPlanner, case: Case) -> Case:
    """The case without the requests the kernels cannot meet (e.g. real constraints outside a small score box);
    how many were dropped goes into the title."""
    keep = []
    for i, req in enumerate(case.requests):
        try:
            planner.plan(req)
        except PlanError:
            continue
        keep.append(i)
    dropped = len(case.requests) - len(keep)
    title = case.title + (f" ({dropped} infeasible dropped)" if dropped else "")
    return Case(case.key, title, tuple(case.requests[i] for i in keep), tuple(case.tasks[i] for i in keep))


def warm_up(planner: AnyPlanner, case: Case) -> None:
    """One untimed request per number of frames: grids, gains and solvers of each structure are built."""
    seen: set[int] = set()
    for req in case.requests:
        if req.n_frames not in seen:
            seen.add(req.n_frames)
            planner.plan(req)


def time_both(planner: AnyPlanner, peer: ProMPPeer | None, case: Case) -> tuple[Timing, Timing | None]:
    """Per-request wall times of our plan and the peer's, interleaved so both see the same machine load."""
    ours, theirs, results = [], [], []
    for req, task in zip(case.requests, case.tasks, strict=True):
        start = time.perf_counter()
        results.append(planner.plan(req))
        ours.append(time.perf_counter() - start)
        if peer is not None:
            start = time.perf_counter()
            peer.plan(task.times, task.poses, task.n_frames)
            theirs.append(time.perf_counter() - start)
    return Timing(np.array(ours), tuple(results)), (Timing(np.array(theirs)) if peer is not None else None)


def cold_ms(make: Callable[[], AnyPlanner], case: Case, make_peer: Callable[[], ProMPPeer] | None = None
            ) -> tuple[float, float | None]:
    """Median over the distinct n_frames of the first request on a fresh Planner (grid, gain, solver setup), and
    of the first conditioning on a fresh peer (its imitation not timed, as the Planner's construction is not),
    interleaved."""
    planner = make()
    peer = None if make_peer is None else make_peer()
    firsts: dict[int, tuple[PlanRequest, Task]] = {}
    for req, task in zip(case.requests, case.tasks, strict=True):
        firsts.setdefault(req.n_frames, (req, task))
    ours, theirs = [], []
    for req, task in firsts.values():
        start = time.perf_counter()
        planner.plan(req)
        ours.append(time.perf_counter() - start)
        if peer is not None:
            start = time.perf_counter()
            peer.plan(task.times, task.poses, task.n_frames)
            theirs.append(time.perf_counter() - start)
    return float(np.median(ours) * 1e3), (float(np.median(theirs) * 1e3) if theirs else None)


def qp_rounds(planner: Planner, case: Case) -> Counter[int]:
    """PIQP solves per plan (joint-limit rounds), counted in an untimed pass by wrapping ``Planner._piqp``."""
    calls = [0]
    inner = planner._piqp

    def counted(*args: Any, **kwargs: Any) -> Any:
        calls[0] += 1
        return inner(*args, **kwargs)

    setattr(planner, "_piqp", counted)  # noqa: B010 - an instance attribute shadows the method
    rounds: Counter[int] = Counter()
    try:
        for req in case.requests:
            calls[0] = 0
            planner.plan(req)
            rounds[calls[0]] += 1
    finally:
        delattr(planner, "_piqp")
    return rounds


def stage_profile(planner: Planner, case: Case) -> dict[str, tuple[float, float]]:
    """Inclusive wall time of each stage of ``Planner.plan``: name -> (ms per plan, calls per plan)."""
    totals = dict.fromkeys(STAGES, 0.0)
    counts = dict.fromkeys(STAGES, 0)

    def timed(name: str, inner: Callable[..., Any]) -> Callable[..., Any]:
        def call(*args: Any, **kwargs: Any) -> Any:
            start = time.perf_counter()
            try:
                return inner(*args, **kwargs)
            finally:
                totals[name] += time.perf_counter() - start
                counts[name] += 1
        return call

    for name in STAGES:
        setattr(planner, name, timed(name, getattr(planner, name)))
    start = time.perf_counter()
    try:
        for req in case.requests:
            planner.plan(req)
    finally:
        for name in STAGES:
            delattr(planner, name)
    n = len(case.requests)
    out = {name: (totals[name] / n * 1e3, counts[name] / n) for name in STAGES}
    out["plan (whole, instrumented)"] = ((time.perf_counter() - start) / n * 1e3, 1.0)
    return out


# ---------------------------------------------------------------------------------------- report
def describe_methods(timing: Timing) -> str:
    methods = Counter(r.method for r in timing.results)
    return ", ".join(f"{m} {c}" for m, c in sorted(methods.items()))


def limit_frames_summary(timing: Timing) -> str:
    counts = [len(r.limit_frames) for r in timing.results if r.limit_frames]
    if not counts:
        return "-"
    return f"{int(np.median(counts))} ({min(counts)}-{max(counts)})"


def _ratio(theirs: float | None, ours: float) -> str:
    return f"{theirs / ours:6.2f}x" if theirs is not None else f"{'n/a':>7s}"


def print_table(rows: list[tuple[Case, Timing, Timing | None, tuple[float, float | None]]]) -> None:
    """One line a case: our median / p99 / cold (first request per n_frames on fresh planners), the peer's, and
    the ratios ProMP / ours of each (>= 1: ours is at least as fast)."""
    print(f"{'case':46s} {'methods':26s} {'limit frames':>13s} {'ours med':>9s} {'ours p99':>9s} {'cold':>8s} "
          f"{'ProMP med':>10s} {'ProMP p99':>10s} {'ProMP cold':>10s} {'ratio med':>9s} {'p99':>7s} {'cold':>7s} "
          f"{'target':>14s}")
    for case, ours, peer, (cold, peer_cold) in rows:
        peer_med = f"{peer.median_ms:8.3f}ms" if peer else f"{'n/a':>10s}"
        peer_p99 = f"{peer.p99_ms:8.3f}ms" if peer else f"{'n/a':>10s}"
        peer_c = f"{peer_cold:8.3f}ms" if peer_cold is not None else f"{'n/a':>10s}"
        ratios = (f"{_ratio(peer.median_ms if peer else None, ours.median_ms):>9s} "
                  f"{_ratio(peer.p99_ms if peer else None, ours.p99_ms)} {_ratio(peer_cold, cold)}")
        target = TARGETS_MS.get(case.key)
        verdict = "" if target is None else f"<= {target:g} ms {'met' if ours.median_ms <= target else 'NOT met'}"
        print(f"{case.key + ' ' + case.title:46s} {describe_methods(ours):26s} {limit_frames_summary(ours):>13s} "
              f"{ours.median_ms:7.3f}ms {ours.p99_ms:7.3f}ms {cold:6.3f}ms {peer_med} {peer_p99} {peer_c} {ratios} "
              f"{verdict:>14s}")


def print_profile(case: Case, stages: dict[str, tuple[float, float]], timing: Timing) -> None:
    iterations = [r.iterations for r in timing.results if r.method == "piqp"]
    its = f"; PIQP iterations per plan median {np.median(iterations):g}" if iterations else ""
    print(f"\n  {case.key} {case.title}{its}; mean over all {len(case.requests)} plans")
    for name, (ms, calls) in stages.items():
        if calls:
            print(f"    {name:30s} {ms:8.3f} ms/plan  ({calls:.2f} calls/plan)")


def main(argv: list[str] | None = None) -> int:
    p = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    p.add_argument("--requests", type=int, default=1000)
    p.add_argument("--n-frames", type=int, nargs="+", default=[60, 75, 90])
    p.add_argument("--seed", type=int, default=0)
    p.add_argument("--n-harmonics", type=int, default=29, help="harmonics per posture (weights = 4 x this)")
    p.add_argument("--data", default=None)
    p.add_argument("--profile", action="store_true", help="break Planner.plan down into its stages")
    args = p.parse_args(argv)
    rng = np.random.default_rng(args.seed)
    with threadpool_limits(1, user_api="blas"):
        ms = load_bandai(args.data, "raise-up-right-hand", styles=[LABEL])
        mk = MotionKernels(n_harmonics=args.n_harmonics, n_basis=30, n_frames=75).fit(length_normalise(ms, 75))
        ck = mk.classes_[LABEL]
        trials = [t.data for t in ms.trials]
        start = time.perf_counter()
        planner = Planner(ck)
        setup_ms = (time.perf_counter() - start) * 1e3
        phase = class_phase_kernels(ms, LABEL, BuildConfig(n_harmonics=args.n_harmonics, n_basis=30), 75)
        warp = WarpPlanner(phase.amplitude, phase.phase)
        make_peer = (lambda: ProMPPeer(trials, n_weights_per_dim=12, n_steps=75)) if promp_available() else None
        peer = None if make_peer is None else make_peer()
        cases = [feasible_only(planner, c) for c in build_cases(mk, ck, trials, args.requests, args.n_frames, rng)]
        warped = [feasible_only(warp, c) for c in warp_cases(cases)]
        rows, timings = [], {}
        runs: list[tuple[Any, Planner | WarpPlanner, Callable[[], Planner | WarpPlanner]]]
        runs = [*((c, planner, lambda: Planner(ck)) for c in cases),
                *((c, warp, lambda: WarpPlanner(phase.amplitude, phase.phase)) for c in warped)]
        for case, used, make in runs:
            warm_up(used, case)
            if peer is not None:
                peer.plan(case.tasks[0].times, case.tasks[0].poses, case.tasks[0].n_frames)  # warm-up
            ours, theirs = time_both(used, peer, case)
            rows.append((case, ours, theirs, cold_ms(make, case, make_peer)))
            timings[case.key] = ours
        rounds = qp_rounds(planner, cases[3])
        stages = {case.key: stage_profile(planner, case) for case in cases} if args.profile else {}
    print(f"Bandai raise-up-right-hand, style {LABEL!r}: {len(ms)} trials, {ck.n_postures} postures x "
          f"{ck.n_harmonics} harmonics = {ck.n_postures * ck.n_harmonics} weights, {ck.basis.n_basis} B-splines; "
          f"Planner() {setup_ms:.1f} ms")
    print(f"{args.requests} requests per case, drawn at random from {len(trials)} trials x n_frames "
          f"{sorted(args.n_frames)} (via frame round({VIA_FRACTION} (n-1))), {FRAME_RATE:g} fps; one BLAS thread; "
          f"'cold' = first request per n_frames on a fresh Planner (median over n_frames)")
    peer_note = "12 RBF weights per DOF; 3 position conditionings + mean_trajectory" if peer else "not installed"
    print(f"ProMP (movement_primitives): {peer_note}")
    print()
    print_table(rows)
    print(f"\ncase 3: PIQP solves (limit rounds) per plan: "
          f"{', '.join(f'{k} solves: {v}' for k, v in sorted(rounds.items()))}; limit frames = frames carrying "
          f"joint-limit rows in the final round (median (min-max) over plans that took PIQP)")
    infeasible = {k: sum(r.status != "solved" for r in t.results) for k, t in timings.items()}
    print(f"status other than 'solved': {infeasible}")
    if stages:
        print("\nWhere the time goes inside Planner.plan (inclusive wall time per plan; nested stages overlap: "
              "_solve_qp (the PIQP fallback) contains _piqp, _polish and _violated_frames; "
              "the active-set solve is the rest):")
        for case in cases:
            print_profile(case, stages[case.key], timings[case.key])
    return 0


if __name__ == "__main__":
    sys.exit(main())
