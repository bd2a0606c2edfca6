"""Held-out evaluation of the planner against baselines and the ProMP peer (thesis ch. 5 protocol).

For each test trial of a class: kernels learned on that class's training trials; constraints = its start
pose, its pose at the frame of maximal hand height (via point) and its end pose, zero velocity at all three,
on the trial's own number of frames and frame rate. Every method plans from those constraints alone; each
plan is compared with the real trial: SSE of the joint angles, hand-position RMS error through forward
kinematics of the trial's own skeleton, the largest residual of the task's constraints, the hand's
velocity-peak timing and path straightness.

With ``EvaluationConfig.samples = N`` the evaluation also scores plans as probabilistic forecasts: N sampled
plans (:mod:`fpca.planning.sampling`: the score prior conditioned on the task's constraints) and N samples of
ProMP conditioned on the task's poses, each by the energy score against the real motion (:func:`energy_score`),
beside the deterministic plans scored as point masses; and the samples' closest SSE, jerk and lateral hand
speed against the real motion's.
"""

from __future__ import annotations

from collections.abc import Callable, Sequence
from dataclasses import dataclass, field

import numpy as np
from numpy.typing import NDArray

from fpca.errors import InputError
from fpca.io.arm import ArmJoints, vertical_axis
from fpca.io.bvh import BvhMotion, forward_kinematics
from fpca.kernel_build import BuildConfig, class_phase_kernels, class_planning_kernels
from fpca.motion import MotionSet, Trial
from fpca.planning.baselines import baseline
from fpca.planning.constraints import Constraint, PlanRequest, position, velocity
from fpca.planning.metrics import (
    finite_velocity,
    hand_rmse,
    jerk_cost,
    path_straightness,
    sse,
    velocity_profile,
)
from fpca.planning.planner import Planner
from fpca.planning.promp_peer import ProMPPeer, promp_available
from fpca.planning.sampling import PlanSampler
from fpca.planning.warp_planner import WarpPlanner
from fpca.registration.landmarks import hand_positions, via_frame
from fpca.registration.register import landmark_times

FloatArray = NDArray[np.float64]
PLANNER_METHODS = {"optimal": "velocity", "map": "map", "mix": "mix"}  # mix: velocity shape + prior, 1:1
BASELINE_METHODS = ("quintic", "cubic", "linear")
TIMING_LANDMARKS = ("rise", "fall")
METHODS = ("optimal", "map", "mix", "warp", "warp_timed", "quintic", "cubic", "linear", "mean", "promp")


@dataclass(frozen=True)
class EvaluationConfig:
    """How kernels, planner and peer are set up for the evaluation.

    ``n_harmonics`` is high because meeting start/via/end constraints needs local freedom (the thesis:
    10-14 may be needed to generate); it is capped by each class's training trial count. The score region
    is off by default: the box of a few dozen training trials' scores rarely contains what a held-out
    trial's constraints need (``score_bounds=True`` turns it on; infeasible plans are then reported).
    """

    n_harmonics: int = 29
    n_basis: int = 30
    n_frames: int | None = None
    score_bounds: bool = False
    shrinkage: float = 0.1
    local_variance: float = 0.1
    promp_weights: int = 12
    peers: bool = True
    warp: bool = True  # also plan with amplitude-phase kernels (objective "warp") where landmarks exist
    landmarks: tuple[str, ...] = BuildConfig.landmarks
    knots: tuple[str, ...] | None = BuildConfig.knots
    samples: int = 0  # N sampled plans (and N ProMP samples) per test trial, scored as forecasts; 0: none
    sample_seed: int = 0  # the draws of test trial i use the seed SeedSequence([sample_seed, i])


@dataclass(frozen=True)
class ReachTask:
    """The thesis task of a trial: positions at start / via / end frames, zero velocity at all three."""

    frames: tuple[int, int, int]
    poses: FloatArray  # (3, n_dof)
    constraints: tuple[Constraint, ...]


