"""What a plan request asks for: equality constraints, limits, objective; and what a plan reports back."""

from __future__ import annotations

from collections.abc import Callable, Sequence
from dataclasses import dataclass, field
from functools import cached_property
from numbers import Integral

import numpy as np

from fpca.arrays import FloatArray, read_only
from fpca.errors import InputError

KINDS = ("position", "velocity", "acceleration")
OBJECTIVES = ("velocity", "map", "mix", "warp")  # warp: map in registered time (fpca.planning.warp_planner)


class PlanError(InputError):
    """A request the kernels cannot meet; ``constraint`` names the offending constraint (as its request named it)
    or limit."""

    def __init__(self, message: str, *, constraint: str | None = None, field: str | None = None) -> None:
        self.constraint = constraint
        super().__init__(message, field=field)


def _array_key(a: FloatArray | None) -> tuple[object, ...] | None:
    """A hashable, NaN-aware value of an array (NaN == NaN here, as "free joint" equals "free joint")."""
    if a is None:
        return None
    return (a.shape, np.where(np.isnan(a), np.inf, a).tobytes(), np.isnan(a).tobytes())


@dataclass(frozen=True, eq=False)
class Constraint:
    """An equality constraint in joint space at one instant; an immutable value (read-only ``values``,
    equality and hash by value, NaN equal to NaN).

    Attributes
    ----------
    kind : "position" (rad), "velocity" (rad/s) or "acceleration" (rad/s^2)
    values : array, shape (n_dof,); NaN leaves that joint free
    frame : output frame index, or
    time : normalised time in [0, 1] (exactly one of ``frame`` / ``time``)
    name : how errors and residuals refer to it (default "<kind>@<frame or time>")

    Examples
    --------
    >>> start = position([0.1, -0.2, float("nan"), 0.5], frame=0, name="start")
    >>> start == position([0.1, -0.2, float("nan"), 0.5], frame=0, name="start")  # NaN: the joint is free
    True
    >>> start.values.flags.writeable
    False
    >>> PlanRequest(2, (start,)).objective, PlanRequest(2, (start,)) == PlanRequest(2, (start,))
    ('map', True)
    """

    kind: str
    values: FloatArray
    frame: int | None = None
    time: float | None = None
    name: str = ""

    def __post_init__(self) -> None:
        values = read_only(np.asarray(self.values, dtype=np.float64).reshape(-1))
        object.__setattr__(self, "values", values)
        if self.kind not in KINDS:
            raise InputError(f"constraint {self.label}: kind must be one of {KINDS}, got {self.kind!r}", field="kind")
        if (self.frame is None) == (self.time is None):
            raise InputError(f"constraint {self.label}: give exactly one of frame or time", field="frame")
        if self.frame is not None and (isinstance(self.frame, bool) or not isinstance(self.frame, Integral)):
            raise InputError(f"constraint {self.label}: frame must be an integer, got {self.frame!r}", field="frame")
        if self.time is not None and not 0.0 <= float(self.time) <= 1.0:
            raise InputError(f"constraint {self.label}: normalised time {self.time} is outside [0, 1]", field="time")
        if np.isinf(values).any():
            raise InputError(f"constraint {self.label}: values must be finite (NaN leaves a joint free)",
                             field="values")

    def _key(self) -> tuple[object, ...]:
        return (self.kind, _array_key(self.values), self.frame, self.time, self.name)

    def __eq__(self, other: object) -> bool:
        return isinstance(other, Constraint) and self._key() == other._key()

    def __hash__(self) -> int:
        return hash(self._key())

    @property
    def display_name(self) -> str:
        """How results name it: the bare name (``start``), or ``position at frame 0`` when unnamed."""
        if self.name:
            return self.name
        at = f"frame {self.frame}" if self.frame is not None else f"t={self.time}"
        return f"{self.kind} at {at}"

    @property
    def label(self) -> str:
        if self.name:
            return repr(self.name)
        at = f"frame {self.frame}" if self.frame is not None else f"t={self.time}"
        return f"'{self.kind} at {at}'"

    @property
    def deriv(self) -> int:
        return KINDS.index(self.kind)

    def tau(self, n_frames: int) -> float:
        """Normalised time of the constraint on an output of ``n_frames`` frames."""
        if self.frame is not None:
            if not 0 <= self.frame < n_frames:
                raise InputError(f"constraint {self.label}: frame {self.frame} is outside 0..{n_frames - 1}",
                                 field="frame")
            return self.frame / (n_frames - 1)
        assert self.time is not None
        return float(self.time)


def position(values: Sequence[float] | FloatArray, frame: int, name: str = "") -> Constraint:
    return Constraint("position", np.asarray(values, dtype=np.float64), frame=frame, name=name)


def velocity(values: Sequence[float] | FloatArray, frame: int, name: str = "") -> Constraint:
    return Constraint("velocity", np.asarray(values, dtype=np.float64), frame=frame, name=name)


def acceleration(values: Sequence[float] | FloatArray, frame: int, name: str = "") -> Constraint:
    return Constraint("acceleration", np.asarray(values, dtype=np.float64), frame=frame, name=name)


