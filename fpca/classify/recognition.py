"""Recognition of motions by the nearest class centroid in score space, and the thesis's protocols.

Thesis section 3.4 evaluates recognition three ways: seen class (3 of 5 trials per class train,
2 test: 99.05 +- 1.67 %), unseen class (leave one class out, does it join the group it would have
joined: 89.16 +- 2.42 %) and 10-fold cross-validation (97.24 +- 0.84 %), with confusion matrices; a
PCA-of-the-final-pose baseline did worse.

Features must be learned from the training trials of each split only (an FPCA fitted on all trials
leaks the test trials into the score space). Every protocol therefore takes a `Featurizer`, a callable
``featurize(train, test) -> (X_train, X_test)``; an array of features computed once is also accepted
(`precomputed_featurizer`).

Accuracies are fractions in [0, 1]; the standard deviation over splits is the sample one (ddof = 1;
0 for a single split).
"""

from __future__ import annotations

from collections.abc import Callable, Hashable, Mapping, Sequence
from dataclasses import dataclass

import numpy as np
from sklearn.model_selection import StratifiedKFold

from fpca.classify.kmeans import IntArray, check_features, fit_kmeans, standardization
from fpca.errors import InputError
from fpca.motion import FloatArray

Featurizer = Callable[[Sequence[int], Sequence[int]], tuple[FloatArray, FloatArray]]
"""``featurize(train, test) -> (X_train (n_train, n_features), X_test (n_test, n_features))``.

Learns whatever it needs (principal postures, FPCA, PCA) from the `train` trial indices only and
returns the features of the train and the test trials in the same space. `test` may be empty.
"""

SEEN_CLASS = "seen_class"
UNSEEN_CLASS = "unseen_class"
KFOLD = "kfold"


# ----------------------------------------------------------------------------------------------
# featurizers


def precomputed_featurizer(X: object) -> Featurizer:
    """A featurizer over features computed once for all trials: it only selects rows.

    Parameters
    ----------
    X : array, shape (n_trials, n_features)
    """
    feats = check_features(X)
    feats.setflags(write=False)

    def featurize(train: Sequence[int], test: Sequence[int]) -> tuple[FloatArray, FloatArray]:
        return feats[np.asarray(train, dtype=np.int64)], feats[np.asarray(test, dtype=np.int64)]

    return featurize


def final_pose_features(trials_data: Sequence[object], n_components: int = 3) -> Featurizer:
    """Baseline features: PCA scores of every trial's last frame, the PCA fitted on train trials only.

    Thesis section 3.3 clustered the final grasp poses by their first three PCs (over 85 % of the
    variance); it grouped the grasps worse than the fPC scores.

    Parameters
    ----------
    trials_data : sequence of arrays, each shape (n_frames, n_dof)
        Joint values of every trial (any unit, the same for all trials).
    n_components : int
        Number of principal components kept, at most min(n_train, n_dof).

    Returns
    -------
    Featurizer giving arrays of shape (n, n_components), in the units of the data.
    """
    poses = _final_poses(trials_data)
    if not 1 <= n_components <= poses.shape[1]:
        raise InputError(
            f"n_components = {n_components} must be between 1 and n_dof = {poses.shape[1]}", field="n_components"
        )

    def featurize(train: Sequence[int], test: Sequence[int]) -> tuple[FloatArray, FloatArray]:
        fit_poses = poses[np.asarray(train, dtype=np.int64)]
        if fit_poses.shape[0] < n_components:
            raise InputError(
                f"{fit_poses.shape[0]} training trials cannot give {n_components} principal components",
                field="n_components",
            )
        mean = fit_poses.mean(axis=0)
        _, _, vt = np.linalg.svd(fit_poses - mean, full_matrices=False)
        components = vt[:n_components]
        return (fit_poses - mean) @ components.T, (poses[np.asarray(test, dtype=np.int64)] - mean) @ components.T

    return featurize


def _final_poses(trials_data: Sequence[object]) -> FloatArray:
    poses = []
    for i, data in enumerate(trials_data):
        arr = np.asarray(data, dtype=np.float64)
        if arr.ndim != 2 or arr.shape[0] == 0:
            raise InputError(f"trial {i} must be 2-D (n_frames, n_dof), got shape {arr.shape}", field="trials_data")
        poses.append(arr[-1])
    if not poses:
        raise InputError("no trials given", field="trials_data")
    if len({p.shape[0] for p in poses}) != 1:
        raise InputError(f"trials have different DOF counts {sorted({p.shape[0] for p in poses})}",
                         field="trials_data")
    return check_features(np.stack(poses), "trials_data")


# ----------------------------------------------------------------------------------------------
# the classifier


