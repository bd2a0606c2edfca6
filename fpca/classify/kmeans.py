"""K-means groups of motions in functional-PC score space, and how the groups split as k grows.

Thesis section 3.3: k-means on the fPC scores (a few per principal posture, concatenated) for k = 2..8
gives a grasp taxonomy; following every group from k to k+1 shows which groups split off (Table 3.3,
Figure 3.10). The features are generic: any (n_trials, n_features) matrix works.
"""

from __future__ import annotations

from collections import Counter
from collections.abc import Hashable, Iterable, Mapping, Sequence
from dataclasses import dataclass

import numpy as np
from sklearn.cluster import KMeans
from sklearn.preprocessing import StandardScaler

from fpca.arrays import FloatArray, IntArray, read_only
from fpca.classify.features import check_features
from fpca.errors import InputError


def fit_kmeans(X: FloatArray, k: int, *, n_init: int = 10, seed: int = 0) -> KMeans:
    """Scikit-learn k-means (k-means++ seeding, `n_init` restarts, fixed seed) fitted to `X`.

    Parameters
    ----------
    X : array, shape (n_trials, n_features)
    k : int, 1 <= k <= n_trials
    """
    if not 1 <= k <= X.shape[0]:
        raise InputError(f"k = {k} groups need 1 <= k <= n_trials = {X.shape[0]}", field="k")
    if n_init < 1:
        raise InputError(f"n_init must be at least 1, got {n_init}", field="n_init")
    return KMeans(n_clusters=k, init="k-means++", n_init=n_init, random_state=seed).fit(X)


def class_centroids(X: object, labels: Sequence[Hashable]) -> dict[Hashable, FloatArray]:
    """Mean feature vector of every class: the "standard" motion of the class in score space.

    Parameters
    ----------
    X : array, shape (n_trials, n_features)
    labels : sequence of length n_trials

    Returns
    -------
    dict label -> array, shape (n_features,), in first-seen label order.
    """
    feats = check_features(X)
    y = _check_labels(labels, feats.shape[0])
    return {c: feats[[i for i, lab in enumerate(y) if lab == c]].mean(axis=0) for c in dict.fromkeys(y)}


@dataclass(frozen=True, eq=False)
class KMeansHierarchy:
    """K-means groups of the same trials for several k, and which group each group came from.

    Group numbers are canonical, not k-means' arbitrary ones: at the smallest k groups are ordered by
    their first member trial; at every later k, by their parent group, then by first member trial. So
    the children of group 0 come first and the listing reads like a taxonomy tree.

    Attributes
    ----------
    ks : tuple of int, ascending
    labels : dict k -> int array, shape (n_trials,)
        Group of every trial.
    centroids : dict k -> array, shape (k, n_features)
        Mean of each group's members, in the units of the input features (also when standardized).
    inertia : dict k -> float
        K-means objective (sum of squared distances to the centroids) in the clustered space, i.e. in
        z-scores when ``standardized``.
    parents : dict k -> int array, shape (k,)
        For every k but the smallest: the group at the previous k in `ks` holding the majority of each
        group's trials (ties to the lower group number; -1 for an empty group).
    contingency : dict k -> int array, shape (k_previous, k)
        ``contingency[k][i, j]`` counts trials in group i at the previous k and group j at k.
    class_labels : tuple or None, length n_trials
        Known class of every trial, used to describe the groups; None when not given.
    standardized : bool
        Whether k-means ran on z-scored features.
    feature_mean, feature_scale : array, shape (n_features,)
        The z-scoring used (zeros and ones when not standardized).
    """

    ks: tuple[int, ...]
    labels: Mapping[int, IntArray]
    centroids: Mapping[int, FloatArray]
    inertia: Mapping[int, float]
    parents: Mapping[int, IntArray]
    contingency: Mapping[int, IntArray]
    class_labels: tuple[Hashable, ...] | None
    standardized: bool
    feature_mean: FloatArray
    feature_scale: FloatArray

    @property
    def n_trials(self) -> int:
        return int(self.labels[self.ks[0]].shape[0])

    def groups(self, k: int) -> list[IntArray]:
        """Member trial indices of every group at `k`, in group order."""
        lab = self.labels[self._check_k(k)]
        return [np.flatnonzero(lab == g) for g in range(k)]

    def class_counts(self, k: int) -> list[Counter[Hashable]]:
        """Per group at `k`: how many trials of each class it holds (needs `class_labels`)."""
        if self.class_labels is None:
            raise InputError("class labels were not given to cluster_scores", field="class_labels")
        names = self.class_labels
        return [Counter(names[i] for i in members) for members in self.groups(k)]

    def assign(self, k: int, X: object) -> IntArray:
        """Nearest group at `k` (Euclidean, in the clustered space) for new feature rows.

        Parameters
        ----------
        X : array, shape (n_new, n_features)

        Returns
        -------
        int array, shape (n_new,)
        """
        feats = check_features(X)
        centroids = self.centroids[self._check_k(k)]
        if feats.shape[1] != centroids.shape[1]:
            raise InputError(f"{feats.shape[1]} features given, the groups have {centroids.shape[1]}", field="X")
        z = (feats - self.feature_mean) / self.feature_scale
        zc = (centroids - self.feature_mean) / self.feature_scale
        d2 = ((z[:, None, :] - zc[None, :, :]) ** 2).sum(axis=2)
        nearest: IntArray = np.argmin(d2, axis=1).astype(np.int64)
        return nearest

    def taxonomy_text(self) -> str:
        """The groups for every k with their member classes counted, as a plain-text taxonomy."""
        lines: list[str] = []
        for pos, k in enumerate(self.ks):
            lines.append(f"k = {k}  (inertia {self.inertia[k]:.4g})")
            members = self.groups(k)
            counts = self.class_counts(k) if self.class_labels is not None else None
            for g in range(k):
                origin = ""
                if pos > 0:
                    parent = int(self.parents[k][g])
                    if parent >= 0:
                        share = int(self.contingency[k][parent, g])
                        origin = f" <- group {parent} of k = {self.ks[pos - 1]} ({share} of {members[g].size})"
                desc = "" if counts is None else ": " + _describe_counts(counts[g])
                size = members[g].size
                lines.append(f"  group {g} [{size} trial{'' if size == 1 else 's'}]{origin}{desc}")
        return "\n".join(lines)

    def _check_k(self, k: int) -> int:
        if k not in self.labels:
            raise InputError(f"k = {k} was not clustered; available: {list(self.ks)}", field="k")
        return k