@dataclass(frozen=True, eq=False)
class PlanRequest:
    """One planning problem for a class's kernels; an immutable value (read-only limit arrays, equality
    and hash by value).

    Attributes
    ----------
    n_frames : output frames
    frame_rate : Hz; None takes ``(n_frames - 1) / duration``, and without a duration the class's median
        duration
    duration : seconds from first to last frame (alternative to ``frame_rate``)
    constraints : equality constraints
    joint_limits : array (n_dof, 2) rad, or None; met on every output frame
    velocity_limits : array (n_dof,) rad/s, or None; |velocity| bound on every output frame
    score_bounds : keep the weights inside the class's score region (min/max of its trials); off by default,
        as in the held-out evaluation (a few dozen trials' box rarely holds what new constraints need)
    objective : "map" (the default: most likely scores under the class's Gaussian score prior, which won
        the held-out evaluation), "velocity" (the thesis's: match the centroid's velocity shape) or "mix"
        (``weights`` = (velocity weight, prior weight))
    limit_stride : joint limits are first imposed on every ``limit_stride``-th frame, then on the frames
        found violated, until every frame is met
    """

    n_frames: int
    constraints: tuple[Constraint, ...] = ()
    frame_rate: float | None = None
    duration: float | None = None
    joint_limits: FloatArray | None = None
    velocity_limits: FloatArray | None = None
    score_bounds: bool = False
    objective: str = "map"
    weights: tuple[float, float] = (1.0, 1.0)
    limit_stride: int = 5

    def __post_init__(self) -> None:
        object.__setattr__(self, "constraints", tuple(self.constraints))
        for name in ("joint_limits", "velocity_limits"):
            value = getattr(self, name)
            if value is not None:
                object.__setattr__(self, name, read_only(value, np.float64))
        object.__setattr__(self, "weights", tuple(float(w) for w in self.weights))
        if isinstance(self.n_frames, bool) or not isinstance(self.n_frames, int | np.integer) or self.n_frames < 2:
            raise InputError(f"n_frames must be an integer >= 2, got {self.n_frames!r}", field="n_frames")
        if self.objective not in OBJECTIVES:
            raise InputError(f"objective must be one of {OBJECTIVES}, got {self.objective!r}", field="objective")
        if self.frame_rate is not None and self.duration is not None:
            raise InputError("give frame_rate or duration, not both", field="frame_rate")
        for name in ("frame_rate", "duration"):
            v = getattr(self, name)
            if v is not None and not (np.isfinite(v) and v > 0):
                raise InputError(f"{name} must be positive, got {v}", field=name)
        if min(self.weights) < 0 or sum(self.weights) <= 0:
            raise InputError(f"weights must be non-negative and not both zero, got {self.weights}", field="weights")
        if self.limit_stride < 1:
            raise InputError("limit_stride must be >= 1", field="limit_stride")

    def _key(self) -> tuple[object, ...]:
        return (self.n_frames, self.constraints, self.frame_rate, self.duration, _array_key(self.joint_limits),
                _array_key(self.velocity_limits), self.score_bounds, self.objective, self.weights, self.limit_stride)

    def __eq__(self, other: object) -> bool:
        return isinstance(other, PlanRequest) and self._key() == other._key()

    def __hash__(self) -> int:
        return hash(self._key())

    def duration_s(self, class_duration: float) -> float:
        if self.duration is not None:
            return float(self.duration)
        if self.frame_rate is not None:
            return (self.n_frames - 1) / float(self.frame_rate)
        return float(class_duration)


@dataclass(frozen=True)
class ConstraintResidual:
    """How well one constrained joint value was met."""

    constraint: str
    kind: str
    frame: int | float  # an integer; fractional only when the constraint was given in normalised time between frames
    joint: str
    target: float
    achieved: float

    @property
    def residual(self) -> float:
        return abs(self.achieved - self.target)


@dataclass(frozen=True, eq=False)
class PlanResult:
    """A planned trajectory and how it was found.

    Attributes
    ----------
    trajectory : array (n_frames, n_dof), rad
    velocities, accelerations : arrays (n_frames, n_dof), rad/s and rad/s^2 (analytic spline derivatives)
    weights : array (n_postures, n_harmonics), the harmonic scores w
    objective : name of the objective planned with, one of :data:`OBJECTIVES` (the request's)
    objective_value : value of that objective at the solution (``z' H z`` of the scaled weights)
    method : "closed-form" (equality-only fast path), "active-set" or "piqp"
    status : "solved" or PIQP's status name
    iterations : active-set iterations, or PIQP iterations summed over limit rounds (0 for the closed form)
    solve_time_s : wall time of ``plan``
    residual_labels, residual_targets, residual_achieved : per constrained joint value: (constraint, kind,
        frame (an integer unless given by a time between frames), joint), the target and the achieved value;
        ``residuals`` gives them as objects
    limit_frames : frames on which joint-limit rows were imposed (PIQP path)
    frame_rate : Hz
    """

    trajectory: FloatArray
    derivative: Callable[[int], FloatArray] = field(repr=False)  # r -> r-th time derivative, per second^r
    weights: FloatArray
    objective: str
    objective_value: float
    method: str
    status: str
    iterations: int
    solve_time_s: float
    residual_labels: tuple[tuple[str, str, int | float, str], ...]
    residual_targets: FloatArray
    residual_achieved: FloatArray
    limit_frames: tuple[int, ...]
    frame_rate: float
    dof_names: tuple[str, ...] = field(default=())

    @cached_property
    def velocities(self) -> FloatArray:
        """(n_frames, n_dof) rad/s, the analytic spline derivative (computed on first use)."""
        return self.derivative(1)

    @cached_property
    def accelerations(self) -> FloatArray:
        """(n_frames, n_dof) rad/s^2 (computed on first use)."""
        return self.derivative(2)

    @cached_property
    def residuals(self) -> tuple[ConstraintResidual, ...]:
        """One per constrained joint value."""
        return tuple(ConstraintResidual(label, kind, frame, joint, float(t), float(a))
                     for (label, kind, frame, joint), t, a in zip(self.residual_labels, self.residual_targets,
                                                                   self.residual_achieved, strict=True))

    @property
    def max_residual(self) -> float:
        diff = np.abs(self.residual_achieved - self.residual_targets)
        return float(diff.max()) if diff.size else 0.0

    @property
    def n_frames(self) -> int:
        return int(self.trajectory.shape[0])
