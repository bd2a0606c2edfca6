"""The kernel set a build produces: per-class planning kernels as the held-out evaluation learns them, pooled
kernels for classification, and each class's classification centroid and outlier threshold.

Planning kernels (one per class, :func:`class_planning_kernels`) are fitted on that class's trials alone, with
every principal posture (constraints are in joint space, so the postures must span it), ``n_harmonics``
harmonics (29 by default, capped by the class's trial count) on the class's median length: the configuration
that won the held-out evaluation (README, "Held-out evaluation"). So a plan from a built kernel set is the plan
``fpca evaluate`` computes for the same kernels and request.

Classification (:func:`classify_frames`) uses the pooled kernels (one score space for every class): the first
``CLASS_HARMONICS`` scores of the first ``CLASS_POSTURES`` postures, standardised by their spread over the
training trials; the class is the nearest centroid. A trial is an outlier of its class when its distance
exceeds the class's threshold: the median distance of the class's training trials plus 3.5 scaled MADs (the
residual rule of :mod:`fpca.preprocess.outliers`).
"""

from __future__ import annotations

from collections.abc import Callable
from dataclasses import dataclass

import numpy as np

from fpca.arrays import FloatArray
from fpca.errors import InputError
from fpca.functional import smoother_for
from fpca.kernel_set import KernelSet
from fpca.motion import MotionSet
from fpca.motion_kernels import POOLED, ClassKernels, MotionKernels
from fpca.preprocess.normalise import length_normalise
from fpca.registration.phase import PhaseKernels
from fpca.registration.register import DEFAULT_LANDMARKS, register_class

CLASS_POSTURES = 2
CLASS_HARMONICS = 3
OUTLIER_MADS = 3.5
MAD_TO_SD = 1.4826
Progress = Callable[[str, float], None]


@dataclass(frozen=True)
class BuildConfig:
    """How a build learns its kernels (defaults: the held-out evaluation's winners)."""

    n_harmonics: int = 29
    n_basis: int = 30
    landmarks: tuple[str, ...] = DEFAULT_LANDMARKS
    knots: tuple[str, ...] | None = ("rise", "fall")  # the landmarks the warp aligns (None: all)
    via_landmark: str | None = "peak"
    phase: bool = True  # also learn amplitude-phase kernels (objective "warp")


def class_planning_kernels(motion_set: MotionSet, label: str, config: BuildConfig = BuildConfig(),
                           n_frames: int | None = None) -> ClassKernels:
    """The planning kernels of one class, fitted on its trials alone (every posture, its median length)."""
    trials = motion_set.of_class(label)
    if len(trials) < 3:
        raise InputError(f"class {label!r} has {len(trials)} trial(s); a kernel set needs at least 3 per class",
                         field="dataset")
    n = n_frames or int(np.median([t.n_frames for t in trials]))
    kernels = MotionKernels(n_postures=trials.n_dof, n_harmonics=config.n_harmonics, n_basis=config.n_basis,
                            n_frames=n).fit(length_normalise(trials, n))
    return kernels.classes_[label]


def class_phase_kernels(motion_set: MotionSet, label: str, config: BuildConfig = BuildConfig(),
                        n_frames: int | None = None) -> PhaseKernels:
    """The amplitude-phase kernels of one class: amplitude kernels fitted on its landmark-registered trials
    (as :func:`class_planning_kernels`, in registered time) and its phase model (the landmark times)."""
    trials = motion_set.of_class(label)
    if len(trials) < 3:
        raise InputError(f"class {label!r} has {len(trials)} trial(s); a kernel set needs at least 3 per class",
                         field="dataset")
    n = n_frames or int(np.median([t.n_frames for t in trials]))
    registered, phase = register_class(trials, n, config.landmarks, config.knots, config.via_landmark)
    kernels = MotionKernels(n_postures=trials.n_dof, n_harmonics=config.n_harmonics, n_basis=config.n_basis,
                            n_frames=n).fit(registered)
    return PhaseKernels(kernels.classes_[label], phase)