@dataclass(frozen=True, eq=False)
class TrialEvaluation:
    name: str
    label: str
    n_frames: int
    via_frame: int
    sse: dict[str, float]
    hand_rmse_cm: dict[str, float]
    max_residual: dict[str, float]
    peak_time: dict[str, float]  # hand-speed peak as a fraction of the movement ("real" included)
    straightness: dict[str, float]  # first-PC variance share of the hand path ("real" included)
    jerk: dict[str, float]  # integral of squared joint jerk, rad^2/s^5 ("real" included)
    failures: dict[str, str] = field(default_factory=dict)
    trajectories: dict[str, FloatArray] = field(default_factory=dict, repr=False)  # per method (n_frames, n_dof)
    sampling: dict[str, float] = field(default_factory=dict)  # forecast scores (see :func:`score_samples`)

    def to_dict(self) -> dict[str, object]:
        out: dict[str, object] = {
            "name": self.name, "class": self.label, "n_frames": self.n_frames, "via_frame": self.via_frame,
            "sse": self.sse, "hand_rmse_cm": self.hand_rmse_cm, "max_residual": self.max_residual,
            "peak_time_fraction": self.peak_time, "straightness": self.straightness, "jerk": self.jerk,
            "failures": self.failures}
        if self.sampling:
            out["sampling"] = self.sampling
        return out


@dataclass(frozen=True, eq=False)
class EvaluationReport:
    trials: tuple[TrialEvaluation, ...]
    methods: tuple[str, ...]
    config: EvaluationConfig

    def summary(self, label: str | None = None) -> dict[str, dict[str, float]]:
        """Per method: median/mean SSE, median hand error, median SSE relative to quintic, and more."""
        trials = [t for t in self.trials if label is None or t.label == label]
        q_median = _median([t.sse.get("quintic", np.nan) for t in trials])
        out: dict[str, dict[str, float]] = {}
        for m in (*self.methods, "real"):
            if m == "real":
                out[m] = {"median_peak_time": _median([t.peak_time.get(m, np.nan) for t in trials]),
                          "median_straightness": _median([t.straightness.get(m, np.nan) for t in trials]),
                          "median_jerk": _median([t.jerk.get(m, np.nan) for t in trials])}
                continue
            s = [t.sse[m] for t in trials if m in t.sse]
            out[m] = {"median_sse": _median(s), "mean_sse": float(np.mean(s)) if s else float("nan"),
                      "median_hand_rmse_cm": _median([t.hand_rmse_cm.get(m, np.nan) for t in trials]),
                      "sse_vs_quintic": _median(s) / q_median if q_median else float("nan"),
                      "max_residual": max((t.max_residual[m] for t in trials if m in t.max_residual), default=np.nan),
                      "median_peak_time": _median([t.peak_time.get(m, np.nan) for t in trials]),
                      "median_straightness": _median([t.straightness.get(m, np.nan) for t in trials]),
                      "median_jerk": _median([t.jerk.get(m, np.nan) for t in trials]),
                      "failed": float(sum(m in t.failures for t in trials))}
        return out

    def sampling_summary(self, label: str | None = None) -> dict[str, float]:
        """Over the trials (of ``label``): mean and median of each per-trial forecast score (see
        :func:`score_samples`), the ratios that compare them, and the largest residuals. Empty without samples."""
        trials = [t for t in self.trials if t.sampling and (label is None or t.label == label)]
        if not trials:
            return {}
        out: dict[str, float] = {"n_samples": float(self.config.samples), "n_trials": float(len(trials))}
        for key in sorted({k for t in trials for k in t.sampling}):
            values = [t.sampling.get(key, np.nan) for t in trials]
            if key.startswith("max_"):
                out[key] = float(np.nanmax(values))
                continue
            out[f"mean_{key}"] = float(np.nanmean(values))
            out[f"median_{key}"] = _median(values)
        q = _median([t.sse.get("quintic", np.nan) for t in trials])
        for method in ("map", "promp"):
            out[f"closest_sse_vs_quintic_{method}"] = out.get(f"median_closest_sse_{method}", np.nan) / q
        out["es_gain_vs_promp"] = 1.0 - out["mean_es_map_samples"] / out.get("mean_es_promp_samples", np.nan)
        for what in ("jerk", "lateral_speed"):
            real = out.get(f"median_{what}_real", np.nan)
            for method in ("map", "promp"):
                out[f"{what}_vs_real_{method}"] = out.get(f"median_{what}_{method}", np.nan) / real
        return out

    def sampling_table(self) -> str:
        """Plain-text table of the forecast scores per class (empty without samples)."""
        labels = sorted({t.label for t in self.trials if t.sampling})
        if not labels:
            return ""
        head = (f"{'class':12s} {'ES samples':>10s} {'ES promp':>9s} {'gain':>6s} {'ES map pt':>9s} "
                f"{'ES promp pt':>11s} {'closest/q':>9s} {'jerk/real':>9s} {'lat/real':>8s} {'max resid':>9s}")
        lines = [f"Sampled plans: {self.config.samples} per trial (energy score, rad, RMS over frames; mean over "
                 "trials; ratios: medians; closest/q: closest sample's SSE over quintic's)", head, "-" * len(head)]
        for label in [*labels, None]:
            s = self.sampling_summary(label)
            lines.append(f"{label or 'all':12s} {s['mean_es_map_samples']:10.4f} "
                         f"{s.get('mean_es_promp_samples', np.nan):9.4f} "
                         f"{s['es_gain_vs_promp']:6.1%} {s['mean_es_map_point']:9.4f} "
                         f"{s.get('mean_es_promp_point', np.nan):11.4f} {s['closest_sse_vs_quintic_map']:9.3f} "
                         f"{s['jerk_vs_real_map']:9.3f} {s.get('lateral_speed_vs_real_map', np.nan):8.3f} "
                         f"{s['max_sample_residual']:9.2e}")
        return "\n".join(lines)

    def to_dict(self) -> dict[str, object]:
        labels = sorted({t.label for t in self.trials})
        out: dict[str, object] = {"trials": [t.to_dict() for t in self.trials], "summary": self.summary(),
                                  "by_class": {c: self.summary(c) for c in labels}, "methods": list(self.methods)}
        if self.config.samples:
            out["sampling"] = {"all": self.sampling_summary(), **{c: self.sampling_summary(c) for c in labels}}
        return out

    def table(self, label: str | None = None) -> str:
        """Plain-text table of the summary."""
        s = self.summary(label)
        head = (f"{'method':10s} {'median SSE':>11s} {'vs quintic':>10s} {'mean SSE':>9s} {'hand RMSE':>10s} "
                f"{'max resid':>10s} {'peak t':>7s} {'straight':>8s} {'jerk':>9s}")
        lines = [head, "-" * len(head)]
        for m in self.methods:
            r = s[m]
            hand = f"{r['median_hand_rmse_cm']:8.2f}cm" if np.isfinite(r["median_hand_rmse_cm"]) else f"{'-':>10s}"
            straight = f"{r['median_straightness']:8.3f}" if np.isfinite(r["median_straightness"]) else f"{'-':>8s}"
            lines.append(f"{m:10s} {r['median_sse']:11.4f} {r['sse_vs_quintic']:10.3f} {r['mean_sse']:9.4f} "
                         f"{hand} {r['max_residual']:10.2e} {r['median_peak_time']:7.2f} {straight} "
                         f"{r['median_jerk']:9.3g}")
        real = s["real"]
        straight = f"{real['median_straightness']:8.3f}" if np.isfinite(real["median_straightness"]) else f"{'-':>8s}"
        blank = " " * 55
        lines.append(f"{'real':10s} {blank} {real['median_peak_time']:7.2f} {straight} {real['median_jerk']:9.3g}")
        return "\n".join(lines)


