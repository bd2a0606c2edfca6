"""Baseline trajectories the planner is compared with: linear, cubic and quintic (minimum-jerk) interpolation.

Each baseline passes through the constraint poses at the constraint frames (start, via points, end) and is
piecewise: one polynomial per segment between consecutive constraint frames ("knots"), in normalised segment
time ``s = (frame - f_a) / (f_b - f_a)`` in [0, 1]. They differ only in how many time derivatives they pin at the
knots (thesis chapter 5):

- linear: none (a straight line in joint space per segment);
- cubic: the velocity, zero unless given (the thesis's cubic with "zero end velocity");
- quintic: velocity and acceleration, zero unless given (a rest-to-rest minimum-jerk move per segment).

All three are Hermite interpolation of order 0, 1 and 2, so they share one evaluator. Knot velocities and
accelerations are per second (rad/s, rad/s^2 for joints), so giving them needs the frame rate; so does asking
for a derivative of the trajectory instead of its positions (``derivative=1`` gives analytic velocities).
"""

from __future__ import annotations

import math
from collections.abc import Callable, Sequence
from functools import lru_cache

import numpy as np
from numpy.typing import ArrayLike

from fpca.arrays import FloatArray
from fpca.errors import InputError

BASELINES = ("linear", "cubic", "quintic")


# --------------------------------------------------------------------------------------------- public API


def linear_trajectory(
    frames: Sequence[int] | ArrayLike,
    poses: ArrayLike,
    n_frames: int,
    *,
    derivative: int = 0,
    frame_rate: float | None = None,
) -> FloatArray:
    """Piecewise linear trajectory through ``poses`` at ``frames``.

    Parameters
    ----------
    frames : sequence of int, length n_knots >= 2
        Constraint frames, strictly increasing, first 0, last ``n_frames - 1``.
    poses : array, shape (n_knots, n_dof)
        Pose at each constraint frame, any unit (rad for joints).
    n_frames : int >= 2
    derivative : int in 0..3
        0 gives positions; 1 gives the (piecewise constant) velocity per second, taken from the segment that
        starts at a knot (the last frame uses the last segment); 2 and 3 give zeros.
    frame_rate : float, Hz
        Needed only when ``derivative > 0``.

    Returns
    -------
    array, shape (n_frames, n_dof)
        Unit of ``poses`` per second**derivative, on frames 0..n_frames-1.
    """
    knots, values = _knots(frames, poses, n_frames)
    return _piecewise_hermite(knots, [values], n_frames, derivative, frame_rate)


def cubic_trajectory(
    frames: Sequence[int] | ArrayLike,
    poses: ArrayLike,
    n_frames: int,
    *,
    velocities: ArrayLike | None = None,
    derivative: int = 0,
    frame_rate: float | None = None,
) -> FloatArray:
    """Piecewise cubic trajectory through ``poses`` with set (by default zero) velocities at every knot.

    Parameters
    ----------
    frames : sequence of int, length n_knots >= 2
        Constraint frames, strictly increasing, first 0, last ``n_frames - 1``.
    poses : array, shape (n_knots, n_dof)
        Pose at each constraint frame (rad for joints).
    n_frames : int >= 2
    velocities : array, shape (n_knots, n_dof), optional
        Velocity at each knot, unit of ``poses`` per second; default zero (the thesis's cubic baseline).
        Needs ``frame_rate``.
    derivative : int in 0..3
        0 gives positions, 1 velocities, 2 accelerations, 3 jerk (analytic, per second**derivative).
    frame_rate : float, Hz
        Needed when ``velocities`` are given or ``derivative > 0``.

    Returns
    -------
    array, shape (n_frames, n_dof)
    """
    knots, values = _knots(frames, poses, n_frames)
    rates = _knot_derivatives(velocities, values.shape, "velocities", frame_rate)
    return _piecewise_hermite(knots, [values, rates], n_frames, derivative, frame_rate)