def build_kernel_set(motion_set: MotionSet, config: BuildConfig = BuildConfig(),
                     progress: Progress | None = None, info: dict[str, object] | None = None) -> KernelSet:
    """Planning kernels for every class, pooled kernels and the classifier, as one immutable KernelSet.

    ``progress(stage, fraction)`` is told each class as it is fitted.
    """
    say = progress or (lambda _stage, _fraction: None)
    labels = motion_set.classes
    classes: dict[str, ClassKernels] = {}
    phases: dict[str, PhaseKernels] = {}
    for i, label in enumerate(labels):
        say(f"kernels: {label}", i / (len(labels) + 1))
        classes[label] = class_planning_kernels(motion_set, label, config)
        if config.phase:
            phases[label] = class_phase_kernels(motion_set, label, config)
    say("kernels: pooled", len(labels) / (len(labels) + 1))
    pooled = MotionKernels(n_postures=motion_set.n_dof, n_harmonics=config.n_harmonics,
                           n_basis=config.n_basis).fit(motion_set)
    classifier = _classifier(pooled.pooled_.scores, pooled.labels_)
    params = {"n_harmonics": config.n_harmonics, "n_basis": config.n_basis, "n_postures": motion_set.n_dof,
              "per_class": True}
    return KernelSet({POOLED: pooled.pooled_, **classes}, pooled.postures_.all_variance_ratio_,
                     {"parameters": params, **(info or {})}, classifier, phases)


def _features(scores: FloatArray) -> FloatArray:
    """(n, n_postures, n_harmonics) -> (n, CLASS_POSTURES * CLASS_HARMONICS)."""
    return scores[:, :CLASS_POSTURES, :CLASS_HARMONICS].reshape(len(scores), -1)


def _classifier(scores: FloatArray, labels: tuple[str, ...]) -> dict[str, object]:
    features = _features(scores)
    scale = features.std(axis=0, ddof=1)
    scale[scale <= 0] = 1.0
    z = features / scale
    y = np.asarray(labels)
    centroids, thresholds = {}, {}
    for label in dict.fromkeys(labels):
        members = z[y == label]
        centre = members.mean(axis=0)
        d = np.linalg.norm(members - centre, axis=1)
        median = float(np.median(d))
        thresholds[label] = median + OUTLIER_MADS * MAD_TO_SD * float(np.median(np.abs(d - median)))
        centroids[label] = [float(v) for v in centre]
    return {"features": {"postures": CLASS_POSTURES, "harmonics": CLASS_HARMONICS},
            "scale": [float(v) for v in scale], "centroids": centroids, "thresholds": thresholds}


@dataclass(frozen=True)
class Classification:
    """The class of one trial: the nearest centroid in standardised pooled-score space."""

    label: str
    distances: dict[str, float]
    scores: FloatArray  # (n_postures, n_harmonics) pooled scores
    outlier: bool


def trial_scores(kernels: ClassKernels, frames: FloatArray) -> FloatArray:
    """Scores of one trial (any number of frames, spread over normalised time [0, 1]) in ``kernels``,
    shape (n_postures, n_harmonics).

    Parameters
    ----------
    frames : array, shape (n_frames, n_dof), in the kernels' DOF order and units
    """
    x = np.asarray(frames, dtype=np.float64)
    n_dof = len(kernels.dof_names)
    if x.ndim != 2 or x.shape[1] != n_dof:
        raise InputError(f"frames must be (n_frames, {n_dof}) values of {', '.join(kernels.dof_names)}; "
                         f"got shape {x.shape}", field="frames")
    if x.shape[0] < 4 or not np.isfinite(x).all():
        raise InputError("frames must hold at least 4 finite frames", field="frames")
    curves = (x - kernels.mean_posture) @ kernels.postures.T  # (n_frames, K)
    smoother = smoother_for(kernels.basis, np.linspace(0.0, 1.0, x.shape[0]))
    gram = kernels.basis.gram
    out = np.empty((kernels.n_postures, kernels.n_harmonics))
    for k, pk in enumerate(kernels.posture_kernels):
        coefs = smoother.smooth(curves[:, k], pk.lam).coefs.reshape(-1)
        out[k] = (coefs - pk.mean) @ gram @ pk.harmonics.T
    return out


def classify_frames(kernel_set: KernelSet, frames: FloatArray) -> Classification:
    """The nearest class of one trial's frames, with the distance to every class and the outlier flag."""
    clf = kernel_set.classifier
    if not clf:
        raise InputError("this kernel set has no classifier (it was not made by a build)", field="kernel_set")
    scores = trial_scores(kernel_set[POOLED], frames)
    z = _features(scores[None])[0] / np.asarray(clf["scale"])
    distances = {label: float(np.linalg.norm(z - np.asarray(c))) for label, c in clf["centroids"].items()}
    label = min(distances, key=lambda c: distances[c])
    return Classification(label, distances, scores, distances[label] > float(clf["thresholds"][label]))
