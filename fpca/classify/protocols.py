"""Recognition of motions by the nearest class centroid in score space, under the thesis's protocols.

Thesis section 3.4 evaluates recognition three ways: seen class (3 of 5 trials per class train,
2 test: 99.05 +- 1.67 %), unseen class (leave one class out, does it join the group it would have
joined: 89.16 +- 2.42 %) and 10-fold cross-validation (97.24 +- 0.84 %), with confusion matrices; a
PCA-of-the-final-pose baseline did worse.

The pieces are scikit-learn's: ``NearestCentroid`` recognises (after ``StandardScaler`` when
standardized), ``StratifiedShuffleSplit`` and ``StratifiedKFold`` split, ``confusion_matrix`` counts,
``KMeans`` groups (unseen class). What is ours is the protocol: features learned per split by a
`Featurizer` (``fpca.classify.features``) and the unseen-class score.

Accuracies are fractions in [0, 1]; the standard deviation over splits is the sample one (ddof = 1;
0 for a single split).
"""

from __future__ import annotations

from collections.abc import Hashable, Mapping, Sequence
from dataclasses import dataclass

import numpy as np
from sklearn.metrics import confusion_matrix
from sklearn.model_selection import StratifiedKFold, StratifiedShuffleSplit
from sklearn.neighbors import NearestCentroid
from sklearn.pipeline import Pipeline, make_pipeline
from sklearn.preprocessing import StandardScaler

from fpca.arrays import FloatArray, IntArray, read_only
from fpca.classify.features import Featurizer, check_features, precomputed_featurizer
from fpca.classify.kmeans import fit_kmeans
from fpca.errors import InputError

SEEN_CLASS = "seen_class"
UNSEEN_CLASS = "unseen_class"
KFOLD = "kfold"


def NearestClassCentroid(*, standardize: bool = False) -> NearestCentroid | Pipeline:  # the name it had as a class
    """The recogniser: scikit-learn's ``NearestCentroid`` (Euclidean, uniform priors, no shrinkage).

    A trial is recognised as the class whose mean feature vector is nearest. With `standardize`,
    every feature is first z-scored with the training trials' mean and population standard
    deviation (``StandardScaler``; a constant feature keeps scale 1), so scores of different
    magnitude weigh equally.

    Returns
    -------
    An unfitted ``NearestCentroid``, or a ``Pipeline(StandardScaler, NearestCentroid)``; after
    ``fit(X, y)`` the centroids are ``centroids_`` of the ``NearestCentroid`` step (in z-scores when
    standardized) and ``classes_`` the sorted labels.

    Examples
    --------
    >>> model = NearestClassCentroid().fit([[0.0], [1.0], [10.0], [11.0]], ["a", "a", "b", "b"])
    >>> model.predict([[4.0], [7.0]]).tolist()
    ['a', 'b']
    """
    recogniser = NearestCentroid()
    return make_pipeline(StandardScaler(), recogniser) if standardize else recogniser


@dataclass(frozen=True, eq=False)
class ProtocolResult:
    """Outcome of one recognition protocol.

    Attributes
    ----------
    protocol : str
        ``"seen_class"``, ``"unseen_class"`` or ``"kfold"``.
    classes : tuple of labels, length n_classes
        Row/column order of `confusion`: first-seen order of the labels.
    accuracies : tuple of float
        Per repetition (seen class), per held-out class in class order (unseen class) or per fold.
    confusion : int array, shape (n_classes, n_classes), read-only
        Summed over all splits; rows true class, columns predicted class. For the unseen-class
        protocol the column is the class holding the majority of the training trials of the group the
        trial joined (the diagonal is then empty by construction).
    per_class_accuracy : dict label -> float
    n_splits : int
    note : str
        How the protocol was run where it departs from its defaults (e.g. fewer folds).
    """

    protocol: str
    classes: tuple[Hashable, ...]
    accuracies: tuple[float, ...]
    confusion: IntArray
    per_class_accuracy: Mapping[Hashable, float]
    n_splits: int
    note: str = ""

    @property
    def accuracy_mean(self) -> float:
        return float(np.mean(self.accuracies))

    @property
    def accuracy_std(self) -> float:
        return float(np.std(self.accuracies, ddof=1)) if len(self.accuracies) > 1 else 0.0

    def to_dict(self) -> dict[str, object]:
        """JSON-ready: plain lists, floats and string keys."""
        return {
            "protocol": self.protocol,
            "classes": [str(c) for c in self.classes],
            "accuracy_mean": self.accuracy_mean,
            "accuracy_std": self.accuracy_std,
            "accuracies": [float(a) for a in self.accuracies],
            "confusion": self.confusion.tolist(),
            "per_class_accuracy": {str(c): float(a) for c, a in self.per_class_accuracy.items()},
            "n_splits": self.n_splits,
            "note": self.note,
        }


