"""Hybrid analysis and motion kernels: principal postures, then functional PCA per posture.

A trial ``x(t)`` (``(n_frames, n_dof)``, normalised time ``t`` in [0, 1]) is recovered as

    x(t) = m + sum_k p_k (mu_k(t) + sum_l s_kl xi_kl(t))

with ``m`` the mean posture, ``p_k`` the principal postures (orthonormal, joint space), ``mu_k`` the mean
function and ``xi_kl`` the harmonics of posture ``k`` (L2-orthonormal B-spline functions), ``s_kl`` the
trial's scores. The mean functions and harmonics of a motion class are its *motion kernels*
(Dai 2013, ch. 3-4). Principal postures are shared by all classes (one joint-space basis, so that scores
and constraints mean the same thing for every class); the FPCA is done per class and pooled over all.
"""

from __future__ import annotations

from collections.abc import Iterable, Mapping, Sequence
from dataclasses import dataclass, replace
from functools import cached_property
from types import MappingProxyType
from typing import Any

import numpy as np
from numpy.typing import NDArray
from sklearn.base import BaseEstimator, TransformerMixin

from fpca.arrays import FloatArray, read_only
from fpca.errors import InputError, NotFittedError
from fpca.functional import BSplineBasis, FunctionalPCA, smoother_for
from fpca.motion import MotionSet, Trial, as_motion_set
from fpca.params import Interval, validate_params
from fpca.postures import PrincipalPostures
from fpca.preprocess.normalise import length_normalise

POOLED = "*"


@dataclass(frozen=True, eq=False)
class PostureKernel:
    """FPCA of one principal posture's projected curves.

    Attributes
    ----------
    mean : array, shape (n_basis,)
        B-spline coefficients of the mean function mu_k (DOF units).
    harmonics : array, shape (n_harmonics, n_basis)
        Coefficients of the harmonics xi_kl, L2-orthonormal on [0, 1].
    eigenvalues : array, shape (n_harmonics,)
    explained_variance_ratio : array, shape (n_harmonics,)
        Share of the posture's total functional variance per harmonic.
    lam : float
        Roughness penalty used to smooth the curves.
    """

    mean: FloatArray
    harmonics: FloatArray
    eigenvalues: FloatArray
    explained_variance_ratio: FloatArray
    lam: float

    def __post_init__(self) -> None:
        for name in ("mean", "harmonics", "eigenvalues", "explained_variance_ratio"):
            object.__setattr__(self, name, read_only(getattr(self, name), np.float64))
        object.__setattr__(self, "lam", float(self.lam))

    @property
    def n_harmonics(self) -> int:
        return int(self.harmonics.shape[0])


