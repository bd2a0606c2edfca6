"""The estimators follow scikit-learn's contract: keyword-only hyper-parameters stored unchanged, validated
in ``fit`` with errors naming the parameter, ``clone``, ``get_params``/``set_params``, pipelines and model
selection over real Bandai trials."""

from __future__ import annotations

from pathlib import Path

import numpy as np
import pytest
from sklearn.base import clone
from sklearn.model_selection import GridSearchCV, StratifiedKFold
from sklearn.pipeline import Pipeline

from fpca.analysis import AnalysisConfig, preprocess
from fpca.datasets.bandai import load_bandai
from fpca.errors import InputError, NotFittedError
from fpca.motion import MotionSet
from fpca.motion_kernels import MotionKernels
from fpca.preprocess import Preprocessor


@pytest.fixture(scope="module")
def raw(data_root: Path) -> MotionSet:
    return load_bandai(data_root, "raise-up-right-hand", styles=["normal", "elderly"])


@pytest.fixture(scope="module")
def prepared(raw: MotionSet) -> MotionSet:
    return Preprocessor().fit_transform(raw)


def test_hyper_parameters_are_keyword_only_and_stored_unchanged() -> None:
    with pytest.raises(TypeError):
        MotionKernels(4, 0.9)  # type: ignore[call-arg]  # positional hyper-parameters, on purpose
    mk = MotionKernels(n_harmonics=0, lam=-1.0)  # stored, not validated, until fit
    assert mk.get_params()["n_harmonics"] == 0 and mk.get_params()["lam"] == -1.0
    assert mk.set_params(n_harmonics=5) is mk and mk.n_harmonics == 5


def test_clone_gives_an_unfitted_copy_with_the_same_parameters(prepared: MotionSet) -> None:
    mk = MotionKernels(n_harmonics=4, n_basis=20).fit(prepared)
    copy = clone(mk)
    assert copy.get_params() == mk.get_params()
    assert not hasattr(copy, "pooled_")
    with pytest.raises(NotFittedError, match="not fitted yet"):
        copy.transform(prepared)
    np.testing.assert_array_equal(clone(mk).fit(prepared).scores_, mk.scores_)


@pytest.mark.parametrize(("param", "value", "message"), [
    ("n_harmonics", 0, "n_harmonics must be an integer >= 1, got 0"),
    ("n_harmonics", -3, "n_harmonics must be an integer >= 1, got -3"),
    ("n_harmonics", 2.5, "n_harmonics must be an integer >= 1, got 2.5"),
    ("n_harmonics", True, "n_harmonics must be an integer >= 1, got True"),
    ("n_basis", 2, "n_basis must be an integer >= 4, got 2"),
    ("n_postures", 0, "n_postures must be an integer >= 1 or None, got 0"),
    ("n_postures", "4", "n_postures must be an integer >= 1 or None, got '4'"),
    ("variance_to_keep", 0.0, r"variance_to_keep must be a number in \(0, 1\], got 0.0"),
    ("variance_to_keep", 1.5, r"variance_to_keep must be a number in \(0, 1\], got 1.5"),
    ("lam", -1e-3, "lam must be a number >= 0 or None, got -0.001"),
    ("lam", float("nan"), "lam must be a number >= 0 or None, got nan"),
    ("n_frames", 0, "n_frames must be an integer >= 4 or None, got 0"),
    ("order", 9, r"order must be an integer in \[2, 6\], got 9"),
])
def test_bad_hyper_parameters_name_the_parameter(prepared: MotionSet, param: str, value: object,
                                                  message: str) -> None:
    with pytest.raises(InputError, match=message) as info:
        MotionKernels(**{param: value}).fit(prepared)  # type: ignore[arg-type]
    assert info.value.field == param


@pytest.mark.parametrize(("param", "value"), [("segment", "yes"), ("onset_fraction", 0.0), ("n_frames", 2)])
def test_bad_preprocessor_parameters_name_the_parameter(raw: MotionSet, param: str, value: object) -> None:
    with pytest.raises(InputError, match=f"Preprocessor: {param} must be") as info:
        Preprocessor(**{param: value}).fit(raw)  # type: ignore[arg-type]
    assert info.value.field == param


def test_pipeline_from_raw_recordings_learns_what_the_analysis_learns(raw: MotionSet, prepared: MotionSet) -> None:
    pipe = Pipeline([("preprocess", Preprocessor()), ("kernels", MotionKernels(n_harmonics=5))]).fit(raw)
    reference = AnalysisConfig(n_harmonics=5).estimator().fit(preprocess(raw, AnalysisConfig()))
    np.testing.assert_array_equal(pipe.named_steps["kernels"].scores_, reference.scores_)
    np.testing.assert_array_equal(pipe.transform(raw), reference.transform(prepared))
    # fitting the raw recordings without the preprocessing step learns something else (no segmentation)
    unsegmented = MotionKernels(n_harmonics=5).fit(raw)
    assert unsegmented.n_frames_ != reference.n_frames_ or not np.allclose(unsegmented.scores_, reference.scores_)


def test_grid_search_over_harmonics_picks_by_held_out_recovery(prepared: MotionSet) -> None:
    search = GridSearchCV(MotionKernels(n_basis=20), {"n_harmonics": [1, 3, 8]},
                          cv=StratifiedKFold(3, shuffle=True, random_state=0))
    search.fit(prepared, list(prepared.labels))
    scores = search.cv_results_["mean_test_score"]  # minus held-out RMS recovery error, rad
    assert np.all(np.diff(scores) > 0), scores  # more harmonics recover held-out trials better
    assert search.best_params_ == {"n_harmonics": 8}
    assert search.best_estimator_.pooled_.n_harmonics == 8


def test_labels_from_y_override_the_trials_labels(prepared: MotionSet) -> None:
    y = ["a" if i % 2 else "b" for i in range(len(prepared))]
    mk = MotionKernels(n_harmonics=3).fit(prepared, y)
    assert sorted(mk.classes_) == ["a", "b"]
    with pytest.raises(InputError, match="labels for"):
        MotionKernels(n_harmonics=3).fit(prepared, y[:-1])


def test_principal_postures_and_fpca_follow_the_contract_too(prepared: MotionSet) -> None:
    from fpca.functional import BSplineBasis, FunctionalPCA, smoother_for
    from fpca.postures import PrincipalPostures

    frames = prepared.stacked()
    pp = clone(PrincipalPostures(n_postures=3)).fit(frames)
    assert pp.postures_.shape == (3, 4) and pp.get_params() == {"n_postures": 3, "variance_to_keep": 0.9}
    with pytest.raises(InputError, match="PrincipalPostures: n_postures must be an integer >= 1 or None, got 0"):
        PrincipalPostures(n_postures=0).fit(frames)
    with pytest.raises(NotFittedError):
        PrincipalPostures().transform(frames)
    basis = BSplineBasis(n_basis=12, domain=(0.0, 1.0), order=4)
    fd = smoother_for(basis, np.linspace(0, 1, prepared[0].n_frames)).smooth(prepared.as_array()[:, :, 0].T, 1e-6)
    fp = clone(FunctionalPCA(n_components=3)).fit(fd)
    assert fp.scores_.shape == (len(prepared), 3)
    with pytest.raises(InputError, match="FunctionalPCA: n_components must be an integer >= 1, got -1") as info:
        FunctionalPCA(n_components=-1).fit(fd)
    assert info.value.field == "n_components"
    with pytest.raises(NotFittedError):
        FunctionalPCA().transform(fd)