def _median(values: Sequence[float]) -> float:
    v = np.asarray([x for x in values if np.isfinite(x)], dtype=np.float64)
    return float(np.median(v)) if v.size else float("nan")


# ----------------------------------------------------------------------------------------------- task


def reach_task(trial: Trial) -> ReachTask:
    """Start, via (frame of maximal hand height; without a skeleton, the pose farthest from the start) and
    end poses of a trial, with zero velocity at all three."""
    x, n = trial.data, trial.n_frames
    via = via_frame(trial)
    frames = (0, via, n - 1)
    zero = np.zeros(trial.n_dof)
    cons = (position(x[0], 0, "start"), position(x[via], via, "via"), position(x[-1], n - 1, "end"),
            velocity(zero, 0, "start velocity"), velocity(zero, via, "via velocity"),
            velocity(zero, n - 1, "end velocity"))
    return ReachTask(frames, x[list(frames)], cons)


# ----------------------------------------------------------------------------------------------- methods


@dataclass
class _ClassModels:
    planner: Planner
    promp: ProMPPeer | None
    warp: WarpPlanner | None = None
    sampler: PlanSampler | None = None


def _class_models(train: MotionSet, label: str, config: EvaluationConfig) -> _ClassModels:
    trials = train.of_class(label)
    if len(trials) < 3:
        raise InputError(f"class {label!r} has {len(trials)} training trial(s); need at least 3", field="train")
    n_frames = config.n_frames or int(np.median([t.n_frames for t in trials]))
    kernels = class_planning_kernels(train, label, BuildConfig(config.n_harmonics, config.n_basis), n_frames)
    planner = Planner(kernels, shrinkage=config.shrinkage, local_variance=config.local_variance)
    promp = ProMPPeer([t.data for t in trials], config.promp_weights, n_frames) \
        if config.peers and promp_available() else None
    warp = None
    if config.warp:
        build = BuildConfig(config.n_harmonics, config.n_basis, config.landmarks, config.knots)
        phase = class_phase_kernels(train, label, build, n_frames)
        warp = WarpPlanner(phase.amplitude, phase.phase, shrinkage=config.shrinkage,
                           local_variance=config.local_variance)
    return _ClassModels(planner, promp, warp, PlanSampler(planner) if config.samples else None)