# ----------------------------------------------------------------------------------------------
# protocols


def seen_class_recognition(
    features: FloatArray | Featurizer,
    labels: Sequence[Hashable],
    *,
    repetitions: int = 20,
    train_fraction: float = 0.6,
    seed: int = 0,
    standardize: bool = False,
) -> ProtocolResult:
    """Train on part of every class's trials, recognise the rest; repeat with fresh random splits.

    The splits are scikit-learn's ``StratifiedShuffleSplit(n_splits=repetitions,
    train_size=train_fraction, random_state=seed)``: ``floor(train_fraction * n_trials)`` trials
    train, shared out over the classes in proportion to their sizes (5 trials per class at 0.6 -> 3
    train, 2 test, as in the thesis); a rounding remainder goes to randomly chosen classes. Classes
    need at least 2 trials; a class may miss from the test trials of a split when it is tiny.

    Parameters
    ----------
    features : array (n_trials, n_features) or Featurizer
    labels : sequence of length n_trials
    repetitions : int
        Number of random splits.
    train_fraction : float in (0, 1)
    seed : int
        Random state of the splits.
    standardize : bool
        Z-score the features with the training trials of each split (see `NearestClassCentroid`).
    """
    featurize, y, classes = _prepare(features, labels)
    if repetitions < 1:
        raise InputError(f"repetitions must be at least 1, got {repetitions}", field="repetitions")
    if not 0.0 < train_fraction < 1.0:
        raise InputError(f"train_fraction must be in (0, 1), got {train_fraction}", field="train_fraction")
    _require_classes(classes, "the seen-class protocol")
    _require_per_class(y, classes, 2, "the seen-class protocol")
    cv = StratifiedShuffleSplit(n_splits=repetitions, train_size=train_fraction, random_state=seed)
    try:
        splits = [(np.sort(tr), np.sort(te)) for tr, te in cv.split(np.zeros((y.size, 1)), y)]
    except ValueError as exc:  # fewer train or test trials than classes
        raise InputError(f"train_fraction = {train_fraction} cannot split {y.size} trials of {len(classes)} "
                         f"classes: {exc}", field="train_fraction") from None
    return _evaluate_splits(SEEN_CLASS, featurize, y, classes, splits, standardize, note="")


def kfold_recognition(
    features: FloatArray | Featurizer,
    labels: Sequence[Hashable],
    *,
    n_splits: int = 10,
    seed: int = 0,
    standardize: bool = False,
) -> ProtocolResult:
    """Stratified k-fold cross-validation (scikit-learn ``StratifiedKFold``, shuffled with `seed`).

    When the smallest class has fewer trials than `n_splits`, ``min(n_splits, smallest class count)``
    folds are used and the result's ``note`` says so (every fold then tests every class).
    """
    featurize, y, classes = _prepare(features, labels)
    if n_splits < 2:
        raise InputError(f"n_splits must be at least 2, got {n_splits}", field="n_splits")
    _require_classes(classes, "cross-validation")
    smallest = int(np.bincount(y, minlength=len(classes)).min())
    if smallest < 2:
        raise InputError(f"cross-validation needs at least 2 trials per class; the smallest has {smallest}",
                         field="labels")
    folds = min(n_splits, smallest)
    note = "" if folds == n_splits else (
        f"{folds} folds instead of {n_splits}: the smallest class has only {smallest} trials"
    )
    cv = StratifiedKFold(n_splits=folds, shuffle=True, random_state=seed)
    splits = [(np.asarray(tr), np.asarray(te)) for tr, te in cv.split(np.zeros((y.size, 1)), y)]
    return _evaluate_splits(KFOLD, featurize, y, classes, splits, standardize, note=note)