def quintic_trajectory(
    frames: Sequence[int] | ArrayLike,
    poses: ArrayLike,
    n_frames: int,
    *,
    velocities: ArrayLike | None = None,
    accelerations: ArrayLike | None = None,
    derivative: int = 0,
    frame_rate: float | None = None,
) -> FloatArray:
    """Piecewise quintic trajectory: with the default zero knot velocities and accelerations each segment is the
    rest-to-rest minimum-jerk move ``p_a + (p_b - p_a) (10 s^3 - 15 s^4 + 6 s^5)``.

    Parameters
    ----------
    frames : sequence of int, length n_knots >= 2
        Constraint frames, strictly increasing, first 0, last ``n_frames - 1``.
    poses : array, shape (n_knots, n_dof)
        Pose at each constraint frame (rad for joints).
    n_frames : int >= 2
    velocities : array, shape (n_knots, n_dof), optional
        Knot velocities, unit of ``poses`` per second; default zero. Needs ``frame_rate``.
    accelerations : array, shape (n_knots, n_dof), optional
        Knot accelerations, unit of ``poses`` per second^2; default zero. Needs ``frame_rate``.
    derivative : int in 0..3
        0 gives positions, 1 velocities, 2 accelerations, 3 jerk (analytic, per second**derivative).
    frame_rate : float, Hz
        Needed when knot velocities / accelerations are given or ``derivative > 0``.

    Returns
    -------
    array, shape (n_frames, n_dof)
    """
    knots, values = _knots(frames, poses, n_frames)
    rates = _knot_derivatives(velocities, values.shape, "velocities", frame_rate)
    curvatures = _knot_derivatives(accelerations, values.shape, "accelerations", frame_rate)
    return _piecewise_hermite(knots, [values, rates, curvatures], n_frames, derivative, frame_rate)


def baseline(
    name: str,
    frames: Sequence[int] | ArrayLike,
    poses: ArrayLike,
    n_frames: int,
    *,
    derivative: int = 0,
    frame_rate: float | None = None,
) -> FloatArray:
    """The baseline called ``name`` ("linear", "cubic" or "quintic") with zero knot velocities/accelerations.

    Parameters and result as for :func:`linear_trajectory`; array shape (n_frames, n_dof).
    """
    makers: dict[str, Callable[..., FloatArray]] = {
        "linear": linear_trajectory,
        "cubic": cubic_trajectory,
        "quintic": quintic_trajectory,
    }
    if name not in makers:
        raise InputError(f"unknown baseline {name!r}; choose one of {', '.join(BASELINES)}", field="name")
    return makers[name](frames, poses, n_frames, derivative=derivative, frame_rate=frame_rate)


# --------------------------------------------------------------------------------------------- validation


def _knots(frames: Sequence[int] | ArrayLike, poses: ArrayLike, n_frames: int) -> tuple[np.ndarray, FloatArray]:
    """Validated knot frames (int, (n_knots,)) and poses (float, (n_knots, n_dof))."""
    if isinstance(n_frames, bool) or not isinstance(n_frames, int | np.integer) or n_frames < 2:
        raise InputError(f"n_frames must be an integer >= 2, got {n_frames!r}", field="n_frames")
    try:
        raw = np.asarray(frames, dtype=np.float64)
    except (TypeError, ValueError) as exc:
        raise InputError(f"frames must be a sequence of integers: {exc}", field="frames") from None
    if raw.ndim != 1 or raw.size < 2:
        raise InputError(f"frames must be a 1-D sequence of >= 2 frames, got shape {raw.shape}", field="frames")
    if not np.all(np.isfinite(raw)) or np.any(raw != np.round(raw)):
        raise InputError(f"frames must be integers, got {raw.tolist()}", field="frames")
    knots = raw.astype(np.intp)
    if np.any(np.diff(knots) <= 0):
        raise InputError(f"frames must be strictly increasing, got {knots.tolist()}", field="frames")
    if knots[0] != 0 or knots[-1] != n_frames - 1:
        raise InputError(
            f"frames must start at 0 and end at n_frames - 1 = {n_frames - 1}, got {knots.tolist()}", field="frames"
        )
    values = _finite_matrix(poses, "poses")
    if values.shape[0] != knots.size:
        raise InputError(f"poses has {values.shape[0]} rows for {knots.size} frames", field="poses")
    return knots, values


def _finite_matrix(array: ArrayLike, name: str) -> FloatArray:
    try:
        values = np.array(array, dtype=np.float64)
    except (TypeError, ValueError) as exc:
        raise InputError(f"{name} must be a numeric array: {exc}", field=name) from None
    if values.ndim != 2 or values.shape[1] < 1:
        raise InputError(f"{name} must have shape (n_knots, n_dof), got {values.shape}", field=name)
    if not np.all(np.isfinite(values)):
        raise InputError(f"{name} contain non-finite values (NaN or inf)", field=name)
    return values