def _task_residual(traj: FloatArray, vel: FloatArray, task: ReachTask) -> float:
    frames = list(task.frames)
    return float(max(np.max(np.abs(traj[frames] - task.poses)), np.max(np.abs(vel[frames]))))


def _plans(trial: Trial, task: ReachTask, models: _ClassModels, config: EvaluationConfig
           ) -> tuple[dict[str, tuple[FloatArray, float]], dict[str, str]]:
    """Trajectory and max task residual per method (failures by message)."""
    n, rate = trial.n_frames, trial.frame_rate
    out: dict[str, tuple[FloatArray, float]] = {}
    failures: dict[str, str] = {}
    for key, objective in PLANNER_METHODS.items():
        request = PlanRequest(n, task.constraints, frame_rate=rate, objective=objective,
                              score_bounds=config.score_bounds)
        try:
            result = models.planner.plan(request)
        except InputError as exc:
            failures[key] = str(exc)
            continue
        out[key] = (result.trajectory, result.max_residual)
    if models.warp is not None:
        request = PlanRequest(n, task.constraints, frame_rate=rate, objective="warp",
                              score_bounds=config.score_bounds)
        # warp_timed: also told when the hand rises and falls (the trial's own landmark frames, measured like
        # its via frame): what a caller who knows the task's timing gets
        timed = {name: float(f) for name, f in zip(TIMING_LANDMARKS, landmark_times(trial, TIMING_LANDMARKS)
                                                   * (n - 1), strict=True)}
        for key, landmarks in (("warp", None), ("warp_timed", timed)):
            try:
                result = models.warp.plan(request, landmarks)
                out[key] = (result.trajectory, result.max_residual)
            except InputError as exc:
                failures[key] = str(exc)
    for name in BASELINE_METHODS:
        traj = baseline(name, list(task.frames), task.poses, n)
        vel = baseline(name, list(task.frames), task.poses, n, derivative=1, frame_rate=rate)
        out[name] = (traj, _task_residual(traj, vel, task))
    mean = models.planner.mean_trajectory(n)
    out["mean"] = (mean, _task_residual(mean, finite_velocity(mean, rate), task))
    if models.promp is not None:
        traj = models.promp.plan([f / (n - 1) for f in task.frames], task.poses, n)
        out["promp"] = (traj, _task_residual(traj, finite_velocity(traj, rate), task))
    return out, failures


