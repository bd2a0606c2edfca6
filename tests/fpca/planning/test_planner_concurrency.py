"""One read-only Planner per class serving many threads at once, as the service runs it: every plan (and every
refusal) is bit-identical to the same request planned alone on a fresh Planner. Real raises; equality-only,
score-bound, joint-limit and velocity-limit requests, and infeasible ones of five kinds."""

from __future__ import annotations

import threading
from collections import Counter
from collections.abc import Callable
from pathlib import Path
from typing import Any

import numpy as np
import pytest

from fpca.datasets.bandai import load_bandai
from fpca.functional import BSplineBasis, Smoother, smoother_for
from fpca.motion import MotionSet
from fpca.motion_kernels import ClassKernels, MotionKernels
from fpca.planning.constraints import PlanError, PlanRequest, position, velocity
from fpca.planning.planner import Planner
from fpca.preprocess import length_normalise
from fpca.preprocess.normalise import resample

CLASSES = ("normal", "elderly")
N_THREADS = 8
FRAME_RATE = 30.0
PERTURBATION = 0.003  # rad, seeded noise on the real poses
# (kind, count): 176 feasible requests; 24 the planner must refuse: a via pose outside the joint limits, two
# poses at one frame, positions at every other frame (more than 116 weights can meet), an elbow outside the
# class's score region, velocity limits at 5% of the trial's peak speed.
MIX = (("equality", 40), ("score_bounds", 40), ("joint_limits", 40), ("velocity_limits", 40), ("all", 16),
       ("outside_limits", 6), ("contradiction", 6), ("too_many", 6), ("outside_box", 4), ("too_slow", 2))

Outcome = tuple[object, ...]
Models = dict[str, tuple[MotionKernels, ClassKernels, MotionSet]]


@pytest.fixture(scope="module")
def models(data_root: Path) -> Models:
    """Per class, as the evaluation builds them: all postures, 29 harmonics, 30 B-splines, median length."""
    ms = load_bandai(data_root, "raise-up-right-hand", styles=list(CLASSES))
    out = {}
    for label in CLASSES:
        trials = ms.of_class(label)
        n = int(np.median([t.n_frames for t in trials]))
        mk = MotionKernels(n_postures=trials.n_dof, n_harmonics=29, n_basis=30, n_frames=n).fit(
            length_normalise(trials, n))
        out[label] = (mk, mk.classes_[label], trials)
    return out


def _requests(models: Models) -> list[tuple[str, str, PlanRequest]]:
    """(class, kind, request): the thesis task (start / via / end poses of a real trial resampled to 60, 75 or
    90 frames, perturbed; zero start and end velocity) under every kind of limit, in a seeded order."""
    rng = np.random.default_rng(0)
    kinds = [kind for kind, count in MIX for _ in range(count)]
    ranges = {}
    for label, (_, _, trials) in models.items():
        x = np.concatenate([t.data for t in trials])
        lo, hi = x.min(axis=0), x.max(axis=0)
        ranges[label] = (lo + 0.1 * (hi - lo), hi - 0.1 * (hi - lo))  # the recorded range shrunk by 10% a side
    out = []
    for i, k in enumerate(rng.permutation(len(kinds))):
        label, kind = CLASSES[i % 2], kinds[k]
        trials = models[label][2]
        n = 60 if kind == "too_slow" else int(rng.choice([60, 75, 90]))  # the slack diagnosis grows with n
        x = resample(trials[int(rng.integers(len(trials)))].data, n)
        f = (0, round(0.3 * (n - 1)), n - 1)
        p = x[list(f)] + rng.normal(0.0, PERTURBATION, (3, x.shape[1]))
        zero = np.zeros(x.shape[1])
        cons = [position(p[0], f[0], "start"), position(p[1], f[1], "via"), position(p[2], f[2], "end"),
                velocity(zero, f[0], "start velocity"), velocity(zero, f[2], "end velocity")]
        limits = np.column_stack([np.minimum(ranges[label][0], p.min(axis=0) - 1e-3),
                                  np.maximum(ranges[label][1], p.max(axis=0) + 1e-3)])
        peak = np.abs(np.gradient(x, 1.0 / FRAME_RATE, axis=0)).max(axis=0)  # rad/s of the resampled trial
        objective = ("velocity", "map", "mix")[int(rng.integers(3))]
        kw: dict[str, object] = {"frame_rate": FRAME_RATE, "objective": objective, "weights": (1.0, 0.5),
                                 "score_bounds": kind in ("score_bounds", "all", "outside_box")}
        if kind in ("joint_limits", "all", "outside_limits"):
            kw["joint_limits"] = limits
        if kind in ("velocity_limits", "all"):
            kw["velocity_limits"] = 0.8 * peak
        if kind == "too_slow":
            kw["velocity_limits"] = 0.05 * peak
        if kind == "outside_limits":
            cons[1] = position(np.where(np.arange(len(zero)) == 2, limits[2, 1] + 0.3, p[1]), f[1], "via")
        if kind == "contradiction":
            cons.append(position(p[1] + 0.05, f[1], "via again"))
        if kind == "too_many":
            cons += [position(x[j], j, f"p{j}") for j in range(1, n - 1, 2) if j != f[1]]
        if kind == "outside_box":
            cons[1] = position(p[1] + np.array([0.0, 0.0, 0.0, 1.2]), f[1], "via")  # an elbow never reached there
        out.append((label, kind, PlanRequest(n, tuple(cons), **kw)))  # type: ignore[arg-type]
    return out


def _outcome(planner: Planner, request: PlanRequest) -> Outcome:
    """Everything a plan reports except its wall time; for a refusal its message and constraint."""
    try:
        r = planner.plan(request)
    except PlanError as exc:
        return ("refused", str(exc), exc.constraint)
    return ("planned", r.method, r.status, r.iterations, r.limit_frames, r.objective, r.objective_value, r.trajectory,
            r.velocities, r.weights, r.residual_achieved)


