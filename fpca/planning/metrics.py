"""How generated trajectories are judged (thesis chapter 5-6): error against a real motion, velocity-profile
shape, smoothness (jerk) and the straightness and height of the hand path.

Joint trajectories are arrays (n_frames, n_dof) sampled at ``frame_rate`` Hz; hand paths are (n, 3) points.
Derivatives are finite differences on the frames, so every metric works the same on a real recording, a
planned trajectory and a baseline.
"""

from __future__ import annotations

import math
from dataclasses import dataclass
from typing import NamedTuple

import numpy as np
from numpy.typing import ArrayLike

from fpca.arrays import FloatArray
from fpca.errors import InputError


class ErrorByDof(NamedTuple):
    """An error per DOF and over all DOFs; unpacks as ``per_dof, total = sse(...)``.

    Attributes
    ----------
    per_dof : array, shape (n_dof,)
    total : float
    """

    per_dof: FloatArray
    total: float


@dataclass(frozen=True, eq=False)
class VelocityProfile:
    """Shape of a movement's speed curve.

    Attributes
    ----------
    speed : array, shape (n_frames,)
        Norm of the velocity per frame: rad/s for joint trajectories, point unit per second for a hand path.
    peak_time_fraction : float in [0, 1]
        Frame of peak speed over ``n_frames - 1``: 0.5 for a symmetric bell, below 0.5 for an early peak.
    skewness : float
        Third standardised moment of time under the speed curve taken as a distribution over normalised time.
        Positive: the peak comes early and a long deceleration tail follows (the usual statistics sign);
        negative: a long acceleration, late peak; 0 for a symmetric profile such as minimum jerk.
    peak_speed : float
        Largest speed, unit of ``speed``.
    """

    speed: FloatArray
    peak_time_fraction: float
    skewness: float
    peak_speed: float


# --------------------------------------------------------------------------------------------- derivatives


def finite_velocity(traj: ArrayLike, frame_rate: float) -> FloatArray:
    """Velocity by finite differences: central differences inside, one-sided (first order) at the two ends.

    Parameters
    ----------
    traj : array, shape (n_frames, n_dof) or (n_frames,), n_frames >= 2, any unit (rad for joints)
    frame_rate : float, Hz

    Returns
    -------
    array, the shape of ``traj``, unit of ``traj`` per second
    """
    values = _trajectory(traj, "traj", min_frames=2, allow_1d=True)
    return np.gradient(values, 1.0 / _rate(frame_rate), axis=0, edge_order=1)


def jerk_cost(traj: ArrayLike, frame_rate: float) -> float:
    """Integral over the movement of the squared jerk (third time derivative), summed over DOFs.

    Jerk is estimated by third differences, which sit at half frames (i + 1.5); the first and last 1.5 frames
    are covered by extrapolating them linearly, and the integral is the trapezoid rule over the whole
    duration [0, (n_frames - 1) / frame_rate]. Without the end pieces a rest-to-rest minimum-jerk move (whose
    jerk is largest at the ends) loses about 15 / (n_frames - 1) of its cost; with them the error against
    the closed form ``720 d^2 / T^5`` is under 0.1 % at 100 frames.

    Parameters
    ----------
    traj : array, shape (n_frames, n_dof) or (n_frames,), n_frames >= 4, rad (or any unit u)
    frame_rate : float, Hz

    Returns
    -------
    float, rad^2/s^5 (u^2/s^5)
    """
    values = _trajectory(traj, "traj", min_frames=4, allow_1d=True)
    values = values.reshape(values.shape[0], -1)
    rate = _rate(frame_rate)
    jerk = np.diff(values, n=3, axis=0) * rate**3  # at frames 1.5 .. n - 2.5
    if jerk.shape[0] == 1:
        first = last = jerk[0]
    else:
        first = jerk[0] + 1.5 * (jerk[0] - jerk[1])
        last = jerk[-1] + 1.5 * (jerk[-1] - jerk[-2])
    frames = np.concatenate([[0.0], np.arange(jerk.shape[0]) + 1.5, [values.shape[0] - 1.0]])
    squared = np.sum(np.vstack([first, jerk, last]) ** 2, axis=1)
    return float(np.trapezoid(squared, frames / rate))


# --------------------------------------------------------------------------------------------- error


def sse(generated: ArrayLike, reference: ArrayLike) -> ErrorByDof:
    """Sum of squared differences per DOF and in total (the thesis's error against a real motion).

    Parameters
    ----------
    generated, reference : array, shape (n_frames, n_dof), same shape, rad (or any unit u)

    Returns
    -------
    ErrorByDof
        ``per_dof`` shape (n_dof,) and ``total`` (their sum), rad^2 (u^2).
    """
    difference = _difference(generated, reference)
    per_dof = np.sum(difference**2, axis=0)
    return ErrorByDof(per_dof, float(np.sum(per_dof)))


def rmse(generated: ArrayLike, reference: ArrayLike) -> ErrorByDof:
    """Root mean squared difference per DOF (over frames) and in total (over frames and DOFs).

    Parameters
    ----------
    generated, reference : array, shape (n_frames, n_dof), same shape, rad (or any unit u)

    Returns
    -------
    ErrorByDof
        ``per_dof`` shape (n_dof,) and ``total``, rad (u).
    """
    difference = _difference(generated, reference)
    return ErrorByDof(np.sqrt(np.mean(difference**2, axis=0)), float(np.sqrt(np.mean(difference**2))))