def evaluate_trial(trial: Trial, models: _ClassModels, config: EvaluationConfig, index: int = 0) -> TrialEvaluation:
    """Every method's plan of the trial's task against the trial (``index``: the trial's place in the test set,
    which picks its sample seed)."""
    task = reach_task(trial)
    plans, failures = _plans(trial, task, models, config)
    real_hand = hand_positions(trial)
    sse_d, hand_d, res_d, peak_d, straight_d = {}, {}, {}, {}, {}
    jerk_d = {"real": jerk_cost(trial.data, trial.frame_rate)}
    if real_hand is not None:
        peak_d["real"] = velocity_profile(real_hand, trial.frame_rate).peak_time_fraction
        straight_d["real"] = path_straightness(real_hand)
    else:  # no skeleton: the speed profile of the joint trajectory itself
        peak_d["real"] = velocity_profile(trial.data, trial.frame_rate).peak_time_fraction
    for method, (traj, residual) in plans.items():
        sse_d[method] = sse(traj, trial.data).total
        res_d[method] = residual
        jerk_d[method] = jerk_cost(traj, trial.frame_rate)
        hand = hand_positions(trial, traj) if real_hand is not None else None
        if hand is not None and real_hand is not None:
            hand_d[method] = hand_rmse(hand, real_hand)
            peak_d[method] = velocity_profile(hand, trial.frame_rate).peak_time_fraction
            straight_d[method] = path_straightness(hand)
        else:
            peak_d[method] = velocity_profile(traj, trial.frame_rate).peak_time_fraction
    sampling = score_samples(trial, task, models, config, index) if models.sampler is not None else {}
    return TrialEvaluation(trial.name, trial.label, trial.n_frames, task.frames[1], sse_d, hand_d, res_d, peak_d,
                           straight_d, jerk_d, failures, {m: traj for m, (traj, _) in plans.items()}, sampling)


def evaluate(train: MotionSet, test: MotionSet, config: EvaluationConfig | None = None,
             progress: Callable[[int, int], None] | None = None) -> EvaluationReport:
    """Evaluate every test trial (its class must be in ``train``); ``progress(done, total)`` per trial."""
    config = config or EvaluationConfig()
    if train.dof_names != test.dof_names:
        raise InputError(f"train DOF {train.dof_names} differ from test DOF {test.dof_names}", field="test")
    missing = sorted(set(test.classes) - set(train.classes))
    if missing:
        raise InputError(f"test classes {missing} have no training trials", field="test")
    models = {label: _class_models(train, label, config) for label in test.classes}
    results = []
    for i, trial in enumerate(test):
        results.append(evaluate_trial(trial, models[trial.label], config, i))
        if progress is not None:
            progress(i + 1, len(test))
    methods = tuple(m for m in METHODS if any(m in r.sse for r in results))
    return EvaluationReport(tuple(results), methods, config)


# ----------------------------------------------------------------------------------------------- forecasts


def trajectory_norm(d: FloatArray) -> FloatArray:
    """The norm the energy score uses: RMS over frames of the joint-space distance, ``sqrt(sum_t sum_j d^2 / T)``
    (rad), of ``d`` (..., n_frames, n_dof); so trials of different lengths weigh alike."""
    return np.asarray(np.sqrt(np.sum(d**2, axis=(-2, -1)) / d.shape[-2]))


def energy_score(samples: FloatArray, observed: FloatArray) -> float:
    """Energy score of N sampled trajectories (N, n_frames, n_dof) against the observed one (n_frames, n_dof):

    ``ES = 1/N sum_i ||X_i - y|| - 1/(2 N (N - 1)) sum_{i != j} ||X_i - X_j||`` (the unbiased, "fair"
    estimator of ``E||X - y|| - 1/2 E||X - X'||``; Gneiting & Raftery 2007), with ``||.||`` of
    :func:`trajectory_norm` (rad). Lower is better; a point mass (N = 1) scores its distance to ``y``.
    """
    X = np.asarray(samples, dtype=np.float64)
    if X.ndim != 3 or X.shape[1:] != np.shape(observed):
        raise InputError(f"samples {X.shape} do not match the observed trajectory {np.shape(observed)}",
                         field="samples")
    n = X.shape[0]
    spread = 0.0
    if n > 1:
        pairs = trajectory_norm(X[:, None] - X[None, :])
        spread = float(pairs.sum()) / (2 * n * (n - 1))
    return float(np.mean(trajectory_norm(X - observed))) - spread


def lateral_axis(trial: Trial) -> FloatArray | None:
    """The body's lateral direction in a recording (unit 3-vector): from the arm's shoulder (clavicle) joint to
    its upper-arm joint, averaged over the frames and projected on the horizontal plane. None without a
    skeleton."""
    motion, arm = trial.meta.get("bvh"), trial.meta.get("arm")
    if not isinstance(motion, BvhMotion) or not isinstance(arm, ArmJoints):
        return None
    pos = forward_kinematics(motion, [arm.shoulder, arm.upper_arm])
    axis = np.mean(pos[arm.upper_arm] - pos[arm.shoulder], axis=0)
    axis[vertical_axis(motion)] = 0.0
    norm = float(np.linalg.norm(axis))
    return axis / norm if norm > 0 else None


