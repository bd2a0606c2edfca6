"""The motion data model: a trial is one recording, a motion set is trials sharing a DOF layout."""

from __future__ import annotations

from collections.abc import Iterable, Iterator, Sequence
from dataclasses import dataclass, field, replace

import numpy as np

from fpca.arrays import FloatArray
from fpca.errors import InputError

KNOWN_UNITS = frozenset({"rad", "deg", "unit", "m", "cm", "mm", "N"})
MIN_FRAMES = 4


@dataclass(frozen=True, eq=False)
class Trial:
    """One recorded motion.

    Attributes
    ----------
    data : array, shape (n_frames, n_dof)
        Joint values per frame, in ``units`` (one unit per DOF). Read-only.
    dof_names : tuple of str, length n_dof
    units : tuple of str, length n_dof, each in ``KNOWN_UNITS``
    frame_rate : float, Hz
    label : str
        Motion class (e.g. a style or grasp type).
    source : str
        Where it came from (file path, or ``file#index``).
    meta : dict
        Anything else a reader wants to keep (e.g. the skeleton of a BVH trial).
    """

    data: FloatArray
    dof_names: tuple[str, ...]
    units: tuple[str, ...]
    frame_rate: float
    label: str = ""
    source: str = ""
    meta: dict[str, object] = field(default_factory=dict, repr=False)

    def __post_init__(self) -> None:
        data = np.array(self.data, dtype=np.float64, copy=True)
        where = self.source or None
        if data.ndim != 2:
            raise InputError(f"trial data must be 2-D (n_frames, n_dof), got shape {data.shape}", source=where)
        n_frames, n_dof = data.shape
        if len(self.dof_names) != n_dof:
            raise InputError(
                f"{len(self.dof_names)} DOF names for {n_dof} data columns", source=where, field="dof_names"
            )
        if len(self.units) != n_dof:
            raise InputError(f"{len(self.units)} units for {n_dof} data columns", source=where, field="units")
        unknown = sorted(set(self.units) - KNOWN_UNITS)
        if unknown:
            raise InputError(
                f"unknown unit(s) {unknown}; known: {sorted(KNOWN_UNITS)}", source=where, field="units"
            )
        if n_frames < MIN_FRAMES:
            raise InputError(f"too few frames: {n_frames} (need at least {MIN_FRAMES})", source=where)
        bad = ~np.isfinite(data)
        if bad.any():
            frame, dof = np.argwhere(bad)[0]
            raise InputError(
                f"{int(bad.sum())} non-finite value(s); first at frame {frame}, DOF {self.dof_names[dof]!r}",
                source=where,
                field=self.dof_names[dof],
            )
        if not (np.isfinite(self.frame_rate) and self.frame_rate > 0):
            raise InputError(f"frame rate must be positive, got {self.frame_rate}", source=where)
        data.setflags(write=False)
        object.__setattr__(self, "data", data)
        object.__setattr__(self, "dof_names", tuple(self.dof_names))
        object.__setattr__(self, "units", tuple(self.units))
        object.__setattr__(self, "frame_rate", float(self.frame_rate))

    @property
    def n_frames(self) -> int:
        return int(self.data.shape[0])

    @property
    def n_dof(self) -> int:
        return int(self.data.shape[1])

    @property
    def duration(self) -> float:
        """Seconds from the first to the last frame."""
        return (self.n_frames - 1) / self.frame_rate

    @property
    def name(self) -> str:
        """A short name: the file stem of the source."""
        base = self.source.replace("\\", "/").rsplit("/", 1)[-1]
        for suffix in (".gz", ".bvh", ".csv", ".mat"):
            base = base.removesuffix(suffix)
        return base

    def with_data(self, data: FloatArray, frame_rate: float | None = None, **meta: object) -> Trial:
        """A copy with new frames (same DOF layout), e.g. after resampling."""
        merged = {**self.meta, **meta}
        return replace(self, data=data, frame_rate=self.frame_rate if frame_rate is None else frame_rate,
                       meta=merged)


@dataclass(frozen=True, eq=False)
class MotionSet:
    """Trials sharing one DOF layout (names and units)."""

    trials: tuple[Trial, ...]

    def __init__(self, trials: Iterable[Trial]) -> None:
        trials = tuple(trials)
        if not trials:
            raise InputError("a motion set needs at least one trial")
        first = trials[0]
        for t in trials[1:]:
            if t.dof_names != first.dof_names or t.units != first.units:
                raise InputError(
                    f"ragged DOF layout: {t.dof_names}/{t.units} differs from "
                    f"{first.dof_names}/{first.units} of {first.source or 'the first trial'}",
                    source=t.source or None,
                    field="dof_names",
                )
        object.__setattr__(self, "trials", trials)

    def __len__(self) -> int:
        return len(self.trials)

    def __iter__(self) -> Iterator[Trial]:
        return iter(self.trials)

    def __getitem__(self, i: int) -> Trial:
        return self.trials[i]

    @property
    def dof_names(self) -> tuple[str, ...]:
        return self.trials[0].dof_names

    @property
    def units(self) -> tuple[str, ...]:
        return self.trials[0].units

    @property
    def n_dof(self) -> int:
        return self.trials[0].n_dof

    @property
    def labels(self) -> tuple[str, ...]:
        return tuple(t.label for t in self.trials)

    @property
    def classes(self) -> tuple[str, ...]:
        """Distinct labels in first-seen order."""
        return tuple(dict.fromkeys(self.labels))

    def subset(self, indices: Sequence[int]) -> MotionSet:
        return MotionSet(self.trials[i] for i in indices)

    def of_class(self, label: str) -> MotionSet:
        return MotionSet(t for t in self.trials if t.label == label)

    def stacked(self) -> FloatArray:
        """All frames of all trials, shape (sum n_frames, n_dof); equal lengths not required."""
        return np.vstack([t.data for t in self.trials])

    def as_array(self) -> FloatArray:
        """Shape (n_trials, n_frames, n_dof); the trials must share a length (length-normalise first)."""
        lengths = {t.n_frames for t in self.trials}
        if len(lengths) != 1:
            raise InputError(f"trials have different lengths {sorted(lengths)}; length-normalise first")
        return np.stack([t.data for t in self.trials])


def as_motion_set(X: MotionSet | Trial | Iterable[Trial]) -> MotionSet:
    """A motion set from itself, one trial or trials (scikit-learn's cross-validation indexes a MotionSet
    into a list of trials)."""
    if isinstance(X, MotionSet):
        return X
    if isinstance(X, Trial):
        return MotionSet([X])
    trials = list(X)
    if not all(isinstance(t, Trial) for t in trials):
        raise InputError("X must be a MotionSet or a sequence of Trial objects", field="X")
    return MotionSet(trials)
