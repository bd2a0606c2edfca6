"""Principal postures: PCA of all frames of all trials in joint space (thesis section 4.1, "eigengrasps").

Every frame of every trial is one sample x (n_dof,). The frames are stacked, centred on the mean
posture m, and decomposed by SVD; each principal direction p_k is a principal posture. A frame is
projected as y_k = p_k . (x - m) and recovered as x = m + sum_k y_k p_k. The thesis keeps adding
postures until they explain over 90 % of the variance.
"""

from __future__ import annotations

from collections.abc import Mapping
from dataclasses import dataclass
from types import MappingProxyType
from typing import Any

import numpy as np
from numpy.typing import ArrayLike
from sklearn.base import BaseEstimator, TransformerMixin

from fpca.arrays import FloatArray
from fpca.errors import InputError, NotFittedError
from fpca.motion import MotionSet, Trial
from fpca.params import Interval, validate_params


class PrincipalPostures(TransformerMixin, BaseEstimator):  # type: ignore[misc]  # scikit-learn is untyped: Any bases
    """PCA of stacked frames, with the number of postures chosen by explained variance (scikit-learn's
    estimator contract: keyword-only parameters, validated in ``fit``).

    Parameters
    ----------
    n_postures : int, optional
        How many postures to keep; by default the fewest whose cumulative explained variance ratio
        reaches ``variance_to_keep``.
    variance_to_keep : float in (0, 1]
        Used when ``n_postures`` is None.

    Attributes (after :meth:`fit`)
    ------------------------------
    mean_posture_ : array, shape (n_dof,)
        Mean of all frames, in the data's units.
    postures_ : array, shape (n_postures_, n_dof)
        Orthonormal rows, largest variance first; each row's largest-magnitude entry is positive.
    explained_variance_ : array, shape (n_postures_,)
        Variance of the projections on each kept posture (divides by n_samples - 1), units squared.
    explained_variance_ratio_ : array, shape (n_postures_,)
    all_variance_ratio_ : array, shape (n_dof,)
        Ratio for every direction (zeros past the rank when n_samples < n_dof); sums to 1.
    all_postures_ : array, shape (min(n_samples, n_dof), n_dof)
        Every principal direction, same sign convention.
    n_postures_ : int
    n_samples_ : int
    dof_names_ : tuple of str or None
        From a fitted motion set or trial.
    """

    _parameter_constraints: Mapping[str, Any] = MappingProxyType({
        "n_postures": (Interval(int, 1, None), None),
        "variance_to_keep": Interval(float, 0.0, 1.0, closed="right"),
    })

    def __init__(self, *, n_postures: int | None = None, variance_to_keep: float = 0.9) -> None:
        self.n_postures = n_postures
        self.variance_to_keep = variance_to_keep

    def fit(self, X: ArrayLike | MotionSet | Trial, y: object = None) -> PrincipalPostures:
        """Learn the postures from frames X, shape (n_samples, n_dof), or all frames of a motion set."""
        validate_params(self._parameter_constraints, self.get_params(), type(self).__name__)
        frames, names = _frames(X, "X")
        n_samples, n_dof = frames.shape
        if n_samples < 2:
            raise InputError(f"need at least 2 frames to find postures, got {n_samples}", field="X")
        self.mean_posture_ = frames.mean(axis=0)
        _, singular, directions = np.linalg.svd(frames - self.mean_posture_, full_matrices=False)
        directions = _fix_signs(directions)
        variance = singular**2 / (n_samples - 1)
        total = variance.sum()
        if not total > 0:
            raise InputError("all frames are the same posture: there is no variance to explain", field="X")
        ratio = np.zeros(n_dof)
        ratio[: variance.size] = variance / total
        self.all_postures_ = directions
        self.all_variance_ratio_ = ratio
        self.n_postures_ = self._choose_count(ratio, variance.size)
        k = self.n_postures_
        self.postures_ = directions[:k]
        self.explained_variance_ = variance[:k]
        self.explained_variance_ratio_ = ratio[:k]
        self.n_samples_ = n_samples
        self.dof_names_ = names
        return self

    def _choose_count(self, ratio: FloatArray, rank: int) -> int:
        if self.n_postures is not None:
            if not (isinstance(self.n_postures, (int, np.integer)) and 1 <= self.n_postures <= rank):
                raise InputError(
                    f"n_postures must be an integer in 1..{rank} (the number of principal "
                    f"directions of these data), got {self.n_postures!r}",
                    field="n_postures",
                )
            return int(self.n_postures)
        if not 0 < self.variance_to_keep <= 1:
            raise InputError(
                f"variance_to_keep must be in (0, 1], got {self.variance_to_keep!r}", field="variance_to_keep"
            )
        cumulative = np.cumsum(ratio[:rank])
        # a tolerance so that variance_to_keep=1.0 is reached despite rounding in the cumulative sum
        return int(np.searchsorted(cumulative, self.variance_to_keep - 1e-12) + 1)

    def transform(self, X: ArrayLike | Trial) -> FloatArray:
        """Projections y = P (x - m) of frames X, shape (n_samples, n_dof) -> (n_samples, n_postures_)."""
        frames = self._checked(X)
        return np.asarray((frames - self.mean_posture_) @ self.postures_.T)

    def inverse_transform(self, Y: ArrayLike) -> FloatArray:
        """Frames m + Y P from projections Y, shape (n_samples, n_postures_) -> (n_samples, n_dof)."""
        scores = np.asarray(Y, dtype=np.float64)
        if scores.ndim != 2 or scores.shape[1] != self.n_postures_:
            raise InputError(
                f"projections must have shape (n_samples, {self.n_postures_}), got {scores.shape}", field="Y"
            )
        return np.asarray(self.mean_posture_ + scores @ self.postures_)

    def _checked(self, X: ArrayLike | Trial) -> FloatArray:
        if not hasattr(self, "postures_"):
            raise NotFittedError("PrincipalPostures is not fitted yet: call fit first")
        frames, _ = _frames(X, "X")
        if frames.shape[1] != self.postures_.shape[1]:
            raise InputError(
                f"frames have {frames.shape[1]} DOF, the postures {self.postures_.shape[1]}", field="X"
            )
        return frames


