"""The whole analysis of a motion set: preprocess -> motion kernels -> outliers -> classification.

This is what ``fpca analyze`` runs. Every step is a call into its own module; this one only orders them
and gathers their results into an :class:`AnalysisReport`.
"""

from __future__ import annotations

import time
from collections.abc import Callable, Sequence
from dataclasses import dataclass, field

import numpy as np

from fpca.arrays import FloatArray
from fpca.classify import (
    KMeansHierarchy,
    ProtocolResult,
    cluster_scores,
    evaluate_recognition,
    final_pose_features,
    recognition_table,
)
from fpca.kernel_set import KernelSet
from fpca.motion import MotionSet
from fpca.motion_kernels import MotionKernels
from fpca.postures import VarianceRow, variance_table
from fpca.preprocess import OutlierReport, Preprocessor, align_by_class, detect_outliers, remove

Progress = Callable[[str], None]


@dataclass(frozen=True)
class AnalysisConfig:
    """Hyper-parameters of the analysis (defaults: the thesis's choices where it made one).

    ``variance_to_keep`` is high (99.9%) so the kept postures span joint space, which planning needs;
    the variance table shows every posture regardless. Classification uses the first
    ``class_postures`` postures' first ``class_harmonics`` scores.
    """

    n_frames: int | None = None
    n_postures: int | None = None
    variance_to_keep: float = 0.999
    n_harmonics: int = 10
    n_basis: int = 30
    lam: float | None = None
    segment: bool = True
    onset_fraction: float = 0.05
    dtw: bool = False
    dtw_window: float = 0.1
    remove_outliers: bool = False
    # Gross outliers (a mislabelled trial, a bumped arm), not the heavy tail every real class has: at the
    # usual 0.975 about 10% of the Bandai raises are flagged, at 0.999 a handful.
    outlier_quantile: float = 0.999
    class_postures: int = 2
    class_harmonics: int = 3
    recognition: bool = True
    repetitions: int = 20
    seed: int = 0
    ks: tuple[int, ...] = tuple(range(2, 9))

    def estimator(self) -> MotionKernels:
        return MotionKernels(n_postures=self.n_postures, variance_to_keep=self.variance_to_keep,
                             n_harmonics=self.n_harmonics, n_basis=self.n_basis, lam=self.lam, n_frames=self.n_frames)


@dataclass(frozen=True, eq=False)
class AnalysisReport:
    """Everything the analysis found."""

    config: AnalysisConfig
    kernels: MotionKernels
    kernel_set: KernelSet
    posture_table: list[VarianceRow]
    outliers: OutlierReport
    recovery_error: FloatArray  # (n_harmonics + 1,), mean RMS over trials, DOF units, for 0..n harmonics
    hierarchy: KMeansHierarchy | None
    recognition: dict[str, tuple[ProtocolResult, ...]] = field(default_factory=dict)
    timings: dict[str, float] = field(default_factory=dict)

    def fpc_variance(self) -> list[list[float]]:
        """Pooled explained-variance ratio of each harmonic, per posture."""
        return [[float(x) for x in pk.explained_variance_ratio] for pk in self.kernels.pooled_.posture_kernels]

    def recognition_text(self) -> str:
        return recognition_table(self.recognition) if self.recognition else "(recognition not run)"

    def to_dict(self) -> dict[str, object]:
        return {
            "n_trials": len(self.kernels.labels_),
            "classes": list(dict.fromkeys(self.kernels.labels_)),
            "n_frames": self.kernels.n_frames_,
            "kernel_set_digest": self.kernel_set.digest,
            "principal_postures": [{"posture": r.posture, "variance_ratio": r.variance_ratio,
                                    "cumulative": r.cumulative} for r in self.posture_table],
            "n_postures_kept": self.kernels.pooled_.n_postures,
            "fpc_variance_ratio": self.fpc_variance(),
            "recovery_rms_by_harmonics": [float(x) for x in self.recovery_error],
            "outliers": [{"name": f.name, "label": f.label, "reasons": list(f.reasons)}
                         for f in self.outliers.flagged],
            "outliers_removed": self.config.remove_outliers,
            "recognition": {name: {r.protocol: r.to_dict() for r in results}
                            for name, results in self.recognition.items()},
            "timings_s": self.timings,
        }