def _assert_identical(got: Outcome, expected: Outcome, where: str) -> None:
    assert len(got) == len(expected) and got[0] == expected[0], f"{where}: {got[:3]} vs {expected[:3]}"
    for a, b in zip(got[1:], expected[1:], strict=True):
        if isinstance(b, np.ndarray):
            assert isinstance(a, np.ndarray) and np.array_equal(a, b), \
                f"{where}: max difference {np.max(np.abs(np.asarray(a) - b)):.3g}"
        else:
            assert a == b, f"{where}: {a!r} vs {b!r}"


def _run_concurrently(work: Callable[[int], None], n_threads: int = N_THREADS) -> None:
    """``work(thread index)`` on ``n_threads`` threads released together; re-raises the first failure."""
    barrier = threading.Barrier(n_threads)
    failures: list[BaseException] = []

    def run(t: int) -> None:
        try:
            barrier.wait()
            work(t)
        except BaseException as exc:  # noqa: BLE001 - handed to the main thread
            failures.append(exc)

    threads = [threading.Thread(target=run, args=(t,)) for t in range(n_threads)]
    for th in threads:
        th.start()
    for th in threads:
        th.join()
    if failures:
        raise failures[0]


def test_concurrent_plans_on_one_planner_equal_serial_plans_bit_for_bit(models: Models) -> None:
    requests = _requests(models)
    fresh = {label: Planner(models[label][1]) for label in CLASSES}
    serial = [_outcome(fresh[label], request) for label, _, request in requests]
    kinds = Counter((kind, o[0] if o[0] == "refused" else o[1]) for (_, kind, _), o in zip(requests, serial,
                                                                                              strict=True))
    # the mix exercises every path: closed form, active set (PIQP is the refusals' path) and each refusal
    assert kinds[("equality", "closed-form")] == 40 and kinds[("score_bounds", "active-set")] >= 30
    assert kinds[("joint_limits", "active-set")] >= 30 and kinds[("velocity_limits", "active-set")] >= 30
    assert kinds[("all", "active-set")] >= 12
    for kind, count in MIX[5:]:
        assert kinds[(kind, "refused")] == count, kind

    _assert_threads_match_serial(models, requests, serial, seed=100)


def test_concurrent_piqp_fallback_equals_serial(models: Models, monkeypatch: pytest.MonkeyPatch) -> None:
    """With the active-set method switched off every limited request takes PIQP: each solve on a solver of its
    own, so no thread sees another's solver or a solver warm from an earlier request."""
    monkeypatch.setattr("fpca.planning.planner.dual_active_set", lambda *args, **kwargs: None)
    requests = [r for r in _requests(models) if r[1] in ("score_bounds", "joint_limits", "velocity_limits")][::4]
    fresh = {label: Planner(models[label][1]) for label in CLASSES}
    serial = [_outcome(fresh[label], request) for label, _, request in requests]
    assert Counter(o[1] for o in serial)["piqp"] >= 0.9 * len(requests)
    _assert_threads_match_serial(models, requests, serial, seed=200)


def _assert_threads_match_serial(models: Models, requests: list[Any], serial: list[Outcome], seed: int) -> None:
    """N_THREADS threads, each running every request in its own order on one shared planner per class, get
    exactly the serial outcomes."""
    shared = {label: Planner(models[label][1]) for label in CLASSES}
    seen: list[list[Outcome | None]] = [[None] * len(requests) for _ in range(N_THREADS)]

    def plan_all(t: int) -> None:
        for i in np.random.default_rng(seed + t).permutation(len(requests)):  # a different order per thread
            label, _, request = requests[i]
            seen[t][i] = _outcome(shared[label], request)

    _run_concurrently(plan_all)
    for t in range(N_THREADS):
        for i, (label, kind, _) in enumerate(requests):
            got = seen[t][i]
            assert got is not None
            _assert_identical(got, serial[i], f"thread {t}, request {i} ({label}, {kind})")


def test_concurrent_smoothing_and_transform_equal_serial(models: Models) -> None:
    """Classification and transform smooth on shared Smoothers: concurrent first uses build one of each, and
    every coefficient and score is the serial one."""
    mk, _, trials = models["elderly"]
    curves = length_normalise(trials, 61).as_array()[:, :, 3].T  # real elbow curves, (61 samples, 36 trials)
    basis = BSplineBasis(n_basis=23, domain=(0.0, 1.0))  # a basis and times no other test uses: a cold cache
    t = np.linspace(0.0, 1.0, 61)
    lams = [None, *np.geomspace(1e-8, 1e-2, 11).tolist()]
    expected = [Smoother(basis, t).smooth(curves, lam).coefs for lam in lams]
    scores = mk.transform(trials, "elderly")
    smoothed: list[list[tuple[Smoother, int, np.ndarray]]] = [[] for _ in range(N_THREADS)]
    transformed: list[np.ndarray | None] = [None] * N_THREADS

    def smooth_all(i: int) -> None:
        for j in np.random.default_rng(i).permutation(len(lams)):
            smoother = smoother_for(basis, t)
            smoothed[i].append((smoother, int(j), smoother.smooth(curves, lams[j]).coefs))
        transformed[i] = mk.transform(trials, "elderly")

    _run_concurrently(smooth_all)
    assert len({id(s) for row in smoothed for s, _, _ in row}) == 1
    for row, scored in zip(smoothed, transformed, strict=True):
        assert len(row) == len(lams) and all(np.array_equal(coefs, expected[j]) for _, j, coefs in row)
        assert scored is not None and np.array_equal(scored, scores)