def lateral_speed(hand: FloatArray, axis: FloatArray, frame_rate: float) -> float:
    """RMS over frames of the hand's speed along ``axis`` (length unit per second; cm/s on Bandai)."""
    return float(np.sqrt(np.mean((finite_velocity(hand, frame_rate) @ axis) ** 2)))


def score_samples(trial: Trial, task: ReachTask, models: _ClassModels, config: EvaluationConfig,
                  index: int) -> dict[str, float]:
    """The forecast scores of one trial: ``es_map_samples`` (N sampled ``map`` plans), ``es_promp_samples`` (N
    samples of the conditioned ProMP), ``es_map_point`` / ``es_promp_point`` (the ``map`` plan and ProMP's mean
    as point masses); ``closest_sse_*`` (the closest sample's SSE, rad^2); ``jerk_*`` (median over the samples
    of :func:`jerk_cost`; ``jerk_real`` the trial's); ``lateral_speed_*`` (median over samples of
    :func:`lateral_speed`, cm/s; ``lateral_speed_map_plan`` the ``map`` plan's); ``max_sample_residual``
    (sampled plans' largest equality miss) and ``max_sample_violation``."""
    assert models.sampler is not None
    n, rate, y = trial.n_frames, trial.frame_rate, trial.data
    seed = int(np.random.SeedSequence([config.sample_seed, index]).generate_state(1)[0])
    request = PlanRequest(n, task.constraints, frame_rate=rate, objective="map", score_bounds=config.score_bounds)
    plan = models.planner.plan(request)
    drawn = models.sampler.sample(request, plan, config.samples, seed)
    sets = {"map": drawn.trajectories}
    out = {"es_map_samples": energy_score(drawn.trajectories, y),
           "es_map_point": energy_score(plan.trajectory[None], y),
           "max_sample_residual": drawn.max_residual, "max_sample_violation": drawn.max_violation,
           "jerk_real": jerk_cost(y, rate)}
    if models.promp is not None:
        times = [f / (n - 1) for f in task.frames]
        sets["promp"] = models.promp.sample(times, task.poses, n, config.samples, seed)
        out["es_promp_samples"] = energy_score(sets["promp"], y)
        out["es_promp_point"] = energy_score(models.promp.plan(times, task.poses, n)[None], y)
    axis = lateral_axis(trial)
    real_hand = hand_positions(trial) if axis is not None else None
    if axis is not None and real_hand is not None:
        out["lateral_speed_real"] = lateral_speed(real_hand, axis, rate)
        plan_hand = hand_positions(trial, plan.trajectory)
        if plan_hand is not None:
            out["lateral_speed_map_plan"] = lateral_speed(plan_hand, axis, rate)
    for method, X in sets.items():
        out[f"closest_sse_{method}"] = min(sse(x, y).total for x in X)
        out[f"jerk_{method}"] = float(np.median([jerk_cost(x, rate) for x in X]))
        if axis is not None:
            speeds = [lateral_speed(h, axis, rate) for h in (hand_positions(trial, x) for x in X) if h is not None]
            out[f"lateral_speed_{method}"] = float(np.median(speeds))
    return out


def holdout_split(motion_set: MotionSet, test_fraction: float = 0.3, seed: int = 0) -> tuple[MotionSet, MotionSet]:
    """Per class, a random ``test_fraction`` of the trials held out (at least one, and 3 kept to train)."""
    if not 0.0 < test_fraction < 1.0:
        raise InputError(f"test fraction must be in (0, 1), got {test_fraction}", field="holdout")
    rng = np.random.default_rng(seed)
    labels = np.asarray(motion_set.labels)
    test_idx: list[int] = []
    for c in motion_set.classes:
        idx = np.flatnonzero(labels == c)
        k = min(max(1, int(round(test_fraction * idx.size))), idx.size - 3)
        if k < 1:
            raise InputError(f"class {c!r} has {idx.size} trials; need at least 4 to hold some out", field="holdout")
        test_idx += rng.choice(idx, size=k, replace=False).tolist()
    test_set = sorted(test_idx)
    train_set = sorted(set(range(len(motion_set))) - set(test_set))
    return motion_set.subset(train_set), motion_set.subset(test_set)
