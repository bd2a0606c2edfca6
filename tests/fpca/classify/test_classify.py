"""Classification in score space: k-means taxonomy and the thesis's recognition protocols.

Synthetic Gaussian blobs stand in for fPC scores (the protocols are generic over the features), so the
expected accuracies are known: separated classes are recognised perfectly, overlapping ones less so,
and shuffled labels at chance.
"""

from __future__ import annotations

import json
from collections.abc import Hashable, Sequence

import numpy as np
import pytest

from fpca.classify import (
    NearestClassCentroid,
    ProtocolResult,
    class_centroids,
    cluster_scores,
    confusion_text,
    evaluate_recognition,
    final_pose_features,
    kfold_recognition,
    precomputed_featurizer,
    recognition_table,
    seen_class_recognition,
    unseen_class_recognition,
)
from fpca.errors import InputError


def blobs(
    n_classes: int = 6, per_class: int = 5, n_features: int = 6, spread: float = 10.0, seed: int = 1
) -> tuple[np.ndarray, list[str]]:
    """Unit-variance Gaussian blobs around centres drawn with standard deviation `spread`."""
    rng = np.random.default_rng(seed)
    centres = rng.normal(0.0, spread, (n_classes, n_features))
    X = np.vstack([c + rng.normal(0.0, 1.0, (per_class, n_features)) for c in centres])
    return X, [f"class {c}" for c in range(n_classes) for _ in range(per_class)]


class RecordingFeaturizer:
    """Precomputed features that remember every (train, test) request and which rows were fitted on."""

    def __init__(self, X: np.ndarray) -> None:
        self.X = X
        self.calls: list[tuple[list[int], list[int]]] = []

    def __call__(self, train: Sequence[int], test: Sequence[int]) -> tuple[np.ndarray, np.ndarray]:
        self.calls.append((list(train), list(test)))
        # "fitting" = centring on the training mean: it may only look at the training rows
        mean = self.X[list(train)].mean(axis=0)
        return self.X[list(train)] - mean, self.X[list(test)] - mean


# ------------------------------------------------------------------------------------------------
# recognition


def test_separated_classes_are_recognised_perfectly_in_every_protocol() -> None:
    X, y = blobs(spread=10.0)
    seen, unseen, kfold = evaluate_recognition(X, y, seed=0)
    assert seen.accuracy_mean == 1.0 and seen.accuracy_std == 0.0
    assert unseen.accuracy_mean == 1.0
    assert kfold.accuracy_mean == 1.0
    assert all(a == 1.0 for a in seen.per_class_accuracy.values())


def test_overlapping_classes_are_recognised_less_well() -> None:
    X, y = blobs(spread=0.5)
    seen, _, kfold = evaluate_recognition(X, y, seed=0)
    # centres 0.5 sd apart in 6-D: clearly above chance (1/6) yet far from perfect
    assert 0.25 < seen.accuracy_mean < 0.8
    assert 0.2 < kfold.accuracy_mean < 0.8
    assert seen.accuracy_std > 0.0


def test_shuffled_labels_give_chance_level() -> None:
    # 40 trials per class so each shuffled class draws from every blob (few trials per class bias
    # held-out recognition below chance: the test trial is missing from its own class centroid)
    X, _ = blobs(n_classes=4, per_class=40, n_features=4)
    y = list(np.random.default_rng(7).permutation(np.repeat(np.arange(4), 40)))
    seen = seen_class_recognition(X, y, seed=0)
    kfold = kfold_recognition(X, y, seed=0)
    assert seen.accuracy_mean == pytest.approx(0.25, abs=0.08)
    assert kfold.accuracy_mean == pytest.approx(0.25, abs=0.1)


def test_protocols_are_deterministic_with_the_seed() -> None:
    X, y = blobs(spread=1.0)
    a = evaluate_recognition(X, y, seed=3)
    b = evaluate_recognition(X, y, seed=3)
    c = seen_class_recognition(X, y, seed=4)
    for ra, rb in zip(a, b, strict=True):
        assert ra.accuracies == rb.accuracies
        np.testing.assert_array_equal(ra.confusion, rb.confusion)
    assert c.accuracies != a[0].accuracies


