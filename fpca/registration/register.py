"""Landmark registration of a class's trials: amplitude curves in registered time plus the phase model."""

from __future__ import annotations

from collections.abc import Sequence

import numpy as np
from scipy.interpolate import CubicSpline

from fpca.errors import InputError
from fpca.motion import MotionSet, Trial
from fpca.registration.landmarks import landmark_frames, progress_signal
from fpca.registration.phase import PhaseModel
from fpca.registration.warp import Warp

DEFAULT_LANDMARKS = ("rise", "peak", "fall")


def landmark_times(trial: Trial, names: Sequence[str]) -> np.ndarray:
    """Normalised real times of a trial's named landmarks, shape (len(names),)."""
    return landmark_frames(progress_signal(trial), names) / (trial.n_frames - 1)


def registered_trial(trial: Trial, warp: Warp, n_frames: int) -> Trial:
    """The trial resampled on ``n_frames`` uniform registered times: ``y(s) = x(h^-1(s))``, cubic spline in
    real time; its frame rate keeps its duration."""
    t = warp.inverse(np.linspace(0.0, 1.0, n_frames))
    frames = np.arange(trial.n_frames, dtype=np.float64)
    data = CubicSpline(frames, trial.data, axis=0)(t * (trial.n_frames - 1))
    return trial.with_data(np.asarray(data), frame_rate=(n_frames - 1) / trial.duration)


def register_class(trials: MotionSet, n_frames: int, names: Sequence[str] = DEFAULT_LANDMARKS,
                   knots: Sequence[str] | None = None, via: str | None = "peak") -> tuple[MotionSet, PhaseModel]:
    """Register one class's trials by landmarks.

    Parameters
    ----------
    trials : the class's trials (any lengths)
    n_frames : length of the registered trials
    names : landmarks measured on every trial (their times are the phase model's scores)
    knots : the landmarks the warp aligns (default: all of ``names``)
    via : the landmark a plan request's via frame pins

    Returns
    -------
    (registered trials, each ``n_frames`` long; the class's PhaseModel)
    """
    names = tuple(names)
    knots = names if knots is None else tuple(knots)
    missing = [k for k in (*knots, *(() if via is None else (via,))) if k not in names]
    if missing:
        raise InputError(f"landmarks {missing} are not measured (measured: {', '.join(names)})", field="landmarks")
    times = np.stack([landmark_times(t, names) for t in trials])
    model = PhaseModel(names, tuple(names.index(k) for k in knots), None if via is None else names.index(via),
                       times)
    registered = [registered_trial(t, model.trial_warp(times[i]), n_frames) for i, t in enumerate(trials)]
    return MotionSet(registered), model