def _knot_derivatives(
    given: ArrayLike | None, shape: tuple[int, ...], name: str, frame_rate: float | None
) -> FloatArray:
    """Knot velocities or accelerations, per second; zeros when not given."""
    if given is None:
        return np.zeros(shape)
    values = _finite_matrix(given, name)
    if values.shape != shape:
        raise InputError(f"{name} must have the shape of poses {shape}, got {values.shape}", field=name)
    if frame_rate is None:
        raise InputError(f"{name} are per second: give frame_rate too", field="frame_rate")
    return values


def _check_rate(derivative: int, frame_rate: float | None) -> float:
    """Frame rate in Hz (1.0 when only positions are asked for and none was given)."""
    if isinstance(derivative, bool) or not isinstance(derivative, int | np.integer) or not 0 <= derivative <= 3:
        raise InputError(f"derivative must be 0, 1, 2 or 3, got {derivative!r}", field="derivative")
    if frame_rate is None:
        if derivative > 0:
            raise InputError("derivatives are per second: give frame_rate", field="frame_rate")
        return 1.0
    rate = float(frame_rate)
    if not math.isfinite(rate) or rate <= 0.0:
        raise InputError(f"frame_rate must be a positive number of Hz, got {frame_rate!r}", field="frame_rate")
    return rate


# --------------------------------------------------------------------------------------------- evaluation


@lru_cache(maxsize=4)
def _hermite_coefficients(order: int) -> FloatArray:
    """Matrix C, shape (2 order + 2, 2 order + 2): monomial coefficients of the segment polynomial in s are
    ``C @ [p_a, p_a', .., p_a^(order), p_b, p_b', .., p_b^(order)]`` (derivatives with respect to s).

    Built by inverting the boundary conditions rather than typed in, so each order is right by construction.
    """
    n_coef = 2 * order + 2
    boundary = np.zeros((n_coef, n_coef))
    for end, s in enumerate((0.0, 1.0)):
        for k in range(order + 1):
            boundary[end * (order + 1) + k] = _monomial_derivatives(np.array([s]), n_coef, k)[0]
    coefficients: FloatArray = np.linalg.inv(boundary).astype(np.float64)
    coefficients.setflags(write=False)
    return coefficients


def _monomial_derivatives(s: FloatArray, n_coef: int, k: int) -> FloatArray:
    """k-th derivative of the monomials 1, s, .., s^(n_coef - 1) at each s: shape (len(s), n_coef)."""
    rows = np.zeros((s.size, n_coef))
    for j in range(k, n_coef):
        rows[:, j] = math.perm(j, k) * s ** (j - k)
    return rows


def _piecewise_hermite(
    knots: np.ndarray, knot_derivatives: list[FloatArray], n_frames: int, derivative: int, frame_rate: float | None
) -> FloatArray:
    """Evaluate the piecewise Hermite interpolant on frames 0..n_frames-1.

    ``knot_derivatives[k]`` holds the k-th time derivative at the knots (per second^k), each (n_knots, n_dof).
    """
    rate = _check_rate(derivative, frame_rate)
    order = len(knot_derivatives) - 1
    spans = np.diff(knots).astype(np.float64)  # segment lengths in frames
    # d^k p / ds^k = T^k d^k p / dt^k with T the segment duration in seconds.
    scaled = [
        np.stack([d[:-1] * (spans[:, None] / rate) ** k for k, d in enumerate(knot_derivatives)], axis=1),
        np.stack([d[1:] * (spans[:, None] / rate) ** k for k, d in enumerate(knot_derivatives)], axis=1),
    ]
    conditions = np.concatenate(scaled, axis=1)  # (n_segments, 2 order + 2, n_dof)
    coefficients = np.einsum("cb,sbd->scd", _hermite_coefficients(order), conditions)
    frame = np.arange(n_frames)
    segment = np.clip(np.searchsorted(knots, frame, side="right") - 1, 0, spans.size - 1)
    s = (frame - knots[segment]) / spans[segment]
    basis = _monomial_derivatives(s, 2 * order + 2, derivative)
    per_second = (rate / spans[segment, None]) ** derivative  # d/ds -> d/dt on each frame's segment
    values: FloatArray = np.einsum("fc,fcd->fd", basis, coefficients[segment]) * per_second
    if derivative <= order:
        # The polynomials meet the knots only to rounding; constraints should hold to the bit.
        values[knots] = knot_derivatives[derivative]
    return values