def preprocess(motion_set: MotionSet, config: AnalysisConfig) -> MotionSet:
    """Segment the movement phase (optional) and length-normalise to a common number of frames."""
    return Preprocessor(segment=config.segment, onset_fraction=config.onset_fraction,
                        n_frames=config.n_frames).fit_transform(motion_set)


def kernel_featurizer(motion_set: MotionSet, config: AnalysisConfig) -> Callable[
        [Sequence[int], Sequence[int]], tuple[FloatArray, FloatArray]]:
    """Features learned on the train trials only: fit kernels on them, project the test trials."""

    def featurize(train: Sequence[int], test: Sequence[int]) -> tuple[FloatArray, FloatArray]:
        mk = MotionKernels(n_postures=config.class_postures, n_harmonics=config.class_harmonics,
                           n_basis=config.n_basis, lam=config.lam, n_frames=config.n_frames).fit(
            motion_set.subset(list(train)))
        x_train = mk.scores_.reshape(len(train), -1)
        if len(test) == 0:
            return x_train, np.empty((0, x_train.shape[1]))
        return x_train, mk.transform(motion_set.subset(list(test))).reshape(len(test), -1)

    return featurize


def analyze(motion_set: MotionSet, config: AnalysisConfig | None = None,
            progress: Progress | None = None, info: dict[str, object] | None = None) -> AnalysisReport:
    """Run the whole analysis; ``progress`` is told the name of each step as it starts."""
    config = config or AnalysisConfig()
    say = progress or (lambda _step: None)
    timings: dict[str, float] = {}
    clock = time.perf_counter()

    def lap(name: str) -> None:
        nonlocal clock
        now = time.perf_counter()
        timings[name] = round(now - clock, 4)
        clock = now

    say("preprocess")
    prepared = preprocess(motion_set, config)
    lap("preprocess")
    aligned = prepared
    if config.dtw:
        say("dtw alignment")
        aligned = align_by_class(prepared, window=config.dtw_window)
        lap("dtw")
    say("motion kernels")
    kernels = config.estimator().fit(aligned)
    lap("kernels")
    say("outliers")
    n_h = kernels.pooled_.n_harmonics
    errors = kernels.recovery_error(aligned, range(n_h + 1))
    outliers = detect_outliers(kernels.features(config.class_harmonics, config.class_postures), errors[-1],
                               kernels.trial_names_, kernels.labels_, random_state=config.seed,
                               distance_quantile=config.outlier_quantile)
    if config.remove_outliers and outliers.flagged:
        aligned, prepared = remove(aligned, outliers), remove(prepared, outliers)
        kernels = config.estimator().fit(aligned)
        errors = kernels.recovery_error(aligned, range(n_h + 1))
    lap("outliers")
    hierarchy = None
    recognition: dict[str, tuple[ProtocolResult, ...]] = {}
    if config.recognition and len(set(prepared.labels)) >= 2:
        say("k-means")
        hierarchy = cluster_scores(kernels.features(config.class_harmonics, config.class_postures),
                                   ks=[k for k in config.ks if k < len(prepared)], seed=config.seed,
                                   class_labels=list(kernels.labels_))
        lap("kmeans")
        # Recognition uses the unaligned trials: aligning a test trial to its class reference would use its label.
        say("recognition: fPC scores")
        recognition["fPC scores"] = evaluate_recognition(kernel_featurizer(prepared, config), prepared.labels,
                                                         seed=config.seed, repetitions=config.repetitions)
        say("recognition: final-pose PCA baseline")
        n_pose = min(prepared.n_dof, config.class_postures * config.class_harmonics)
        baseline = final_pose_features([t.data for t in prepared], n_components=n_pose)
        recognition["final-pose PCA"] = evaluate_recognition(baseline, prepared.labels, seed=config.seed,
                                                             repetitions=config.repetitions)
        lap("recognition")
    kernel_set = KernelSet.from_estimator(kernels, info={
        **(info or {}), "dtw": config.dtw, "segmented": config.segment,
        "outliers_removed": list(outliers.flagged_names) if config.remove_outliers else []})
    return AnalysisReport(config=config, kernels=kernels, kernel_set=kernel_set,
                          posture_table=variance_table(kernels.postures_), outliers=outliers,
                          recovery_error=errors.mean(axis=1), hierarchy=hierarchy, recognition=recognition,
                          timings=timings)