@dataclass(frozen=True, eq=False)
class ClassKernels:
    """The motion kernels of one class (or of all trials pooled, ``label == "*"``).

    Attributes
    ----------
    label : str
    basis : BSplineBasis on [0, 1] (normalised time)
    mean_posture : array, shape (n_dof,)
    postures : array, shape (n_postures, n_dof), orthonormal rows
    posture_kernels : one PostureKernel per posture (its mean function and harmonics)
    scores : array, shape (n_trials, n_postures, n_harmonics) of the class's training trials
    trial_names : names of those trials
    duration : median duration of the class's trials, seconds
    dof_names, units : the joint-space layout
    """

    label: str
    basis: BSplineBasis
    mean_posture: FloatArray
    postures: FloatArray
    posture_kernels: tuple[PostureKernel, ...]
    scores: FloatArray
    trial_names: tuple[str, ...]
    duration: float
    dof_names: tuple[str, ...]
    units: tuple[str, ...]

    def __post_init__(self) -> None:
        for name in ("mean_posture", "postures", "scores"):
            object.__setattr__(self, name, read_only(getattr(self, name), np.float64))
        for name in ("posture_kernels", "trial_names", "dof_names", "units"):
            object.__setattr__(self, name, tuple(getattr(self, name)))
        object.__setattr__(self, "duration", float(self.duration))
        if self.scores.ndim != 3 or self.scores.shape[1] != len(self.posture_kernels):
            raise InputError(f"class {self.label!r}: scores must be (n_trials, {len(self.posture_kernels)}, "
                             f"n_harmonics), got {self.scores.shape}", field="scores")

    @property
    def n_postures(self) -> int:
        return int(self.postures.shape[0])

    @property
    def n_harmonics(self) -> int:
        return int(self.scores.shape[2])

    @cached_property
    def score_min(self) -> FloatArray:
        """Lower corner of the score region, shape (n_postures, n_harmonics)."""
        return read_only(self.scores.min(axis=0))

    @cached_property
    def score_max(self) -> FloatArray:
        """Upper corner of the score region, shape (n_postures, n_harmonics)."""
        return read_only(self.scores.max(axis=0))

    @cached_property
    def centroid(self) -> FloatArray:
        """Mean score of the class's trials, shape (n_postures, n_harmonics)."""
        return read_only(self.scores.mean(axis=0))

    @cached_property
    def eigenvalues(self) -> FloatArray:
        """Shape (n_postures, n_harmonics)."""
        return read_only(np.stack([k.eigenvalues for k in self.posture_kernels]))

    def posture_curves(self, scores: FloatArray, t: FloatArray, deriv: int = 0,
                       n_harmonics: int | None = None) -> FloatArray:
        """Curves mu_k + sum_l s_kl xi_kl at times t.

        Parameters
        ----------
        scores : array, shape (..., n_postures, n_harmonics)
        t : array, shape (n_t,), normalised time in [0, 1]
        n_harmonics : use only the first ones (None: all)

        Returns
        -------
        array, shape (..., n_t, n_postures)
        """
        scores = np.asarray(scores, dtype=np.float64)
        if scores.shape[-2:] != (self.n_postures, self.n_harmonics):
            raise InputError(f"scores must end in shape ({self.n_postures}, {self.n_harmonics}), got {scores.shape}",
                             field="scores")
        n = self.n_harmonics if n_harmonics is None else n_harmonics
        design = self.basis.design(t, deriv)  # (n_t, n_basis)
        coefs = np.stack([k.harmonics[:n] for k in self.posture_kernels])  # (K, n, n_basis)
        means = np.stack([k.mean for k in self.posture_kernels])  # (K, n_basis)
        total = np.einsum("...kl,klb->...kb", scores[..., :n], coefs) + means  # (..., K, n_basis)
        curves: FloatArray = np.einsum("tb,...kb->...tk", design, total)  # (..., n_t, K)
        return curves

    def trajectories(self, scores: FloatArray, t: FloatArray, deriv: int = 0,
                     n_harmonics: int | None = None) -> FloatArray:
        """Joint trajectories from scores, shape (..., n_t, n_dof) (derivatives per unit normalised time)."""
        curves = self.posture_curves(scores, t, deriv, n_harmonics) @ self.postures
        return curves if deriv else curves + self.mean_posture

    def mean_trajectory(self, t: FloatArray) -> FloatArray:
        """The class mean motion (all scores zero), shape (n_t, n_dof)."""
        return self.trajectories(np.zeros((self.n_postures, self.n_harmonics)), t)