def cluster_scores(
    X: object,
    ks: Iterable[int] = range(2, 9),
    n_init: int = 10,
    seed: int = 0,
    standardize: bool = False,
    class_labels: Sequence[Hashable] | None = None,
) -> KMeansHierarchy:
    """K-means of the trials' score vectors for every k in `ks`, linked into a hierarchy.

    Parameters
    ----------
    X : array, shape (n_trials, n_features)
        One feature vector per trial, e.g. the first few fPC scores of every principal posture,
        concatenated (units of the scores).
    ks : iterable of int
        Numbers of groups (thesis: 2..8); sorted and de-duplicated; each at most n_trials.
    n_init : int
        K-means++ restarts per k; the best (lowest inertia) is kept.
    seed : int
        Random state of every k-means run: the same inputs give the same groups.
    standardize : bool
        Z-score every feature (over all trials) before clustering, so scores of different
        magnitude weigh equally.
    class_labels : sequence of length n_trials, optional
        Known classes, used only to describe the groups (``taxonomy_text``, ``class_counts``).
    """
    feats = check_features(X)
    n = feats.shape[0]
    k_list = sorted({int(k) for k in ks})
    if not k_list:
        raise InputError("no k given", field="ks")
    for k in k_list:
        if not 1 <= k <= n:
            raise InputError(f"k = {k} groups need 1 <= k <= n_trials = {n}", field="ks")
    names = None if class_labels is None else tuple(_check_labels(class_labels, n))
    if standardize:  # population standard deviation; a constant feature keeps scale 1
        scaler = StandardScaler().fit(feats)
        mean, scale = scaler.mean_, scaler.scale_
    else:
        mean, scale = np.zeros(feats.shape[1]), np.ones(feats.shape[1])
    z = (feats - mean) / scale

    labels: dict[int, IntArray] = {}
    centroids: dict[int, FloatArray] = {}
    inertia: dict[int, float] = {}
    parents: dict[int, IntArray] = {}
    contingency: dict[int, IntArray] = {}
    previous: tuple[IntArray, int] | None = None
    for k in k_list:
        km = fit_kmeans(z, k, n_init=n_init, seed=seed)
        raw = np.asarray(km.labels_, dtype=np.int64)
        lab = _canonical_labels(raw, k, previous)
        labels[k] = read_only(lab)
        centroids[k] = read_only(_group_means(feats, lab, k))
        inertia[k] = float(km.inertia_)
        if previous is not None:
            table = _contingency(previous[0], lab, previous[1], k)
            contingency[k] = read_only(table)
            parents[k] = read_only(_majority_parents(table))
        previous = (lab, k)
    return KMeansHierarchy(
        ks=tuple(k_list),
        labels=labels,
        centroids=centroids,
        inertia=inertia,
        parents=parents,
        contingency=contingency,
        class_labels=names,
        standardized=standardize,
        feature_mean=read_only(mean),
        feature_scale=read_only(scale),
    )


def _canonical_labels(raw: IntArray, k: int, previous: tuple[IntArray, int] | None) -> IntArray:
    """Renumber groups by (parent group, first member trial) so numbering does not depend on k-means."""
    n = raw.shape[0]
    parent_of = (
        np.zeros(k, dtype=np.int64)
        if previous is None
        else _majority_parents(_contingency(previous[0], raw, previous[1], k))
    )
    keys = []
    for g in range(k):
        members = np.flatnonzero(raw == g)
        first = int(members[0]) if members.size else n
        parent = int(parent_of[g]) if parent_of[g] >= 0 else n
        keys.append((parent, first, g))
    new_id = np.empty(k, dtype=np.int64)
    for rank, (_, _, g) in enumerate(sorted(keys)):
        new_id[g] = rank
    return new_id[raw]


def _contingency(parent: IntArray, child: IntArray, k_parent: int, k_child: int) -> IntArray:
    table = np.zeros((k_parent, k_child), dtype=np.int64)
    np.add.at(table, (parent, child), 1)
    return table


def _majority_parents(table: IntArray) -> IntArray:
    parents: IntArray = np.argmax(table, axis=0).astype(np.int64)
    parents[table.sum(axis=0) == 0] = -1
    return parents


def _group_means(X: FloatArray, lab: IntArray, k: int) -> FloatArray:
    out = np.full((k, X.shape[1]), np.nan)
    for g in range(k):
        members = lab == g
        if members.any():
            out[g] = X[members].mean(axis=0)
    return out


def _describe_counts(counts: Counter[Hashable]) -> str:
    # most_common keeps first-seen order among equal counts, so the listing is deterministic
    return ", ".join(f"{label} x{n}" for label, n in counts.most_common())


def _check_labels(labels: Sequence[Hashable], n_trials: int) -> list[Hashable]:
    y = list(labels)
    if len(y) != n_trials:
        raise InputError(f"{len(y)} labels for {n_trials} trials", field="labels")
    return y

