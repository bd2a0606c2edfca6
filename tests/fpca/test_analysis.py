"""The analysis (fpca/analysis.py) on 30 real raises of 3 styles: its report against independent
computations (the posture variance of all frames by numpy, the scores of the train-only featurizer)."""

from __future__ import annotations

from pathlib import Path

import numpy as np
import pytest

from fpca.analysis import AnalysisConfig, analyze, kernel_featurizer, preprocess
from fpca.datasets.bandai import load_bandai
from fpca.motion import MotionSet
from fpca.motion_kernels import MotionKernels

STYLES = ("elderly", "active", "normal")


@pytest.fixture(scope="module")
def raises(data_root: Path) -> MotionSet:
    ms = load_bandai(data_root, "raise-up-right-hand", styles=STYLES)
    keep = [i for c in STYLES for i in [j for j, t in enumerate(ms) if t.label == c][:10]]
    return ms.subset(keep)


@pytest.fixture(scope="module")
def config() -> AnalysisConfig:
    return AnalysisConfig(n_harmonics=6, repetitions=3, ks=(2, 3), seed=0)


def test_report_tables_agree_with_independent_computations(raises: MotionSet, config: AnalysisConfig) -> None:
    steps: list[str] = []
    report = analyze(raises, config, progress=steps.append, info={"source": "test"})
    assert steps == ["preprocess", "motion kernels", "outliers", "k-means", "recognition: fPC scores",
                     "recognition: final-pose PCA baseline"]
    assert set(report.timings) == {"preprocess", "kernels", "outliers", "kmeans", "recognition"}
    # principal postures: eigenvalues of the covariance of every preprocessed frame
    frames = np.concatenate([t.data for t in preprocess(raises, config)])
    eig = np.sort(np.linalg.eigvalsh(np.cov(frames, rowvar=False)))[::-1]
    np.testing.assert_allclose([r.variance_ratio for r in report.posture_table], eig / eig.sum(), rtol=1e-6)
    np.testing.assert_allclose([r.cumulative for r in report.posture_table], np.cumsum(eig) / eig.sum(), rtol=1e-6)
    assert report.recovery_error.shape == (7,) and np.all(np.diff(report.recovery_error) < 0)
    doc = report.to_dict()
    assert doc["n_trials"] == 30 and doc["classes"] == list(STYLES) and doc["kernel_set_digest"] == \
        report.kernel_set.digest
    assert isinstance(doc["recognition"], dict) and set(doc["recognition"]) == {"fPC scores", "final-pose PCA"}
    assert report.recognition["fPC scores"][0].accuracy_mean > 1 / 3  # above chance for 3 styles
    assert report.hierarchy is not None and report.hierarchy.ks == (2, 3)
    assert report.kernel_set.info["source"] == "test" and report.kernel_set.info["segmented"] is True
    assert len(report.fpc_variance()) == report.kernels.pooled_.n_postures
    assert "seen class" in report.recognition_text()


def test_kernel_featurizer_learns_from_train_trials_only(raises: MotionSet, config: AnalysisConfig) -> None:
    prepared = preprocess(raises, config)
    featurize = kernel_featurizer(prepared, config)
    train, test = list(range(0, 30, 2)), list(range(1, 30, 2))
    X_train, X_test = featurize(train, test)
    mk = MotionKernels(n_postures=2, n_harmonics=3, n_basis=config.n_basis).fit(prepared.subset(train))
    np.testing.assert_allclose(X_train, mk.scores_.reshape(15, -1), atol=1e-10)
    np.testing.assert_allclose(X_test, mk.transform(prepared.subset(test)).reshape(15, -1), atol=1e-10)
    assert featurize(train, [])[1].shape == (0, 6)


def test_without_recognition_and_with_outliers_removed(raises: MotionSet) -> None:
    config = AnalysisConfig(n_harmonics=4, recognition=False, remove_outliers=True, outlier_quantile=0.9)
    report = analyze(raises, config)
    removed = report.kernel_set.info["outliers_removed"]
    assert report.recognition == {} and report.hierarchy is None and "not run" in report.recognition_text()
    assert len(removed) == len(report.outliers.flagged) and len(report.kernels.labels_) == 30 - len(removed)
    assert report.to_dict()["outliers_removed"] is True