def unseen_class_recognition(
    features: FloatArray | Featurizer,
    labels: Sequence[Hashable],
    *,
    k: int | None = None,
    k_all: int | None = None,
    n_init: int = 10,
    seed: int = 0,
    standardize: bool = False,
) -> ProtocolResult:
    """Leave one class out: does a new kind of motion join the group it would have joined?

    Reference: k-means with ``k_all`` groups (default: the number of classes) on the features of all
    trials (``featurize(all, [])``). For each class c in turn, k-means with `k` groups (default: the
    number of classes - 1) is fitted on the features of the other classes' trials (learned from them
    alone), and every trial of c is assigned to its nearest group there.

    Score of a held-out trial i: its *partners* are the training trials that share i's reference
    group; i is right if it joins the leave-one-out group holding the majority of its partners (ties
    to the lower group number). If no training trial shares i's reference group (class c formed a
    group of its own when it was seen), the reference group nearest to i among those holding training
    trials stands in: the group i would join were its own missing. The score of class c is the
    fraction of its trials that are right; the partners are trial indices, so the comparison does not
    depend on the two clusterings living in different feature spaces.

    The confusion matrix counts, per held-out class (row), the class holding the majority of the
    training trials in the joined group (column): which known class a new motion is taken for.
    """
    featurize, y, classes = _prepare(features, labels)
    n_classes = len(classes)
    _require_classes(classes, "leaving one class out")
    k_loo = n_classes - 1 if k is None else k
    k_ref = n_classes if k_all is None else k_all
    all_idx = np.arange(y.size)
    X_all, _ = _features(featurize, all_idx, all_idx[:0])
    Z_all = _zscored(X_all, X_all, standardize)[0]
    ref = fit_kmeans(Z_all, k_ref, n_init=n_init, seed=seed)
    ref_labels = np.asarray(ref.labels_, dtype=np.int64)

    taken_for = np.empty(y.size, dtype=np.int64)  # the known class each trial is taken for when held out
    scores: list[float] = []
    stand_ins = 0
    for c in range(n_classes):
        test, train = np.flatnonzero(y == c), np.flatnonzero(y != c)
        if k_loo > train.size:
            raise InputError(f"k = {k_loo} groups but only {train.size} training trials without class "
                             f"{classes[c]!r}", field="k")
        X_train, X_test = _features(featurize, train, test)
        Z_train, Z_test = _zscored(X_train, X_test, standardize)
        loo = fit_kmeans(Z_train, k_loo, n_init=n_init, seed=seed)
        loo_group = np.full(y.size, -1, dtype=np.int64)
        loo_group[train] = loo.labels_
        joined = np.asarray(loo.predict(Z_test), dtype=np.int64)
        reference, n_stand_in = _reference_groups(Z_all, ref.cluster_centers_, ref_labels, train, test)
        stand_ins += n_stand_in
        right = 0
        for trial, group, ref_group in zip(test, joined, reference, strict=True):
            partners = train[ref_labels[train] == ref_group]
            right += int(group == _majority(loo_group[partners], k_loo))
            taken_for[trial] = _majority(y[train[loo.labels_ == group]], n_classes)
        scores.append(right / test.size)
    note = f"k = {k_loo} groups without the held-out class, k = {k_ref} on all trials"
    if stand_ins:
        note += (f"; {stand_ins} of {y.size} trials had a reference group of their own class only and were "
                 "compared via the nearest reference group with training trials")
    return ProtocolResult(
        protocol=UNSEEN_CLASS,
        classes=classes,
        accuracies=tuple(scores),
        confusion=read_only(confusion_matrix(y, taken_for, labels=np.arange(n_classes)), np.int64),
        per_class_accuracy=dict(zip(classes, scores, strict=True)),
        n_splits=n_classes,
        note=note,
    )


def evaluate_recognition(
    features: FloatArray | Featurizer,
    labels: Sequence[Hashable],
    *,
    seed: int = 0,
    standardize: bool = False,
    repetitions: int = 20,
    n_splits: int = 10,
    k: int | None = None,
    n_init: int = 10,
) -> tuple[ProtocolResult, ProtocolResult, ProtocolResult]:
    """All three protocols with one seed: (seen class, unseen class, k-fold)."""
    return (
        seen_class_recognition(features, labels, repetitions=repetitions, seed=seed, standardize=standardize),
        unseen_class_recognition(features, labels, k=k, n_init=n_init, seed=seed, standardize=standardize),
        kfold_recognition(features, labels, n_splits=n_splits, seed=seed, standardize=standardize),
    )


# ----------------------------------------------------------------------------------------------
# internals