def hand_rmse(generated_points: ArrayLike, reference_points: ArrayLike) -> float:
    """Root mean square of the Euclidean distance between two hand paths, frame by frame.

    Parameters
    ----------
    generated_points, reference_points : array, shape (n, 3), same unit

    Returns
    -------
    float, the points' unit
    """
    generated = _points(generated_points, "generated_points")
    reference = _points(reference_points, "reference_points")
    if generated.shape != reference.shape:
        raise InputError(
            f"hand paths differ in shape: generated {generated.shape}, reference {reference.shape}",
            field="reference_points",
        )
    return float(np.sqrt(np.mean(np.sum((generated - reference) ** 2, axis=1))))


# --------------------------------------------------------------------------------------------- shape


def velocity_profile(traj: ArrayLike, frame_rate: float) -> VelocityProfile:
    """Speed curve of a joint trajectory (norm of the joint velocity) or of a hand path (norm of the 3-D
    point velocity), and where its peak sits; velocities from :func:`finite_velocity`.

    Parameters
    ----------
    traj : array, shape (n_frames, n_dof) joint values, or (n_frames, 3) points; n_frames >= 3
    frame_rate : float, Hz

    Returns
    -------
    VelocityProfile
        See its attributes for the skewness sign (positive = early peak, long tail).
    """
    values = _trajectory(traj, "traj", min_frames=3, allow_1d=True)
    velocity = finite_velocity(values, frame_rate)
    speed = np.abs(velocity) if velocity.ndim == 1 else np.linalg.norm(velocity, axis=1)
    if not np.any(speed > 0.0):
        raise InputError("the trajectory does not move: its speed is zero throughout", field="traj")
    time = np.linspace(0.0, 1.0, speed.size)
    weight = speed / np.sum(speed)
    mean = float(np.sum(weight * time))
    spread = float(np.sqrt(np.sum(weight * (time - mean) ** 2)))
    skewness = float(np.sum(weight * (time - mean) ** 3)) / spread**3
    peak = int(np.argmax(speed))
    return VelocityProfile(speed, peak / (speed.size - 1), skewness, float(speed[peak]))


def path_straightness(points: ArrayLike) -> float:
    """Share of the variance of a 3-D path on its first principal component (1 = collinear points).

    The thesis's measure of a reach: PCA of the hand positions; real reaches give over 98 %.

    Parameters
    ----------
    points : array, shape (n, 3), n >= 2, any length unit

    Returns
    -------
    float in [1/3, 1]
    """
    centred = _points(points, "points")
    centred = centred - centred.mean(axis=0)
    variances = np.linalg.svd(centred, compute_uv=False) ** 2
    total = float(np.sum(variances))
    if total <= 0.0:
        raise InputError("points do not move: the path has no direction", field="points")
    return float(variances[0] / total)


def max_hand_height_frame(points: ArrayLike, up_axis: int) -> int:
    """Frame at which the hand is highest (first one on ties).

    Parameters
    ----------
    points : array, shape (n, 3)
    up_axis : int in 0..2
        Column of ``points`` that points up (2 for NAO's Z-up frame, 1 for Y-up BVH).

    Returns
    -------
    int, frame index in 0..n-1
    """
    path = _points(points, "points")
    if isinstance(up_axis, bool) or not isinstance(up_axis, int | np.integer) or not 0 <= up_axis <= 2:
        raise InputError(f"up_axis must be 0, 1 or 2, got {up_axis!r}", field="up_axis")
    return int(np.argmax(path[:, up_axis]))


# --------------------------------------------------------------------------------------------- validation


def _trajectory(traj: ArrayLike, name: str, *, min_frames: int, allow_1d: bool = False) -> FloatArray:
    try:
        values = np.array(traj, dtype=np.float64)
    except (TypeError, ValueError) as exc:
        raise InputError(f"{name} must be a numeric array: {exc}", field=name) from None
    shapes = (1, 2) if allow_1d else (2,)
    if values.ndim not in shapes or values.shape[0] < min_frames or values.size == 0:
        raise InputError(f"{name} must have shape (n_frames >= {min_frames}, n_dof), got {values.shape}", field=name)
    if not np.all(np.isfinite(values)):
        raise InputError(f"{name} contains non-finite values (NaN or inf)", field=name)
    return values


def _points(points: ArrayLike, name: str) -> FloatArray:
    values = _trajectory(points, name, min_frames=2)
    if values.shape[1] != 3:
        raise InputError(f"{name} must have shape (n, 3), got {values.shape}", field=name)
    return values


def _difference(generated: ArrayLike, reference: ArrayLike) -> FloatArray:
    made = _trajectory(generated, "generated", min_frames=1)
    real = _trajectory(reference, "reference", min_frames=1)
    if made.shape != real.shape:
        raise InputError(
            f"generated {made.shape} and reference {real.shape} trajectories differ in shape", field="reference"
        )
    return made - real


def _rate(frame_rate: float) -> float:
    try:
        rate = float(frame_rate)
    except (TypeError, ValueError):
        raise InputError(f"frame_rate must be a number of Hz, got {frame_rate!r}", field="frame_rate") from None
    if not math.isfinite(rate) or rate <= 0.0:
        raise InputError(f"frame_rate must be a positive number of Hz, got {frame_rate!r}", field="frame_rate")
    return rate