def test_featurizer_fits_on_train_trials_only_and_never_sees_test_trials() -> None:
    X, y = blobs(n_classes=4, per_class=6)
    for protocol in (seen_class_recognition, kfold_recognition, unseen_class_recognition):
        rec = RecordingFeaturizer(X)
        result = protocol(rec, y, seed=0)
        assert result.accuracy_mean == 1.0
        tested: list[int] = []
        for train, test in rec.calls:
            assert not set(train) & set(test)
            assert len(set(train)) == len(train)
            tested += test
        if protocol is kfold_recognition:
            assert sorted(tested) == list(range(len(y)))  # every trial tested exactly once
        if protocol is unseen_class_recognition:
            held_out = [test for _, test in rec.calls if test]
            assert all(len({y[i] for i in test}) == 1 for test in held_out)
            assert sorted(tested) == list(range(len(y)))


def test_seen_class_split_keeps_3_of_5_trials_per_class_for_training() -> None:
    X, y = blobs(n_classes=5, per_class=5)
    rec = RecordingFeaturizer(X)
    seen_class_recognition(rec, y, repetitions=4, seed=0)
    assert len(rec.calls) == 4
    for train, test in rec.calls:
        assert [sum(y[i] == c for i in train) for c in dict.fromkeys(y)] == [3] * 5
        assert len(test) == 10


def test_confusion_matrix_counts_every_test_prediction() -> None:
    X, y = blobs(spread=1.0)
    seen, unseen, kfold = evaluate_recognition(X, y, seed=0, repetitions=7)
    assert seen.confusion.shape == (6, 6)
    assert seen.confusion.sum() == 7 * 6 * 2  # 7 repetitions x 6 classes x 2 test trials
    assert kfold.confusion.sum() == len(y)
    assert unseen.confusion.sum() == len(y)
    assert np.trace(unseen.confusion) == 0  # a held-out class is never among the training classes
    # accuracies are consistent with the confusion matrices
    assert np.trace(kfold.confusion) / len(y) == pytest.approx(
        np.average(kfold.accuracies, weights=[6] * 5), abs=1e-12
    )
    for i, c in enumerate(seen.classes):
        assert seen.per_class_accuracy[c] == seen.confusion[i, i] / seen.confusion[i].sum()


def test_kfold_uses_fewer_folds_when_a_class_is_small_and_says_so() -> None:
    X, y = blobs(n_classes=3, per_class=5)
    result = kfold_recognition(X, y)
    assert result.n_splits == 5 and len(result.accuracies) == 5
    assert "5 folds instead of 10" in result.note
    X, y = blobs(n_classes=3, per_class=12)
    result = kfold_recognition(X, y)
    assert result.n_splits == 10 and result.note == ""


def test_unseen_class_joins_the_group_of_its_neighbour_class() -> None:
    rng = np.random.default_rng(2)
    centres = {"A": (0, 0), "B": (30, 0), "C": (0, 30), "D": (30, 30), "E": (4, 0)}  # E sits next to A
    X = np.vstack([np.asarray(c, float) + rng.normal(0, 0.5, (6, 2)) for c in centres.values()])
    y = [name for name in centres for _ in range(6)]
    result = unseen_class_recognition(X, y, seed=0)
    assert result.per_class_accuracy["E"] == 1.0
    assert result.confusion[result.classes.index("E")].tolist() == [6, 0, 0, 0, 0]  # taken for A
    assert result.accuracy_mean == 1.0

    # if the held-out E trials were pushed next to B, they would join the wrong group: the score drops
    def misleading(train: Sequence[int], test: Sequence[int]) -> tuple[np.ndarray, np.ndarray]:
        X_test = X[list(test)]
        if test and y[test[0]] == "E":
            X_test = X_test + np.array([26.0, 0.0])
        return X[list(train)], X_test

    wrong = unseen_class_recognition(misleading, y, seed=0)
    assert wrong.per_class_accuracy["E"] == 0.0
    assert wrong.confusion[wrong.classes.index("E"), wrong.classes.index("B")] == 6
    assert wrong.per_class_accuracy["A"] == 1.0


