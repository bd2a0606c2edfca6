"""Recognition cross-checked against independent computations.

The protocols assemble scikit-learn pieces (NearestCentroid, StratifiedShuffleSplit, StratifiedKFold,
PCA, confusion_matrix); these tests recompute each result by hand (plain numpy distances, an SVD)
or straight from scikit-learn, so a wrong wiring (unsorted splits, label codes mixed up, the PCA fitted
on the test trials) shows as a mismatch.
"""

from __future__ import annotations

import doctest
from collections.abc import Sequence
from types import ModuleType

import numpy as np
import pytest
from sklearn.metrics import confusion_matrix
from sklearn.model_selection import StratifiedKFold, StratifiedShuffleSplit

import fpca.classify.features
import fpca.classify.protocols
from fpca.arrays import FloatArray, IntArray
from fpca.classify import (
    evaluate_recognition,
    final_pose_features,
    kfold_recognition,
    seen_class_recognition,
    unseen_class_recognition,
)


def overlapping_blobs(n_classes: int = 5, per_class: int = 12, seed: int = 3) -> tuple[np.ndarray, list[str]]:
    """Classes 1 sd apart in 4-D: recognition is imperfect, so the confusion matrix has off-diagonals."""
    rng = np.random.default_rng(seed)
    centres = rng.normal(0.0, 1.0, (n_classes, 4))
    X = np.vstack([c + rng.normal(0.0, 1.0, (per_class, 4)) for c in centres])
    return X, [f"c{c}" for c in range(n_classes) for _ in range(per_class)]


def nearest_mean(X_train: FloatArray, y_train: IntArray, X_test: FloatArray) -> IntArray:
    """Class code of the nearest class mean, by explicit squared differences."""
    codes = np.unique(y_train)
    means = np.stack([X_train[y_train == c].mean(axis=0) for c in codes])
    nearest: IntArray = codes[np.argmin(((X_test[:, None, :] - means[None]) ** 2).sum(axis=2), axis=1)]
    return nearest


class Recorder:
    """Precomputed features that remember every (train, test) request."""

    def __init__(self, X: np.ndarray) -> None:
        self.X = X
        self.calls: list[tuple[list[int], list[int]]] = []

    def __call__(self, train: Sequence[int], test: Sequence[int]) -> tuple[np.ndarray, np.ndarray]:
        self.calls.append((list(train), list(test)))
        return self.X[list(train)], self.X[list(test)]


def test_kfold_confusion_equals_sklearn_confusion_of_hand_computed_nearest_means() -> None:
    X, labels = overlapping_blobs()
    y = np.repeat(np.arange(5), 12)
    result = kfold_recognition(X, labels, n_splits=4, seed=2)
    truth, predicted, accuracies = [], [], []
    for train, test in StratifiedKFold(n_splits=4, shuffle=True, random_state=2).split(X, y):
        guess = nearest_mean(X[train], y[train], X[test])
        truth.append(y[test])
        predicted.append(guess)
        accuracies.append(np.mean(guess == y[test]))
    expected = confusion_matrix(np.concatenate(truth), np.concatenate(predicted))
    np.testing.assert_array_equal(result.confusion, expected)
    assert 0 < np.trace(expected) < len(y)  # a real test: some trials are confused
    assert result.accuracies == pytest.approx(accuracies, abs=1e-15)


def test_seen_class_splits_are_sklearn_stratified_shuffle_splits_sorted() -> None:
    X, labels = overlapping_blobs()
    y = np.repeat(np.arange(5), 12)
    rec = Recorder(X)
    result = seen_class_recognition(rec, labels, repetitions=6, seed=5)
    expected = StratifiedShuffleSplit(n_splits=6, train_size=0.6, random_state=5).split(X, y)
    for (train, test), (tr, te) in zip(rec.calls, expected, strict=True):
        assert train == sorted(tr.tolist()) and test == sorted(te.tolist())
        # floor(0.6 * 60) = 36 train trials: 7 per class, the one left over to a random class
        assert len(train) == 36 and sorted(np.bincount(y[train]).tolist()) == [7, 7, 7, 7, 8]
    accuracies = [np.mean(nearest_mean(X[tr], y[tr], X[te]) == y[te]) for tr, te in
                  StratifiedShuffleSplit(n_splits=6, train_size=0.6, random_state=5).split(X, y)]
    assert result.accuracies == pytest.approx(accuracies, abs=1e-15)


def test_unseen_class_confusion_has_one_row_per_held_out_class() -> None:
    X, labels = overlapping_blobs()
    result = unseen_class_recognition(X, labels, seed=0)
    assert result.confusion.sum(axis=1).tolist() == [12] * 5  # every trial held out exactly once
    assert np.trace(result.confusion) == 0


def test_final_pose_pca_equals_an_independent_svd_of_the_training_poses() -> None:
    rng = np.random.default_rng(4)
    trials = [rng.normal(size=(int(rng.integers(5, 15)), 6)) * [1, 2, 3, 4, 5, 6] for _ in range(20)]
    train, test = list(range(0, 20, 2)), list(range(1, 20, 2))
    X_train, X_test = final_pose_features(trials, n_components=3)(train, test)
    poses = np.stack([t[-1] for t in trials])
    mean = poses[train].mean(axis=0)
    u, s, vt = np.linalg.svd(poses[train] - mean, full_matrices=False)
    want_train, want_test = (poses[train] - mean) @ vt[:3].T, (poses[test] - mean) @ vt[:3].T
    signs = np.sign(np.sum(X_train * want_train, axis=0))  # a component's sign is a convention
    np.testing.assert_allclose(X_train * signs, want_train, atol=1e-10)
    np.testing.assert_allclose(X_test * signs, want_test, atol=1e-10)
    np.testing.assert_allclose(np.abs(X_train), np.abs(u[:, :3] * s[:3]), atol=1e-10)
    X_all, X_none = final_pose_features(trials, n_components=3)(list(range(20)), [])
    assert X_all.shape == (20, 3) and X_none.shape == (0, 3)


def test_standardize_equals_z_scoring_the_training_trials_of_each_split_by_hand() -> None:
    X, labels = overlapping_blobs()
    X = X * np.array([1.0, 1e3, 1e-2, 5.0])

    def z_scored(train: Sequence[int], test: Sequence[int]) -> tuple[np.ndarray, np.ndarray]:
        mean, std = X[list(train)].mean(axis=0), X[list(train)].std(axis=0)
        return (X[list(train)] - mean) / std, (X[list(test)] - mean) / std

    for by_hand, built_in in zip(evaluate_recognition(z_scored, labels, seed=1, repetitions=5),
                                 evaluate_recognition(X, labels, seed=1, repetitions=5, standardize=True),
                                 strict=True):
        np.testing.assert_array_equal(by_hand.confusion, built_in.confusion)
        assert by_hand.accuracies == pytest.approx(built_in.accuracies, abs=1e-15)


def test_protocol_results_are_read_only() -> None:
    X, labels = overlapping_blobs()
    for result in evaluate_recognition(X, labels, seed=0, repetitions=2):
        assert not result.confusion.flags.writeable
        with pytest.raises(ValueError, match="read-only"):
            result.confusion[0, 0] = 99


@pytest.mark.parametrize("module", [fpca.classify.features, fpca.classify.protocols])
def test_docstring_examples_run(module: ModuleType) -> None:
    failed, tried = doctest.testmod(module, optionflags=doctest.NORMALIZE_WHITESPACE)
    assert tried > 0 and failed == 0
