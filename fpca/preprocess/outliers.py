"""Outliers: trials far from their class in FPC-score space, or badly reconstructed, reported with reasons.

A mislabelled trial lands far from its class in the score plot; a trial that bumped something is poorly
reconstructed by the harmonics (a large residual). Both tests are robust, so the outliers themselves do not
inflate the spread they are measured against: a Minimum Covariance Determinant (MCD) Mahalanobis distance
for the scores (median/MAD per score when a class is too small for MCD), and a median/MAD z-score for the
residuals. Nothing is removed unless :func:`remove` is called with the report.
"""

from __future__ import annotations

import warnings
from collections.abc import Sequence
from dataclasses import dataclass
from functools import lru_cache

import numpy as np
from numpy.typing import NDArray
from scipy.stats import chi2
from sklearn.covariance import MinCovDet

from fpca.arrays import FloatArray
from fpca.errors import InputError
from fpca.motion import MotionSet

MAD_TO_SD = 1.4826  # scales a MAD to the standard deviation of a normal distribution
NULL_RUNS_MCD = 30  # simulated clean classes per (n, p) for the small-sample calibration (~20 ms each)
NULL_RUNS_MAD = 300


@dataclass(frozen=True)
class FlaggedTrial:
    """One trial reported as an outlier: which one, and why (one reason per failed test)."""

    index: int
    name: str
    label: str
    reasons: tuple[str, ...]


@dataclass(frozen=True, eq=False)
class OutlierReport:
    """Which trials look like outliers and why.

    Attributes
    ----------
    names, labels : tuple of str, length n_trials
    flagged : tuple of FlaggedTrial
    keep_mask : bool array, shape (n_trials,)
        False for flagged trials.
    score_distance : array, shape (n_trials,)
        Robust Mahalanobis distance of each trial's scores from its group centre (unitless;
        small-sample calibrated unless ``calibrate=False``).
    distance_cutoff : float
        ``sqrt(chi2.ppf(distance_quantile, n_scores))``.
    residual_z : array, shape (n_trials,)
        (residual - group median) / (1.4826 MAD) per trial.
    residual_cutoff : float
    methods : dict group label -> "mcd" | "mad"
        How the score distance was computed per group (``""`` is the single group when not per class).
    """

    names: tuple[str, ...]
    labels: tuple[str, ...]
    flagged: tuple[FlaggedTrial, ...]
    keep_mask: NDArray[np.bool_]
    score_distance: FloatArray
    distance_cutoff: float
    residual_z: FloatArray
    residual_cutoff: float
    methods: dict[str, str]

    @property
    def flagged_names(self) -> tuple[str, ...]:
        return tuple(f.name for f in self.flagged)

    def summary(self) -> str:
        """A readable report: one line per flagged trial with its reasons."""
        head = (
            f"{len(self.flagged)} of {len(self.names)} trials flagged "
            f"(score distance cutoff {self.distance_cutoff:.2f}, residual cutoff {self.residual_cutoff:.1f} MAD)"
        )
        lines = [head]
        for f in self.flagged:
            label = f" [{f.label}]" if f.label else ""
            lines.append(f"  {f.name}{label}: " + "; ".join(f.reasons))
        return "\n".join(lines)


def detect_outliers(
    scores: FloatArray,
    residuals: FloatArray,
    names: Sequence[str],
    labels: Sequence[str] | None = None,
    *,
    distance_quantile: float = 0.975,
    residual_z: float = 3.5,
    per_class: bool = True,
    calibrate: bool = True,
    random_state: int = 0,
) -> OutlierReport:
    """Flag trials far from their class in score space or with a large reconstruction residual.

    Parameters
    ----------
    scores : array, shape (n_trials, n_scores)
        Functional principal component scores (any consistent units).
    residuals : array, shape (n_trials,)
        Reconstruction error per trial (e.g. RMS, in the trial's units).
    names : sequence of str, length n_trials
    labels : sequence of str, length n_trials, optional
        Class of each trial; with ``per_class`` each class is its own reference group.
    distance_quantile : float in (0, 1)
        Chi-squared quantile for the score-distance cutoff (squared robust distances of Gaussian scores
        follow chi2 with n_scores degrees of freedom).
    residual_z : float
        Residuals more than this many scaled MADs above the group median are flagged (one-sided).
    per_class : bool
        Measure each trial against its own class (True) or against all trials.
    calibrate : bool
        Rescale squared distances by chi2.ppf(q, p) / (simulated q-quantile for this class size), so a
        clean Gaussian class exceeds the cutoff at the nominal rate 1 - q even when small (simulation
        seeded and cached per (n, p)). False uses the raw distances, which flag far more clean trials
        in small classes.
    random_state : int
        Seed of the MCD search and of the calibration.

    Returns
    -------
    OutlierReport
    """
    x, r, names_t, labels_t = _validated(scores, residuals, names, labels)
    if not 0.0 < distance_quantile < 1.0:
        raise InputError(
            f"distance_quantile must be in (0, 1), got {distance_quantile}", field="distance_quantile"
        )
    groups = labels_t if per_class else ("",) * len(names_t)
    distance = np.zeros(len(names_t))
    z = np.zeros(len(names_t))
    methods: dict[str, str] = {}
    for group in dict.fromkeys(groups):
        members = np.array([g == group for g in groups])
        distance[members], methods[group] = _score_distance(
            x[members], distance_quantile, calibrate, random_state
        )
        z[members] = _robust_z(r[members])
    cutoff = float(np.sqrt(chi2.ppf(distance_quantile, x.shape[1])))
    flagged = []
    for i, name in enumerate(names_t):
        reasons = []
        if distance[i] > cutoff:
            reasons.append(f"score distance {distance[i]:.1f} > cutoff {cutoff:.1f} ({methods[groups[i]]})")
        if z[i] > residual_z:
            median = float(np.median(r[[g == groups[i] for g in groups]]))
            reasons.append(f"residual {r[i]:.3g} is {z[i]:.1f} MAD above median {median:.3g}")
        if reasons:
            flagged.append(FlaggedTrial(i, name, labels_t[i], tuple(reasons)))
    keep = np.ones(len(names_t), dtype=bool)
    keep[[f.index for f in flagged]] = False
    for array in (keep, distance, z):
        array.setflags(write=False)
    return OutlierReport(names_t, labels_t, tuple(flagged), keep, distance, cutoff, z, float(residual_z), methods)