def test_standardized_recognition_ignores_feature_scale() -> None:
    X, y = blobs(spread=2.0)
    scaled = X * np.array([1.0, 1e4, 1e-3, 1.0, 50.0, 1.0])
    a = seen_class_recognition(X, y, standardize=True)
    b = seen_class_recognition(scaled, y, standardize=True)
    assert a.accuracies == pytest.approx(b.accuracies, abs=1e-12)


def test_nearest_class_centroid_predicts_the_nearest_mean() -> None:
    X = np.array([[0.0, 0.0], [1.0, 2.0], [10.0, 0.0], [9.0, 2.0]])
    model = NearestClassCentroid().fit(X, ["left", "left", "right", "right"])
    np.testing.assert_allclose(model.centroids_, [[0.5, 1.0], [9.5, 1.0]])
    assert model.predict([[4.9, 100.0], [5.1, -100.0]]).tolist() == ["left", "right"]


def test_standardized_nearest_class_centroid_compares_z_scores() -> None:
    X = np.array([[0.0, 0.0], [1.0, 200.0], [10.0, 0.0], [9.0, 200.0]])
    model = NearestClassCentroid(standardize=True).fit(X, ["left", "left", "right", "right"])
    mean, std = X.mean(axis=0), X.std(axis=0)
    np.testing.assert_allclose(model[-1].centroids_, [(X[:2].mean(axis=0) - mean) / std,
                                                      (X[2:].mean(axis=0) - mean) / std])
    # 100 units of feature 1 are half its spread; 4 units of feature 0 nearly a whole one
    assert model.predict([[1.0, 0.0], [9.0, 200.0]]).tolist() == ["left", "right"]


def test_final_pose_baseline_fits_pca_on_train_trials_only() -> None:
    rng = np.random.default_rng(0)
    trials = [rng.normal(size=(int(rng.integers(10, 20)), 5)) for _ in range(12)]
    featurize = final_pose_features(trials, n_components=2)
    train, test = list(range(8)), [8, 9, 10, 11]
    X_train, X_test = featurize(train, test)
    poses = np.stack([t[-1] for t in trials])
    mean = poses[train].mean(axis=0)
    _, _, vt = np.linalg.svd(poses[train] - mean)
    np.testing.assert_allclose(np.abs(X_test), np.abs((poses[test] - mean) @ vt[:2].T), atol=1e-12)
    assert X_train.shape == (8, 2) and X_test.shape == (4, 2)
    # the test poses do not influence the fit: changing them leaves the train features alone
    trials[9] = trials[9] + 100.0
    np.testing.assert_allclose(final_pose_features(trials, 2)(train, test)[0], X_train, atol=1e-12)


def test_tables_and_json_render_every_protocol() -> None:
    X, y = blobs(spread=2.0)
    results = evaluate_recognition(X, y, seed=0)
    table = recognition_table({"fPC scores": results, "final pose PCA": results[0]})
    lines = table.splitlines()
    assert "seen class" in lines[0] and "unseen class" in lines[0] and "10-fold CV" in lines[0]
    assert lines[2].startswith("fPC scores") and "(5-fold)" in lines[2]
    assert f"{100 * results[0].accuracy_mean:.2f} ± {100 * results[0].accuracy_std:.2f} %" in lines[3]
    assert lines[3].rstrip().endswith("-")
    text = confusion_text(results[2])
    assert str(int(results[2].confusion.sum())) in text and "class 5" in text
    payload = json.loads(json.dumps([r.to_dict() for r in results]))
    assert payload[0]["protocol"] == "seen_class"
    assert np.array(payload[2]["confusion"]).sum() == len(y)


