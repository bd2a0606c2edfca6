"""Features for recognition, learned from the training trials of each split only.

An FPCA (or a PCA) fitted on all trials leaks the test trials into the feature space, so every
recognition protocol asks a `Featurizer` for the features of each split: a callable
``featurize(train, test) -> (X_train, X_test)`` that learns from the `train` trial indices alone.

``precomputed_featurizer``: features computed once (already free of the test trials), rows selected.
``final_pose_features``: the thesis's baseline, scikit-learn ``PCA`` of every trial's last frame.
The fPC featurizer (fit motion kernels on the train trials) is ``fpca.analysis.kernel_featurizer``.
"""

from __future__ import annotations

from collections.abc import Callable, Sequence

import numpy as np
from sklearn.decomposition import PCA

from fpca.arrays import FloatArray, read_only
from fpca.errors import InputError

Featurizer = Callable[[Sequence[int], Sequence[int]], tuple[FloatArray, FloatArray]]
"""``featurize(train, test) -> (X_train (n_train, n_features), X_test (n_test, n_features))``.

Learns whatever it needs (principal postures, FPCA, PCA) from the `train` trial indices only and
returns the features of the train and the test trials in the same space. `test` may be empty.
"""


def check_features(X: object, name: str = "X") -> FloatArray:
    """`X` as a finite float matrix of shape (n_trials, n_features), or an InputError naming it."""
    try:
        arr = np.array(X, dtype=np.float64)
    except (TypeError, ValueError) as exc:
        raise InputError(f"features must be numeric: {exc}", field=name) from None
    if arr.ndim != 2:
        raise InputError(f"features must be 2-D (n_trials, n_features), got shape {arr.shape}", field=name)
    if arr.shape[1] == 0:
        raise InputError("features have no columns (n_features = 0)", field=name)
    bad = ~np.isfinite(arr)
    if bad.any():
        row, col = np.argwhere(bad)[0]
        raise InputError(f"{int(bad.sum())} non-finite value(s); first at trial {row}, feature {col}", field=name)
    return arr


def precomputed_featurizer(X: object) -> Featurizer:
    """A featurizer over features computed once for all trials: it only selects rows.

    Parameters
    ----------
    X : array, shape (n_trials, n_features)

    Examples
    --------
    >>> featurize = precomputed_featurizer([[0.0], [1.0], [2.0]])
    >>> X_train, X_test = featurize([0, 2], [1])
    >>> X_train.ravel().tolist(), X_test.ravel().tolist()
    ([0.0, 2.0], [1.0])
    """
    feats = read_only(check_features(X))

    def featurize(train: Sequence[int], test: Sequence[int]) -> tuple[FloatArray, FloatArray]:
        return feats[np.asarray(train, dtype=np.int64)], feats[np.asarray(test, dtype=np.int64)]

    return featurize


def final_pose_features(trials_data: Sequence[object], n_components: int = 3) -> Featurizer:
    """Baseline features: PCA scores of every trial's last frame, the PCA fitted on train trials only.

    Thesis section 3.3 clustered the final grasp poses by their first three PCs (over 85 % of the
    variance); it grouped the grasps worse than the fPC scores. The PCA is scikit-learn's
    (``svd_solver="full"``: the exact SVD of the centred training poses; component signs as
    ``svd_flip`` fixes them, which no Euclidean classifier or clustering depends on).

    Parameters
    ----------
    trials_data : sequence of arrays, each shape (n_frames, n_dof)
        Joint values of every trial (any unit, the same for all trials).
    n_components : int
        Number of principal components kept, at most min(n_train, n_dof).

    Returns
    -------
    Featurizer giving arrays of shape (n, n_components), in the units of the data.

    Examples
    --------
    >>> trials = [np.array([[0.0, 0.0], [x, 2.0 * x]]) for x in (1.0, 2.0, 3.0, 4.0)]
    >>> X_train, X_test = final_pose_features(trials, n_components=1)([0, 1, 2], [3])
    >>> X_train.shape, X_test.shape
    ((3, 1), (1, 1))
    >>> round(abs(float(X_test[0, 0])) / float(np.sqrt(5.0)), 12)  # (4, 8) is 2 steps of (1, 2) past the mean
    2.0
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
        pca = PCA(n_components=n_components, svd_solver="full").fit(fit_poses)
        if len(test) == 0:  # scikit-learn refuses to transform zero rows
            return pca.transform(fit_poses), np.empty((0, n_components))
        return pca.transform(fit_poses), pca.transform(poses[np.asarray(test, dtype=np.int64)])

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
