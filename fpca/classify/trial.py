"""The class of one trial against a kernel set: the nearest-centroid classifier a build stores with its kernels.

The classifier lives in the pooled kernels' score space (one score space for every class): the first
``CLASS_HARMONICS`` scores of the first ``CLASS_POSTURES`` postures, standardised by their spread over the
training trials; the class is the nearest centroid (:func:`classify_frames`). A trial is an outlier of its
class when its distance exceeds the class's threshold: the median distance of the class's training trials plus
3.5 scaled MADs (the residual rule of :mod:`fpca.preprocess.outliers`). :func:`fit_classifier` learns it at
build time (:func:`fpca.kernel_build.build_kernel_set`); the kernel set stores it as JSON
(:attr:`fpca.kernel_set.KernelSet.classifier`).
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from fpca.arrays import FloatArray
from fpca.errors import InputError
from fpca.functional import smoother_for
from fpca.kernel_set import KernelSet
from fpca.motion_kernels import POOLED, ClassKernels

CLASS_POSTURES = 2
CLASS_HARMONICS = 3
OUTLIER_MADS = 3.5
MAD_TO_SD = 1.4826


def classifier_features(scores: FloatArray) -> FloatArray:
    """(n, n_postures, n_harmonics) scores -> (n, CLASS_POSTURES * CLASS_HARMONICS) classifier features."""
    return scores[:, :CLASS_POSTURES, :CLASS_HARMONICS].reshape(len(scores), -1)


def fit_classifier(scores: FloatArray, labels: tuple[str, ...]) -> dict[str, object]:
    """The classifier of the training trials' pooled ``scores`` (n, n_postures, n_harmonics) and ``labels``
    (one per trial), as the JSON-able description a :class:`~fpca.kernel_set.KernelSet` stores."""
    features = classifier_features(scores)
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
    z = classifier_features(scores[None])[0] / np.asarray(clf["scale"])
    distances = {label: float(np.linalg.norm(z - np.asarray(c))) for label, c in clf["centroids"].items()}
    label = min(distances, key=lambda c: distances[c])
    return Classification(label, distances, scores, distances[label] > float(clf["thresholds"][label]))
