"""The kernel set a build makes (fpca/kernel_build.py) on real raises: per-class planning kernels as the
held-out evaluation learns them, and the pooled classifier (nearest standardised centroid, outlier threshold)."""

from __future__ import annotations

from pathlib import Path

import numpy as np
import pytest

from fpca.classify import classify_frames, trial_scores
from fpca.datasets.bandai import load_bandai
from fpca.errors import InputError
from fpca.kernel_build import BuildConfig, build_kernel_set, class_planning_kernels
from fpca.kernel_set import KernelSet
from fpca.motion import MotionSet
from fpca.motion_kernels import POOLED

SIZES = {"elderly": 12, "active": 9}


@pytest.fixture(scope="module")
def trials(data_root: Path) -> MotionSet:
    ms = load_bandai(data_root, "raise-up-right-hand", styles=list(SIZES))
    keep = [i for c, n in SIZES.items() for i in [j for j, t in enumerate(ms) if t.label == c][:n]]
    return ms.subset(keep)


@pytest.fixture(scope="module")
def kernel_set(trials: MotionSet) -> KernelSet:
    stages: list[tuple[str, float]] = []
    ks = build_kernel_set(trials, BuildConfig(n_harmonics=29, n_basis=30), lambda s, f: stages.append((s, f)),
                          info={"dataset": "test"})
    assert [s for s, _ in stages] == ["kernels: elderly", "kernels: active", "kernels: pooled"]
    assert [f for _, f in stages] == pytest.approx([0, 1 / 3, 2 / 3])
    return ks


def test_planning_kernels_per_class_keep_every_posture_and_cap_harmonics(trials: MotionSet,
                                                                          kernel_set: KernelSet) -> None:
    for label, n in SIZES.items():
        ck = kernel_set[label]
        own = trials.of_class(label)
        assert ck.n_postures == 4 and ck.scores.shape[0] == n
        assert ck.n_harmonics == min(29, n - 1)  # FPCA of n curves has at most n - 1 non-zero harmonics
        assert ck.duration == pytest.approx(np.median([t.n_frames / t.frame_rate for t in own]), rel=0.05)
        assert set(ck.trial_names) == {t.name for t in own}
    assert kernel_set.info["dataset"] == "test" and kernel_set.info["parameters"]["per_class"] is True
    assert kernel_set[POOLED].scores.shape[0] == len(trials)


def test_a_class_needs_three_trials(trials: MotionSet) -> None:
    two = trials.subset([i for i, t in enumerate(trials) if t.label == "active"][:2])
    with pytest.raises(InputError, match="class 'active' has 2 trial"):
        class_planning_kernels(two, "active")
    assert class_planning_kernels(trials, "active", BuildConfig(n_harmonics=3), n_frames=40).n_harmonics == 3


def test_training_trials_project_onto_their_own_scores(trials: MotionSet, kernel_set: KernelSet) -> None:
    pooled = kernel_set[POOLED]
    for i in (0, 5, 15):
        s = trial_scores(pooled, trials[i].data)
        assert s.shape == (pooled.n_postures, pooled.n_harmonics)
        # resampled to the kernels' length at fit time vs smoothed at the trial's own: small differences only
        np.testing.assert_allclose(s[:2, :3], pooled.scores[i, :2, :3], atol=0.05 * np.abs(pooled.scores[:, :2, :3])
                                   .max())


def test_classification_is_the_nearest_standardised_centroid(trials: MotionSet, kernel_set: KernelSet) -> None:
    clf = kernel_set.classifier
    pooled = kernel_set[POOLED]
    features = pooled.scores[:, :2, :3].reshape(len(trials), -1)
    scale = features.std(axis=0, ddof=1)
    np.testing.assert_allclose(clf["scale"], scale, rtol=1e-12)
    labels = np.array(trials.labels)
    for label in SIZES:
        np.testing.assert_allclose(clf["centroids"][label], (features[labels == label] / scale).mean(axis=0),
                                   rtol=1e-10, atol=1e-12)
    right = flagged = 0
    for trial in trials:
        found = classify_frames(kernel_set, trial.data)
        assert set(found.distances) == set(SIZES)
        assert found.label == min(found.distances, key=found.distances.__getitem__)
        assert found.outlier == (found.distances[found.label] > clf["thresholds"][found.label])
        right += found.label == trial.label
        flagged += found.outlier
    assert right >= 0.8 * len(trials)  # elderly and active raises differ (measured: all but a few right)
    assert flagged <= 0.15 * len(trials)  # median + 3.5 MADs: a few training trials at most


def test_outlier_threshold_is_median_plus_3_5_scaled_mads(trials: MotionSet, kernel_set: KernelSet) -> None:
    clf = kernel_set.classifier
    pooled = kernel_set[POOLED]
    z = pooled.scores[:, :2, :3].reshape(len(trials), -1) / np.asarray(clf["scale"])
    labels = np.array(trials.labels)
    for label in SIZES:
        members = z[labels == label]
        d = np.linalg.norm(members - members.mean(axis=0), axis=1)
        mad = np.median(np.abs(d - np.median(d)))
        assert clf["thresholds"][label] == pytest.approx(np.median(d) + 3.5 * 1.4826 * mad, rel=1e-10)
    far = trials[0].data + np.array([0.0, 0.0, 0.0, 1.2])  # an elbow bent 70 deg more all along
    assert classify_frames(kernel_set, far).outlier


@pytest.mark.parametrize("frames, message", [
    (np.zeros((10, 3)), r"frames must be \(n_frames, 4\)"),
    (np.zeros(10), r"frames must be \(n_frames, 4\)"),
    (np.zeros((3, 4)), "at least 4 finite frames"),
    (np.full((10, 4), np.nan), "at least 4 finite frames"),
])
def test_bad_frames_are_input_errors(kernel_set: KernelSet, frames: np.ndarray, message: str) -> None:
    with pytest.raises(InputError, match=message):
        classify_frames(kernel_set, frames)


def test_a_kernel_set_without_classifier_cannot_classify(kernel_set: KernelSet, trials: MotionSet) -> None:
    bare = KernelSet(kernel_set.classes, kernel_set.posture_variance_ratio, kernel_set.info, {})
    with pytest.raises(InputError, match="no classifier"):
        classify_frames(bare, trials[0].data)
