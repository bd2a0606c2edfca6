"""Hyper-parameter validation for the estimators, declared once per class (scikit-learn's contract).

An estimator's ``__init__`` only stores its keyword arguments; ``fit`` calls :func:`validate_params` with
the class's ``_parameter_constraints``, so a bad value fails at the boundary with a message that names the
parameter, what it must be and what it got:

>>> validate_params({"n_harmonics": Interval(int, 1, None)}, {"n_harmonics": 0}, "MotionKernels")
Traceback (most recent call last):
...
fpca.errors.InputError: field 'n_harmonics': MotionKernels: n_harmonics must be an integer >= 1, got 0
"""

from __future__ import annotations

import numbers
from collections.abc import Mapping, Sequence
from dataclasses import dataclass

from fpca.errors import InputError


@dataclass(frozen=True)
class Interval:
    """A real or integer number in [low, high] (``closed="both"``) or with open ends.

    ``kind`` is ``int`` (integers only; bools are not integers here) or ``float`` (any real number).
    ``None`` for an end leaves it unbounded.
    """

    kind: type
    low: float | None
    high: float | None
    closed: str = "both"  # "both", "left", "right" or "neither"

    def accepts(self, value: object) -> bool:
        if isinstance(value, bool):
            return False
        if self.kind is int and not isinstance(value, numbers.Integral):
            return False
        if not isinstance(value, numbers.Real) or value != value:  # NaN is no number here
            return False
        value = float(value)
        low_ok = self.low is None or (value >= self.low if self.closed in {"both", "left"} else value > self.low)
        high_ok = self.high is None or (value <= self.high if self.closed in {"both", "right"} else value < self.high)
        return bool(low_ok and high_ok)

    def describe(self) -> str:
        what = "an integer" if self.kind is int else "a number"
        if self.low is not None and self.high is not None:
            left = "[" if self.closed in {"both", "left"} else "("
            right = "]" if self.closed in {"both", "right"} else ")"
            return f"{what} in {left}{self.low:g}, {self.high:g}{right}"
        if self.low is not None:
            return f"{what} {'>=' if self.closed in {'both', 'left'} else '>'} {self.low:g}"
        if self.high is not None:
            return f"{what} {'<=' if self.closed in {'both', 'right'} else '<'} {self.high:g}"
        return what


@dataclass(frozen=True)
class Options:
    """One of a fixed set of values (e.g. strings naming a method)."""

    values: tuple[object, ...]

    def accepts(self, value: object) -> bool:
        return any(value == v and type(value) is type(v) for v in self.values)

    def describe(self) -> str:
        return "one of " + ", ".join(repr(v) for v in self.values)


@dataclass(frozen=True)
class IsBool:
    """``True`` or ``False`` (not 0/1, not strings)."""

    def accepts(self, value: object) -> bool:
        return isinstance(value, bool)

    def describe(self) -> str:
        return "True or False"


Constraint = Interval | Options | IsBool | None  # None: the value None is allowed


def validate_params(constraints: Mapping[str, Sequence[Constraint] | Constraint], params: Mapping[str, object],
                    owner: str) -> None:
    """Raise :class:`InputError` (``field`` = the parameter) for the first value no constraint accepts."""
    for name, allowed in constraints.items():
        options = tuple(allowed) if isinstance(allowed, Sequence) else (allowed,)
        value = params[name]
        if any(value is None if c is None else c.accepts(value) for c in options):
            continue
        described = " or ".join("None" if c is None else c.describe() for c in options)
        raise InputError(f"{owner}: {name} must be {described}, got {value!r}", field=name)