def test_bad_inputs_raise_input_errors_naming_the_field() -> None:
    X, y = blobs()
    with pytest.raises(InputError, match="feature rows") as err:
        seen_class_recognition(X[:-1], y)
    assert err.value.field == "features"
    with pytest.raises(InputError, match="at least 2 trials per class"):
        seen_class_recognition(X[:6], y[:6])  # "class 1" has one trial
    with pytest.raises(InputError, match="train rows"):
        kfold_recognition(lambda tr, te: (X[:1], X[list(te)]), y)
    with pytest.raises(InputError, match="non-finite"):
        cluster_scores(np.where(np.eye(30, 6) > 0, np.nan, X))
    with pytest.raises(InputError, match="at least 2 classes") as err:
        kfold_recognition(X[:5], y[:5])  # one class
    assert err.value.field == "labels"
    with pytest.raises(InputError, match="train_fraction") as err:
        seen_class_recognition(X, y, train_fraction=0.1)  # 3 training trials for 6 classes
    assert err.value.field == "train_fraction"
    with pytest.raises(InputError, match="repetitions") as err:
        seen_class_recognition(X, y, repetitions=0)
    assert err.value.field == "repetitions"
    with pytest.raises(InputError, match="n_components") as err:
        final_pose_features([X[:2]], n_components=7)
    assert err.value.field == "n_components"


# ------------------------------------------------------------------------------------------------
# k-means taxonomy


def test_hierarchy_links_every_group_to_one_parent_and_sizes_add_up() -> None:
    X, y = blobs(n_classes=7, per_class=5, spread=3.0)
    h = cluster_scores(X, class_labels=y)
    assert h.ks == tuple(range(2, 9))
    for k in h.ks:
        assert h.labels[k].shape == (35,) and set(h.labels[k].tolist()) == set(range(k))
        assert h.centroids[k].shape == (k, 6)
        assert sum(len(g) for g in h.groups(k)) == 35
        np.testing.assert_allclose(h.centroids[k], [X[g].mean(axis=0) for g in h.groups(k)])
    for prev, k in zip(h.ks, h.ks[1:], strict=False):
        table = h.contingency[k]
        assert table.shape == (prev, k) and table.sum() == 35
        np.testing.assert_array_equal(table.sum(axis=1), [len(g) for g in h.groups(prev)])
        np.testing.assert_array_equal(table.sum(axis=0), [len(g) for g in h.groups(k)])
        assert h.parents[k].shape == (k,)
        for child in range(k):
            parent = h.parents[k][child]
            assert table[parent, child] == table[:, child].max()
        # canonical numbering: children listed in parent order
        assert list(h.parents[k]) == sorted(h.parents[k])
    assert np.all(np.diff([h.inertia[k] for k in h.ks]) < 0)
    text = h.taxonomy_text()
    assert text.count("k = ") >= len(h.ks) and "class 0 x5" in text


def test_kmeans_recovers_separated_classes_and_is_deterministic() -> None:
    X, y = blobs(n_classes=5, per_class=6, spread=10.0)
    h = cluster_scores(X, ks=[5], class_labels=y, seed=0)
    assert all(len(counts) == 1 and max(counts.values()) == 6 for counts in h.class_counts(5))
    again = cluster_scores(X, ks=[5], class_labels=y, seed=0)
    np.testing.assert_array_equal(h.labels[5], again.labels[5])
    np.testing.assert_array_equal(h.assign(5, X), h.labels[5])
    shuffled = cluster_scores(X, ks=[5], seed=11)  # canonical numbering: independent of k-means' own
    np.testing.assert_array_equal(h.labels[5], shuffled.labels[5])


def test_class_centroids_are_class_means() -> None:
    X, y = blobs(n_classes=3, per_class=4)
    cents = class_centroids(X, y)
    assert list(cents) == ["class 0", "class 1", "class 2"]
    np.testing.assert_allclose(cents["class 1"], X[4:8].mean(axis=0))


def test_precomputed_featurizer_selects_rows() -> None:
    X, _ = blobs(n_classes=2, per_class=3)
    X_train, X_test = precomputed_featurizer(X)([0, 2], [5])
    np.testing.assert_array_equal(X_train, X[[0, 2]])
    np.testing.assert_array_equal(X_test, X[[5]])


# ------------------------------------------------------------------------------------------------
# labels in any order