def _prepare(
    features: FloatArray | Featurizer, labels: Sequence[Hashable]
) -> tuple[Featurizer, IntArray, tuple[Hashable, ...]]:
    """The featurizer, labels coded 0..n_classes-1 and the class order (first seen)."""
    names = list(labels)
    if not names:
        raise InputError("no labels given", field="labels")
    classes = tuple(dict.fromkeys(names))
    code = {c: i for i, c in enumerate(classes)}
    y = np.array([code[c] for c in names], dtype=np.int64)
    if callable(features):
        return features, y, classes
    feats = check_features(features, "features")
    if feats.shape[0] != y.size:
        raise InputError(f"{feats.shape[0]} feature rows for {y.size} labels", field="features")
    return precomputed_featurizer(feats), y, classes


def _features(featurize: Featurizer, train: IntArray, test: IntArray) -> tuple[FloatArray, FloatArray]:
    """Call the featurizer and check it returned one row per trial, in one space."""
    X_train, X_test = featurize([int(i) for i in train], [int(i) for i in test])
    X_train = check_features(X_train, "X_train")
    X_test = np.asarray(X_test, dtype=np.float64)
    if X_train.shape[0] != train.size:
        raise InputError(f"featurizer returned {X_train.shape[0]} train rows for {train.size} trials",
                         field="X_train")
    if test.size and (X_test.ndim != 2 or X_test.shape[0] != test.size or X_test.shape[1] != X_train.shape[1]):
        raise InputError(f"featurizer returned test features of shape {X_test.shape} for {test.size} trials "
                         f"and {X_train.shape[1]} features", field="X_test")
    if test.size:
        X_test = check_features(X_test, "X_test")
    return X_train, X_test


def _zscored(X_train: FloatArray, X_test: FloatArray, standardize: bool) -> tuple[FloatArray, FloatArray]:
    if not standardize:
        return X_train, X_test
    scaler = StandardScaler().fit(X_train)
    return scaler.transform(X_train), (scaler.transform(X_test) if X_test.shape[0] else X_test)


def _evaluate_splits(
    protocol: str,
    featurize: Featurizer,
    y: IntArray,
    classes: tuple[Hashable, ...],
    splits: Sequence[tuple[IntArray, IntArray]],
    standardize: bool,
    note: str,
) -> ProtocolResult:
    codes = np.arange(len(classes))
    confusion = np.zeros((codes.size, codes.size), dtype=np.int64)
    accuracies = []
    for train, test in splits:
        X_train, X_test = _features(featurize, train, test)
        model = NearestClassCentroid(standardize=standardize).fit(X_train, y[train])
        predicted = model.predict(X_test)
        confusion += confusion_matrix(y[test], predicted, labels=codes)
        accuracies.append(float(np.mean(predicted == y[test])))
    return ProtocolResult(
        protocol=protocol,
        classes=classes,
        accuracies=tuple(accuracies),
        confusion=read_only(confusion),
        per_class_accuracy=_per_class_accuracy(confusion, classes),
        n_splits=len(splits),
        note=note,
    )


def _reference_groups(
    Z_all: FloatArray, centers: FloatArray, ref_labels: IntArray, train: IntArray, test: IntArray
) -> tuple[IntArray, int]:
    """Reference group of each held-out trial, standing in the nearest one with training trials if needed."""
    with_train = np.unique(ref_labels[train])
    reference = ref_labels[test].copy()
    own_only = ~np.isin(reference, with_train)
    if own_only.any():
        d2 = ((Z_all[test[own_only], None, :] - centers[None, with_train, :]) ** 2).sum(axis=2)
        reference[own_only] = with_train[np.argmin(d2, axis=1)]
    return reference, int(own_only.sum())


def _majority(values: IntArray, n_values: int) -> int:
    return int(np.argmax(np.bincount(values, minlength=n_values)))


def _per_class_accuracy(confusion: IntArray, classes: tuple[Hashable, ...]) -> dict[Hashable, float]:
    totals = confusion.sum(axis=1)
    return {c: float(confusion[i, i] / totals[i]) if totals[i] else float("nan") for i, c in enumerate(classes)}


def _require_classes(classes: tuple[Hashable, ...], what: str) -> None:
    if len(classes) < 2:
        raise InputError(f"{what} needs at least 2 classes, got {len(classes)}", field="labels")


def _require_per_class(y: IntArray, classes: tuple[Hashable, ...], minimum: int, what: str) -> None:
    counts = np.bincount(y, minlength=len(classes))
    for c, count in zip(classes, counts, strict=True):
        if count < minimum:
            raise InputError(f"{what} needs at least {minimum} trials per class; class {c!r} has {count}",
                             field="labels")