class MotionKernels(TransformerMixin, BaseEstimator):  # type: ignore[misc]  # scikit-learn is untyped: Any bases
    """Estimator: principal postures + FPCA per posture, per class and pooled (scikit-learn contract).

    ``fit`` takes a :class:`~fpca.motion.MotionSet` (or a sequence of trials, as scikit-learn's
    cross-validation passes them) of *preprocessed* trials: segment them first, as the CLI does, with
    :class:`fpca.preprocess.Preprocessor` (or put both in a :class:`sklearn.pipeline.Pipeline`).

    Parameters (keyword-only, stored unchanged; validated by ``fit``)
    -----------------------------------------------------------------
    n_postures : int >= 1 or None
        Principal postures to keep; None keeps the fewest that explain ``variance_to_keep``.
    variance_to_keep : float in (0, 1]
        Share of joint-space variance the kept postures must exceed. The thesis stops at 90%; the default
        99.9% keeps postures until they span joint space, which planning with joint constraints needs.
    n_harmonics : int >= 1
        Harmonics per posture (2-3 classify; 10-14 may be needed to meet planning constraints).
        Reduced to what a class's trial count allows.
    n_basis : int >= 4
        B-spline basis functions (order ``order``, uniform knots on [0, 1]).
    lam : float >= 0 or None
        Roughness penalty on the 2nd derivative; None chooses it per posture by GCV on the pooled curves.
    n_frames : int >= 4 or None
        Common length after length normalisation; None uses the median trial length.
    order : int in [2, 6]
        B-spline order (4: cubic).

    Attributes (after ``fit``)
    --------------------------
    postures_ : fitted PrincipalPostures
    n_frames_, grid_ : common length and normalised time grid, shape (n_frames_,)
    basis_ : BSplineBasis on [0, 1]
    lams_ : roughness penalty per posture
    pooled_ : ClassKernels of all trials (scores comparable across classes: use them to classify)
    classes_ : read-only mapping label -> ClassKernels fitted on that class alone
    labels_, trial_names_ : per training trial
    scores_ : pooled scores of the training trials, shape (n_trials, n_postures, n_harmonics)

    Examples
    --------
    The real Bandai raises of two styles (found through ``FPCA_DATA`` or ``../shared/data``):

    >>> from fpca.datasets.bandai import load_bandai
    >>> from fpca.preprocess import Preprocessor
    >>> raises = Preprocessor().fit_transform(load_bandai(styles=["normal", "elderly"]))
    >>> mk = MotionKernels(n_harmonics=5).fit(raises)
    >>> len(mk.labels_), sorted(mk.classes_), mk.classes_["normal"].scores.shape
    (103, ['elderly', 'normal'], (67, 4, 5))
    >>> MotionKernels(n_harmonics=0).fit(raises)
    Traceback (most recent call last):
    ...
    fpca.errors.InputError: field 'n_harmonics': MotionKernels: n_harmonics must be an integer >= 1, got 0
    """

    _parameter_constraints: Mapping[str, Any] = MappingProxyType({
        "n_postures": (Interval(int, 1, None), None),
        "variance_to_keep": Interval(float, 0.0, 1.0, closed="right"),
        "n_harmonics": Interval(int, 1, None),
        "n_basis": Interval(int, 4, None),
        "lam": (Interval(float, 0.0, None), None),
        "n_frames": (Interval(int, 4, None), None),
        "order": Interval(int, 2, 6),
    })

    def __init__(self, *, n_postures: int | None = None, variance_to_keep: float = 0.999, n_harmonics: int = 10,
                 n_basis: int = 30, lam: float | None = None, n_frames: int | None = None, order: int = 4) -> None:
        self.n_postures = n_postures
        self.variance_to_keep = variance_to_keep
        self.n_harmonics = n_harmonics
        self.n_basis = n_basis
        self.lam = lam
        self.n_frames = n_frames
        self.order = order

    # ------------------------------------------------------------------ fitting
    def fit(self, X: MotionSet | Sequence[Trial], y: Sequence[str] | None = None) -> MotionKernels:
        """Learn postures and kernels from trials (length-normalised here if needed).

        ``y``, if given, overrides the trials' labels (one per trial), as scikit-learn passes them.
        """
        validate_params(self._parameter_constraints, self.get_params(), type(self).__name__)
        motion_set = _labelled(as_motion_set(X), y)
        if len(motion_set) < 3:
            raise InputError(f"need at least 3 trials to learn motion kernels, got {len(motion_set)}")
        if self.order > self.n_basis:
            raise InputError(f"MotionKernels: order {self.order} needs n_basis >= {self.order}, got {self.n_basis}",
                             field="n_basis")
        n_frames = self.n_frames or int(np.median([t.n_frames for t in motion_set]))
        data = self._normalised(motion_set, n_frames)  # (n, T, d)
        self.n_frames_ = n_frames
        self.grid_ = read_only(np.linspace(0.0, 1.0, n_frames))
        self.basis_ = BSplineBasis(n_basis=min(self.n_basis, n_frames), domain=(0.0, 1.0), order=self.order)
        self.postures_ = PrincipalPostures(n_postures=self.n_postures, variance_to_keep=self.variance_to_keep).fit(
            data.reshape(-1, data.shape[2]))
        self.labels_ = motion_set.labels
        self.trial_names_ = tuple(t.name for t in motion_set)
        self.dof_names_, self.units_ = motion_set.dof_names, motion_set.units
        self.durations_ = read_only([t.duration for t in motion_set])
        projected = self._project(data)  # (n, T, K)
        smoother = smoother_for(self.basis_, self.grid_)
        self.lams_ = tuple(float(self.lam) if self.lam is not None else smoother.choose_lambda(projected[:, :, k].T)
                           for k in range(projected.shape[2]))
        self.pooled_ = self._class_kernels(POOLED, projected, np.arange(len(motion_set)))
        self.scores_ = self.pooled_.scores
        labels = np.asarray(self.labels_)
        self.classes_ = MappingProxyType({c: self._class_kernels(c, projected, np.flatnonzero(labels == c))
                                          for c in motion_set.classes})
        return self

    def _normalised(self, motion_set: MotionSet, n_frames: int) -> FloatArray:
        if all(t.n_frames == n_frames for t in motion_set):
            return motion_set.as_array()
        return length_normalise(motion_set, n_frames).as_array()

    def _project(self, data: FloatArray) -> FloatArray:
        """Curves y_ik(t) = p_k . (x_i(t) - m), shape (n, T, K)."""
        return np.asarray((data - self.postures_.mean_posture_) @ self.postures_.postures_.T)

    def _class_kernels(self, label: str, projected: FloatArray, index: NDArray[np.intp]) -> ClassKernels:
        smoother = smoother_for(self.basis_, self.grid_)
        n_harm = min(self.n_harmonics, len(index) - 1, self.basis_.n_basis)
        if n_harm < 1:
            raise InputError(f"class {label!r} has {len(index)} trial(s); FPCA needs at least 2", field="labels")
        kernels, scores = [], []
        for k in range(projected.shape[2]):
            fd = smoother.smooth(projected[index, :, k].T, self.lams_[k])
            fp = FunctionalPCA(n_components=n_harm).fit(fd)
            kernels.append(PostureKernel(fp.mean_, fp.harmonics_, fp.eigenvalues_, fp.explained_variance_ratio_,
                                         float(self.lams_[k])))
            scores.append(fp.scores_)
        return ClassKernels(
            label=label, basis=self.basis_, mean_posture=self.postures_.mean_posture_,
            postures=self.postures_.postures_, posture_kernels=tuple(kernels), scores=np.stack(scores, axis=1),
            trial_names=tuple(self.trial_names_[i] for i in index),
            duration=float(np.median(self.durations_[index])), dof_names=self.dof_names_, units=self.units_)

    # ------------------------------------------------------------------ using
    def kernels_of(self, label: str | None = None) -> ClassKernels:
        """The kernels of a class; None or ``"*"`` for the pooled ones."""
        self._check_fitted()
        if label is None or label == POOLED:
            return self.pooled_
        if label not in self.classes_:
            raise InputError(f"unknown motion class {label!r}; known: {sorted(self.classes_)}", field="class")
        return self.classes_[label]

    def transform(self, X: MotionSet | Sequence[Trial], label: str | None = None) -> FloatArray:
        """Scores of (new) trials in the pooled (or a class's) kernels, shape (n, n_postures, n_harmonics)."""
        kern = self.kernels_of(label)
        motion_set = as_motion_set(X)
        self._check_layout(motion_set)
        projected = self._project(self._normalised(motion_set, self.n_frames_))
        smoother = smoother_for(self.basis_, self.grid_)
        gram = self.basis_.gram
        out = np.empty((len(motion_set), kern.n_postures, kern.n_harmonics))
        for k, pk in enumerate(kern.posture_kernels):
            fd = smoother.smooth(projected[:, :, k].T, pk.lam)
            out[:, k, :] = (fd.coefs - pk.mean) @ gram @ pk.harmonics.T
        return out

    def inverse_transform(self, scores: FloatArray, label: str | None = None,
                          n_harmonics: int | None = None) -> FloatArray:
        """Trials recovered from scores on the fitted grid, shape (n, n_frames_, n_dof)."""
        return self.kernels_of(label).trajectories(scores, self.grid_, n_harmonics=n_harmonics)

    def recovery_error(self, X: MotionSet | Sequence[Trial], harmonics: Iterable[int],
                       label: str | None = None) -> FloatArray:
        """RMS joint error (DOF units) of recovering each trial with the first N harmonics, per N.

        Returns
        -------
        array, shape (len(harmonics), n_trials)
        """
        motion_set = as_motion_set(X)
        data = self._normalised(motion_set, self.n_frames_)
        scores = self.transform(motion_set, label)
        out = []
        for n in harmonics:
            rec = self.inverse_transform(scores, label, n_harmonics=n)
            out.append(np.sqrt(np.mean((rec - data) ** 2, axis=(1, 2))))
        return np.array(out)

    def score(self, X: MotionSet | Sequence[Trial], y: Sequence[str] | None = None) -> float:
        """Minus the mean RMS error (DOF units) of recovering trials ``X`` with all pooled harmonics: higher
        is better, as scikit-learn's model selection expects (``y`` is ignored)."""
        self._check_fitted()
        return -float(np.mean(self.recovery_error(X, [self.pooled_.n_harmonics])))

    def features(self, n_per_posture: int = 3, postures: int | None = None) -> FloatArray:
        """Pooled scores as classification features, shape (n_trials, n_postures * n_per_posture)."""
        self._check_fitted()
        k = postures or self.pooled_.n_postures
        return self.scores_[:, :k, :n_per_posture].reshape(len(self.scores_), -1)

    def sample(self, label: str, n: int, rng: np.random.Generator | int | None = None,
               method: str = "uniform") -> FloatArray:
        """Novel motions of a class, shape (n, n_frames_, n_dof), from :meth:`sample_scores`."""
        return self.kernels_of(label).trajectories(self.sample_scores(label, n, rng, method), self.grid_)

    def sample_scores(self, label: str, n: int, rng: np.random.Generator | int | None = None,
                      method: str = "uniform") -> FloatArray:
        """Scores drawn inside a class's score region, shape (n, n_postures, n_harmonics).

        ``uniform`` draws uniformly in the min/max box; ``gaussian`` from the class's score distribution
        (independent per score, variance = eigenvalue) clipped to the box.
        """
        kern = self.kernels_of(label)
        gen = np.random.default_rng(rng)
        lo, hi = kern.score_min, kern.score_max
        if method == "uniform":
            s = gen.uniform(lo, hi, size=(n, *lo.shape))
        elif method == "gaussian":
            s = np.clip(gen.normal(kern.centroid, np.sqrt(kern.eigenvalues), size=(n, *lo.shape)), lo, hi)
        else:
            raise InputError(f"unknown sampling method {method!r}; use 'uniform' or 'gaussian'", field="method")
        return np.asarray(s)

    def _check_layout(self, motion_set: MotionSet) -> None:
        self._check_fitted()
        if motion_set.dof_names != self.dof_names_:
            raise InputError(f"trials have DOF {motion_set.dof_names}, kernels were learned on {self.dof_names_}",
                             field="dof_names")

    def __sklearn_is_fitted__(self) -> bool:
        return hasattr(self, "pooled_")

    def _check_fitted(self) -> None:
        if not self.__sklearn_is_fitted__():
            raise NotFittedError(f"this {type(self).__name__} is not fitted yet: call fit first")


def _labelled(motion_set: MotionSet, y: Sequence[str] | None) -> MotionSet:
    if y is None:
        return motion_set
    labels = [str(v) for v in np.asarray(y).reshape(-1)]
    if len(labels) != len(motion_set):
        raise InputError(f"{len(labels)} labels for {len(motion_set)} trials", field="y")
    if tuple(labels) == motion_set.labels:
        return motion_set
    return MotionSet(replace(t, label=label) for t, label in zip(motion_set, labels, strict=True))