def _interleaved(seed: int = 5) -> tuple[np.ndarray, list[str], dict[str, int]]:
    """Separated blobs of unequal sizes with shuffled trial order and class names whose sorted order is not
    their first-seen order (so a class index mixed up with a class code shows)."""
    rng = np.random.default_rng(seed)
    names, sizes = ["zeta", "alpha", "mu", "beta"], [9, 5, 12, 7]
    centres = rng.normal(0.0, 12.0, (4, 3))
    X = np.vstack([c + rng.normal(0.0, 1.0, (n, 3)) for c, n in zip(centres, sizes, strict=True)])
    y = [name for name, n in zip(names, sizes, strict=True) for _ in range(n)]
    order = rng.permutation(len(y))
    return X[order], [y[i] for i in order], dict(zip(names, sizes, strict=True))


def test_recognition_is_right_whatever_the_label_order() -> None:
    X, y, sizes = _interleaved()
    first_seen = list(dict.fromkeys(y))
    assert first_seen != sorted(first_seen) and first_seen != list(sizes)  # neither sorted nor as built
    seen, unseen, kfold = evaluate_recognition(X, y, seed=0)
    assert seen.accuracy_mean == 1.0 and kfold.accuracy_mean == 1.0
    assert seen.classes == kfold.classes == tuple(dict.fromkeys(y))
    # k-fold tests every trial once: each class's row of the confusion holds exactly its own trials, on the
    # diagonal
    for i, c in enumerate(kfold.classes):
        assert isinstance(c, str)
        assert kfold.confusion[i].sum() == sizes[c] == kfold.confusion[i, i], c
        assert kfold.per_class_accuracy[c] == 1.0
    assert unseen.confusion.sum() == len(y)
    for i, c in enumerate(unseen.classes):
        assert isinstance(c, str)
        assert unseen.confusion[i].sum() == sizes[c]


def test_renaming_and_reordering_classes_changes_nothing_but_the_names() -> None:
    X, y, _ = _interleaved()
    rename: dict[Hashable, str] = {"zeta": "a", "alpha": "b", "mu": "c", "beta": "d"}
    base = kfold_recognition(X, y, seed=1)
    renamed = kfold_recognition(X, [rename[c] for c in y], seed=1)
    assert renamed.accuracies == base.accuracies
    np.testing.assert_array_equal(renamed.confusion, base.confusion)
    assert renamed.classes == tuple(rename[c] for c in base.classes)
    # integer labels that are not 0..n-1 in first-seen order: the predictions are still mapped to the right class
    codes = {"zeta": 3, "alpha": 0, "mu": 2, "beta": 1}
    coded = seen_class_recognition(X, [codes[c] for c in y], seed=0)
    assert coded.accuracy_mean == 1.0
    assert coded.classes == tuple(codes[c] for c in dict.fromkeys(y))
    assert np.trace(coded.confusion) == coded.confusion.sum()


def test_final_pose_of_a_one_frame_trial_and_an_empty_trial() -> None:
    rng = np.random.default_rng(3)
    trials = [rng.normal(size=(1, 3)), *[rng.normal(size=(6, 3)) for _ in range(5)]]
    X_train, _ = final_pose_features(trials, n_components=2)(list(range(6)), [])
    assert X_train.shape == (6, 2)
    with pytest.raises(InputError, match=r"trial 1 must be 2-D \(n_frames, n_dof\), got shape \(0, 3\)"):
        final_pose_features([trials[1], np.zeros((0, 3))], n_components=1)
    with pytest.raises(InputError, match=r"trial 0 must be 2-D"):
        final_pose_features([np.zeros(3)], n_components=1)


def test_new_rows_are_assigned_in_the_standardised_space_the_groups_were_found_in() -> None:
    """Feature 0 separates two groups (units ~1); feature 1 is structureless noise 1000 times larger. Clustered
    on z-scores (``standardize``) the groups follow feature 0; raw distances would follow the noise instead."""
    rng = np.random.default_rng(8)
    X = np.column_stack([np.repeat([0.0, 10.0], 20) + rng.normal(0, 0.5, 40), rng.normal(0, 1000.0, 40)])
    h = cluster_scores(X, ks=[2], seed=0, standardize=True)
    truth = np.repeat([0, 1], 20)
    assert abs(np.corrcoef(h.labels[2], truth)[0, 1]) == pytest.approx(1.0)
    np.testing.assert_array_equal(h.assign(2, X), h.labels[2])


