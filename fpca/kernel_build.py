"""The kernel set a build produces: per-class planning kernels as the held-out evaluation learns them, pooled
kernels for classification, and each class's classification centroid and outlier threshold.

Planning kernels (one per class, :func:`class_planning_kernels`) are fitted on that class's trials alone, with
every principal posture (constraints are in joint space, so the postures must span it), ``n_harmonics``
harmonics (29 by default, capped by the class's trial count) on the class's median length: the configuration
that won the held-out evaluation (docs/results.md, "Held-out evaluation"). So a plan from a built kernel set is the plan
``fpca evaluate`` computes for the same kernels and request.

The classifier (:func:`fpca.classify.trial.fit_classifier`) is fitted on the pooled kernels' scores (one score
space for every class); :func:`fpca.classify.trial.classify_frames` classifies a trial with it.
"""

from __future__ import annotations

from collections.abc import Callable
from dataclasses import dataclass

import numpy as np

from fpca.classify.trial import fit_classifier
from fpca.errors import InputError
from fpca.kernel_set import KernelSet
from fpca.motion import MotionSet
from fpca.motion_kernels import POOLED, ClassKernels, MotionKernels
from fpca.preprocess.normalise import length_normalise
from fpca.registration.phase import PhaseKernels
from fpca.registration.register import DEFAULT_LANDMARKS, register_class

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
    classifier = fit_classifier(pooled.pooled_.scores, pooled.labels_)
    params = {"n_harmonics": config.n_harmonics, "n_basis": config.n_basis, "n_postures": motion_set.n_dof,
              "per_class": True}
    return KernelSet({POOLED: pooled.pooled_, **classes}, pooled.postures_.all_variance_ratio_,
                     {"parameters": params, **(info or {})}, classifier, phases)