def _frames(X: ArrayLike | MotionSet | Trial, name: str) -> tuple[FloatArray, tuple[str, ...] | None]:
    """Frames (n_samples, n_dof) and DOF names (when known) of an array, trial or motion set."""
    if isinstance(X, MotionSet):
        return X.stacked(), X.dof_names
    if isinstance(X, Trial):
        return np.asarray(X.data), X.dof_names
    frames = np.asarray(X, dtype=np.float64)
    if frames.ndim != 2 or frames.shape[1] < 1:
        raise InputError(f"{name} must be 2-D (n_samples, n_dof), got shape {frames.shape}", field=name)
    if not np.isfinite(frames).all():
        raise InputError(f"{name} has {int((~np.isfinite(frames)).sum())} non-finite value(s)", field=name)
    return frames, None


def _fix_signs(directions: FloatArray) -> FloatArray:
    """Flip each row so that its largest-magnitude entry is positive (SVD signs are arbitrary)."""
    largest = directions[np.arange(directions.shape[0]), np.argmax(np.abs(directions), axis=1)]
    return directions * np.where(largest < 0, -1.0, 1.0)[:, None]


@dataclass(frozen=True)
class VarianceRow:
    """One row of a variance table: 1-based posture number, its variance ratio, the cumulative ratio."""

    posture: int
    variance_ratio: float
    cumulative: float


def variance_table(pp: PrincipalPostures, n_rows: int | None = None) -> list[VarianceRow]:
    """Variance ratio and cumulative ratio per posture (thesis table 4.1), for all n_dof or ``n_rows``."""
    if not hasattr(pp, "all_variance_ratio_"):
        raise NotFittedError("PrincipalPostures is not fitted yet: call fit first")
    ratio = pp.all_variance_ratio_[:n_rows]
    cumulative = np.cumsum(ratio)
    return [
        VarianceRow(k + 1, float(r), float(c)) for k, (r, c) in enumerate(zip(ratio, cumulative, strict=True))
    ]


def format_variance_table(rows: list[VarianceRow]) -> str:
    """The rows as a plain-text table in percent."""
    lines = ["posture  variance %  cumulative %"]
    lines += [f"{r.posture:7d}  {100 * r.variance_ratio:10.2f}  {100 * r.cumulative:12.2f}" for r in rows]
    return "\n".join(lines)