def remove(motion_set: MotionSet, report: OutlierReport) -> MotionSet:
    """The motion set without the flagged trials; the report must describe this set (same trial names)."""
    names = tuple(t.name for t in motion_set)
    if names != report.names:
        raise InputError(
            f"the outlier report describes {len(report.names)} trials that do not match this set's "
            f"{len(names)} trials (names differ or are in another order)"
        )
    kept = np.flatnonzero(report.keep_mask)
    if kept.size == 0:
        raise InputError("every trial was flagged as an outlier; nothing would remain")
    return motion_set.subset(kept.tolist())


def _score_distance(
    x: FloatArray, quantile: float, calibrate: bool, random_state: int
) -> tuple[FloatArray, str]:
    n, p = x.shape
    method = "mcd" if n >= 2 * p + 2 else "mad"
    squared = _squared_distance(x, method, random_state)
    if squared is None:
        method, squared = "mad", _squared_distance(x, "mad", random_state)
    assert squared is not None
    null = _null_quantile(method, n, p, quantile, random_state) if calibrate else 0.0
    if null > 0.0:  # a class of one or two trials has no spread to calibrate
        squared = squared * (chi2.ppf(quantile, p) / null)
    return np.sqrt(squared), method


def _squared_distance(x: FloatArray, method: str, random_state: int) -> FloatArray | None:
    """Squared robust distances of the rows of x from their centre; None if MCD cannot be used."""
    if method == "mad":
        # Too few trials for a covariance: treat scores as independent (FPC scores are uncorrelated).
        per_score = np.column_stack([_robust_z(x[:, k]) for k in range(x.shape[1])])
        squared: FloatArray = np.sum(per_score**2, axis=1)
        return squared
    try:
        with warnings.catch_warnings():
            # A rank-deficient class only warns in scikit-learn; its distances would be meaningless.
            warnings.simplefilter("error", RuntimeWarning)
            warnings.simplefilter("error", UserWarning)
            mcd = MinCovDet(random_state=random_state).fit(x)
    except (ValueError, RuntimeWarning, UserWarning, np.linalg.LinAlgError):
        return None
    distances: FloatArray = np.maximum(mcd.mahalanobis(x), 0.0)  # scikit-learn's mahalanobis gives squared distances
    return distances


@lru_cache(maxsize=64)
def _null_quantile(method: str, n: int, p: int, quantile: float, random_state: int) -> float:
    """The ``quantile`` of squared robust distances of n Gaussian points in p dimensions, by simulation.

    The chi2 cutoff holds only for large n: fitted on the same few points, MCD and MAD distances have
    heavier tails (measured at n=40: 10% of clean points beyond chi2(0.975) for p=3, 25% for p=6). Both
    estimators are affine (MAD: scale) equivariant, so standard normal data calibrates every class of the
    same n and p.
    """
    rng = np.random.default_rng(random_state)
    runs = NULL_RUNS_MCD if method == "mcd" else NULL_RUNS_MAD
    pooled = [_squared_distance(rng.standard_normal((n, p)), method, random_state) for _ in range(runs)]
    return float(np.quantile(np.concatenate([d for d in pooled if d is not None]), quantile))


def _robust_z(values: FloatArray) -> FloatArray:
    median = np.median(values)
    deviation = values - median
    scale = MAD_TO_SD * np.median(np.abs(deviation))
    if scale <= 1e-12 * (1.0 + abs(median)):
        # More than half the values coincide; the mean absolute deviation still measures the rest.
        scale = 1.2533 * float(np.mean(np.abs(deviation)))
    if scale <= 1e-12 * (1.0 + abs(median)):
        return np.zeros_like(values)
    z: FloatArray = deviation / scale
    return z


def _validated(
    scores: FloatArray, residuals: FloatArray, names: Sequence[str], labels: Sequence[str] | None
) -> tuple[FloatArray, FloatArray, tuple[str, ...], tuple[str, ...]]:
    x = np.asarray(scores, dtype=np.float64)
    r = np.asarray(residuals, dtype=np.float64)
    if x.ndim != 2 or x.shape[0] < 1 or x.shape[1] < 1:
        raise InputError(f"scores must have shape (n_trials, n_scores), got {x.shape}", field="scores")
    n = x.shape[0]
    if r.shape != (n,):
        raise InputError(f"residuals must have shape ({n},), got {r.shape}", field="residuals")
    if not (np.isfinite(x).all() and np.isfinite(r).all()):
        raise InputError("scores and residuals must be finite", field="scores")
    names_t = tuple(str(s) for s in names)
    labels_t = ("",) * n if labels is None else tuple(str(s) for s in labels)
    if len(names_t) != n or len(labels_t) != n:
        raise InputError(f"{len(names_t)} names and {len(labels_t)} labels for {n} trials", field="names")
    return x, r, names_t, labels_t