def test_taxonomy_counts_a_single_trial_in_the_singular() -> None:
    rng = np.random.default_rng(2)
    X = np.vstack([rng.normal(0, 0.1, (6, 2)), [[50.0, 50.0]]])  # one far-away trial forms a group of its own
    text = cluster_scores(X, ks=[2], seed=0).taxonomy_text()
    assert "[1 trial]" in text and "[6 trials]" in text


def test_taxonomy_names_the_parent_of_every_group_from_the_second_k_on() -> None:
    # 1-D clusters at 0 (3 trials), 10 (2) and 100 (2): k = 2 can only split off the far cluster, k = 3 then
    # splits the near pair; canonical numbering (parent, first trial) makes the listing knowable by hand
    X = np.array([[0.0], [0.1], [0.2], [10.0], [10.1], [100.0], [100.1]])
    lines = cluster_scores(X, ks=[2, 3], seed=0).taxonomy_text().splitlines()
    assert lines[1:3] == ["  group 0 [5 trials]", "  group 1 [2 trials]"]  # smallest k: no parent
    assert lines[4:] == [
        "  group 0 [3 trials] <- group 0 of k = 2 (3 of 3)",
        "  group 1 [2 trials] <- group 0 of k = 2 (2 of 2)",
        "  group 2 [2 trials] <- group 1 of k = 2 (2 of 2)",
    ]


def test_accuracy_std_is_the_sample_standard_deviation() -> None:
    # module docstring: ddof = 1; accuracies 0.5 and 1.0 deviate by 0.25 from their mean, so
    # sqrt((0.25**2 + 0.25**2) / (2 - 1)) = sqrt(0.125); a single split has std 0
    result = ProtocolResult("kfold", ("a", "b"), (0.5, 1.0), np.zeros((2, 2), np.int64), {}, 2)
    assert result.accuracy_std == pytest.approx(np.sqrt(0.125), abs=1e-12)
    assert ProtocolResult("kfold", ("a",), (0.5,), np.zeros((1, 1), np.int64), {}, 1).accuracy_std == 0.0


def test_unseen_class_takes_features_and_labels_by_name_and_options_by_keyword_only() -> None:
    # the signature is (features, labels, *, k, ...): features/labels may be named, options must be
    X, y = blobs(n_classes=3, per_class=3)
    by_name = unseen_class_recognition(features=X, labels=y, seed=0)
    assert by_name.accuracies == unseen_class_recognition(X, y, seed=0).accuracies
    with pytest.raises(TypeError):
        unseen_class_recognition(X, y, 2)  # type: ignore[call-arg]  # an option passed positionally, on purpose


def test_unseen_class_note_counts_stand_in_reference_groups_exactly() -> None:
    # three far-apart 1-D classes of 2 trials: at k_all = 3 every class is a reference group of its own,
    # so all 6 held-out trials need a stand-in; at k_all = 1 every reference group holds training trials
    X = np.array([[0.0], [0.1], [10.0], [10.1], [20.0], [20.1]])
    y = ["a", "a", "b", "b", "c", "c"]
    own = unseen_class_recognition(X, y, seed=0)
    assert own.note == ("k = 2 groups without the held-out class, k = 3 on all trials; 6 of 6 trials had a "
                        "reference group of their own class only and were compared via the nearest reference "
                        "group with training trials")
    shared = unseen_class_recognition(X, y, k_all=1, seed=0)
    assert shared.note == "k = 2 groups without the held-out class, k = 1 on all trials"


def test_featurizer_test_rows_of_the_wrong_count_or_width_are_input_errors() -> None:
    # _features must reject test features unless they have one row per test trial AND the training width
    X, y = blobs(n_classes=3, per_class=4)
    too_few_rows = lambda tr, te: (X[list(tr)], X[list(te)][:-1])  # noqa: E731
    too_narrow = lambda tr, te: (X[list(tr)], X[list(te)][:, :-1])  # noqa: E731
    for featurize in (too_few_rows, too_narrow):
        with pytest.raises(InputError, match="test features of shape") as err:
            kfold_recognition(featurize, y, n_splits=2)
        assert err.value.field == "X_test"