class NearestClassCentroid:
    """Recognise a motion as the class whose mean score vector is nearest (Euclidean).

    Parameters
    ----------
    standardize : bool
        Z-score every feature with the training trials' mean and standard deviation first.

    Attributes (after ``fit``)
    --------------------------
    classes_ : tuple of labels, first-seen order
    centroids_ : array, shape (n_classes, n_features), in the (standardized) space compared
    mean_, scale_ : array, shape (n_features,), the z-scoring (zeros and ones when not standardized)
    """

    def __init__(self, standardize: bool = False) -> None:
        self.standardize = standardize

    def fit(self, X: object, y: Sequence[Hashable]) -> NearestClassCentroid:
        """Learn the class centroids from `X` (n_trials, n_features) with labels `y` (n_trials,)."""
        feats = check_features(X)
        labels = list(y)
        if len(labels) != feats.shape[0]:
            raise InputError(f"{len(labels)} labels for {feats.shape[0]} trials", field="y")
        if self.standardize:
            self.mean_, self.scale_ = standardization(feats)
        else:
            self.mean_, self.scale_ = np.zeros(feats.shape[1]), np.ones(feats.shape[1])
        z = (feats - self.mean_) / self.scale_
        self.classes_ = tuple(dict.fromkeys(labels))
        code = {c: i for i, c in enumerate(self.classes_)}
        idx = np.array([code[lab] for lab in labels])
        self.centroids_ = np.stack([z[idx == i].mean(axis=0) for i in range(len(self.classes_))])
        return self

    def predict_index(self, X: object) -> IntArray:
        """Index into ``classes_`` of the nearest centroid for each row of `X` (n, n_features)."""
        feats = check_features(X)
        if feats.shape[1] != self.centroids_.shape[1]:
            raise InputError(f"{feats.shape[1]} features given, fitted on {self.centroids_.shape[1]}", field="X")
        z = (feats - self.mean_) / self.scale_
        d2 = ((z[:, None, :] - self.centroids_[None, :, :]) ** 2).sum(axis=2)
        return np.argmin(d2, axis=1).astype(np.int64)

    def predict(self, X: object) -> list[Hashable]:
        """Predicted class label for each row of `X` (n, n_features)."""
        return [self.classes_[i] for i in self.predict_index(X)]


# ----------------------------------------------------------------------------------------------
# results


@dataclass(frozen=True, eq=False)
class ProtocolResult:
    """Outcome of one recognition protocol.

    Attributes
    ----------
    protocol : str
        ``"seen_class"``, ``"unseen_class"`` or ``"kfold"``.
    classes : tuple of labels, length n_classes
        Row/column order of `confusion`.
    accuracies : tuple of float
        Per repetition (seen class), per held-out class in class order (unseen class) or per fold.
    confusion : int array, shape (n_classes, n_classes)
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

    Per class of n_c trials, ``n_train = floor(train_fraction * n_c + 0.5)`` (round half up: 5 trials
    -> 3 train, 2 test as in the thesis), clipped so at least one trial trains and one tests. Classes
    need at least 2 trials.

    Parameters
    ----------
    features : array (n_trials, n_features) or Featurizer
    labels : sequence of length n_trials
    repetitions : int
        Number of random splits (a ``numpy.random.default_rng(seed)`` draws them all).
    """
    featurize, y, classes = _prepare(features, labels)
    if repetitions < 1:
        raise InputError(f"repetitions must be at least 1, got {repetitions}", field="repetitions")
    if not 0.0 < train_fraction < 1.0:
        raise InputError(f"train_fraction must be in (0, 1), got {train_fraction}", field="train_fraction")
    _require_per_class(y, classes, 2, "the seen-class protocol")
    rng = np.random.default_rng(seed)
    splits = [_stratified_split(y, len(classes), train_fraction, rng) for _ in range(repetitions)]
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
    if n_classes < 2:
        raise InputError("leaving one class out needs at least 2 classes", field="labels")
    k_loo = n_classes - 1 if k is None else k
    k_ref = n_classes if k_all is None else k_all
    all_idx = np.arange(y.size)
    X_all, _ = _features(featurize, all_idx, all_idx[:0])
    Z_all = _zscored(X_all, X_all, standardize)[0]
    ref = fit_kmeans(Z_all, k_ref, n_init=n_init, seed=seed)
    ref_labels = np.asarray(ref.labels_, dtype=np.int64)

    confusion = np.zeros((n_classes, n_classes), dtype=np.int64)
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
        for group, ref_group in zip(joined, reference, strict=True):
            partners = train[ref_labels[train] == ref_group]
            right += int(group == _majority(loo_group[partners], k_loo))
            confusion[c, _majority(y[train[loo.labels_ == group]], n_classes)] += 1
        scores.append(right / test.size)
    note = f"k = {k_loo} groups without the held-out class, k = {k_ref} on all trials"
    if stand_ins:
        note += (f"; {stand_ins} of {y.size} trials had a reference group of their own class only and were "
                 "compared via the nearest reference group with training trials")
    return ProtocolResult(
        protocol=UNSEEN_CLASS,
        classes=classes,
        accuracies=tuple(scores),
        confusion=_frozen(confusion),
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
# text rendering

_COLUMNS = ((SEEN_CLASS, "seen class"), (UNSEEN_CLASS, "unseen class"), (KFOLD, "10-fold CV"))


def recognition_table(results: Mapping[str, ProtocolResult | Sequence[ProtocolResult]]) -> str:
    """A table: one row per method/features, columns seen class, unseen class, 10-fold CV (mean +- std %).

    Parameters
    ----------
    results : dict name -> ProtocolResult or sequence of them
        Each result goes into the column of its ``protocol``; a missing protocol shows as "-". A
        cross-validation with fewer than 10 folds is marked with its fold count.
    """
    rows = [["features / method"] + [title for _, title in _COLUMNS]]
    for name, value in results.items():
        by_protocol = {r.protocol: r for r in ([value] if isinstance(value, ProtocolResult) else value)}
        row = [name]
        for protocol, _ in _COLUMNS:
            r = by_protocol.get(protocol)
            cell = "-" if r is None else f"{100 * r.accuracy_mean:.2f} ± {100 * r.accuracy_std:.2f} %"
            if r is not None and protocol == KFOLD and r.n_splits != 10:
                cell += f" ({r.n_splits}-fold)"
            row.append(cell)
        rows.append(row)
    widths = [max(len(row[j]) for row in rows) for j in range(len(rows[0]))]
    lines = ["  ".join(cell.ljust(w) for cell, w in zip(row, widths, strict=True)).rstrip() for row in rows]
    lines.insert(1, "  ".join("-" * w for w in widths))
    return "\n".join(lines)


def confusion_text(result: ProtocolResult) -> str:
    """The summed confusion matrix with numbered classes (rows true, columns as in ``confusion``)."""
    n = len(result.classes)
    columns = "class the joined group holds" if result.protocol == UNSEEN_CLASS else "predicted class"
    head = (f"{result.protocol}: rows true class, columns {columns}; summed over {result.n_splits} splits, "
            f"{int(result.confusion.sum())} predictions")
    names = [f"{i:>2} {c}" for i, c in enumerate(result.classes)]
    name_w = max(len(s) for s in names)
    cell_w = max(3, len(str(int(result.confusion.max(initial=0)))) + 1, len(str(n - 1)) + 1)
    lines = [head, " " * name_w + "".join(f"{j:>{cell_w}}" for j in range(n)) + "   acc"]
    for i in range(n):
        row = "".join(f"{int(v):>{cell_w}}" for v in result.confusion[i])
        acc = result.per_class_accuracy[result.classes[i]]
        lines.append(f"{names[i]:<{name_w}}{row}  {100 * acc:5.1f}%")
    return "\n".join(lines)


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
    mean, scale = standardization(X_train)
    return (X_train - mean) / scale, (X_test - mean) / scale


def _stratified_split(
    y: IntArray, n_classes: int, train_fraction: float, rng: np.random.Generator
) -> tuple[IntArray, IntArray]:
    train, test = [], []
    for c in range(n_classes):
        members = rng.permutation(np.flatnonzero(y == c))
        n_train = min(max(int(np.floor(train_fraction * members.size + 0.5)), 1), members.size - 1)
        train.append(members[:n_train])
        test.append(members[n_train:])
    return np.sort(np.concatenate(train)), np.sort(np.concatenate(test))


def _evaluate_splits(
    protocol: str,
    featurize: Featurizer,
    y: IntArray,
    classes: tuple[Hashable, ...],
    splits: Sequence[tuple[IntArray, IntArray]],
    standardize: bool,
    note: str,
) -> ProtocolResult:
    n_classes = len(classes)
    confusion = np.zeros((n_classes, n_classes), dtype=np.int64)
    accuracies = []
    for train, test in splits:
        X_train, X_test = _features(featurize, train, test)
        model = NearestClassCentroid(standardize=standardize).fit(X_train, y[train].tolist())
        # the model's classes are the codes in first-seen order of the training labels: map back
        predicted = np.asarray(model.classes_, dtype=np.int64)[model.predict_index(X_test)]
        np.add.at(confusion, (y[test], predicted), 1)
        accuracies.append(float(np.mean(predicted == y[test])))
    return ProtocolResult(
        protocol=protocol,
        classes=classes,
        accuracies=tuple(accuracies),
        confusion=_frozen(confusion),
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


def _require_per_class(y: IntArray, classes: tuple[Hashable, ...], minimum: int, what: str) -> None:
    counts = np.bincount(y, minlength=len(classes))
    for c, count in zip(classes, counts, strict=True):
        if count < minimum:
            raise InputError(f"{what} needs at least {minimum} trials per class; class {c!r} has {count}",
                             field="labels")


def _frozen(a: IntArray) -> IntArray:
    a = np.array(a, copy=True)
    a.setflags(write=False)
    return a
