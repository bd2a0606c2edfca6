"""Glove calibration: each sensor's raw range mapped to [0, 1], as in the thesis's 5DT workflow.

The range of every sensor is taken from a calibration recording in which the hand opens and closes
fully (:meth:`GloveCalibration.from_recording`; from a glove CSV file:
:func:`~fpca.io.glove_csv.read_glove_calibration`), or given (:meth:`GloveCalibration.from_minmax`).
"""

from __future__ import annotations

from collections.abc import Sequence
from dataclasses import dataclass, replace

import numpy as np
from numpy.typing import ArrayLike

from fpca.arrays import FloatArray
from fpca.errors import InputError
from fpca.motion import Trial


@dataclass(frozen=True, eq=False)
class GloveCalibration:
    """Per-sensor raw range of a glove, mapping raw values to [0, 1] (the 5DT calibration workflow).

    Attributes
    ----------
    mins, maxs : array, shape (n_sensors,)
        Raw value of each sensor with the hand fully open / fully closed (raw units). Read-only.
    dof_names : tuple of str or None
        Sensor names the calibration was made for; when given, :meth:`apply` checks them.
    source : str
        Where the ranges came from (the calibration recording), for error messages.
    """

    mins: FloatArray
    maxs: FloatArray
    dof_names: tuple[str, ...] | None = None
    source: str = ""

    def __post_init__(self) -> None:
        mins = np.array(self.mins, dtype=np.float64, copy=True).reshape(-1)
        maxs = np.array(self.maxs, dtype=np.float64, copy=True).reshape(-1)
        where = self.source or None
        if mins.shape != maxs.shape or mins.size == 0:
            raise InputError(f"{mins.size} minima for {maxs.size} maxima", source=where)
        if self.dof_names is not None and len(self.dof_names) != mins.size:
            raise InputError(f"{len(self.dof_names)} sensor names for {mins.size} ranges", source=where)
        if not (np.isfinite(mins).all() and np.isfinite(maxs).all()):
            raise InputError("calibration ranges must be finite", source=where)
        flat = np.flatnonzero(maxs <= mins)
        if flat.size:
            j = int(flat[0])
            name = self.dof_names[j] if self.dof_names is not None else f"sensor_{j}"
            raise InputError(
                f"zero range sensor {name!r}: max {maxs[j]:g} <= min {mins[j]:g}; the "
                "calibration recording must open and close the hand fully",
                source=where,
                field=name,
            )
        mins.setflags(write=False)
        maxs.setflags(write=False)
        object.__setattr__(self, "mins", mins)
        object.__setattr__(self, "maxs", maxs)
        if self.dof_names is not None:
            object.__setattr__(self, "dof_names", tuple(self.dof_names))

    @classmethod
    def from_minmax(
        cls, mins: ArrayLike, maxs: ArrayLike, dof_names: Sequence[str] | None = None
    ) -> GloveCalibration:
        """A calibration from known per-sensor ranges, each of shape (n_sensors,), raw units."""
        return cls(
            np.asarray(mins, dtype=np.float64),
            np.asarray(maxs, dtype=np.float64),
            None if dof_names is None else tuple(dof_names),
        )

    @classmethod
    def from_recording(cls, recording: Trial) -> GloveCalibration:
        """The per-sensor min/max of a calibration recording (the user opens and closes the hand).

        A recording in a glove CSV file is read by :func:`~fpca.io.glove_csv.read_glove_calibration`.
        """
        if not isinstance(recording, Trial):  # a path: the file readers live in fpca.io.glove_csv
            raise TypeError(f"from_recording takes a Trial, not {type(recording).__name__}; read a glove CSV "
                            "recording with fpca.io.read_glove_calibration(path)")
        return cls(
            recording.data.min(axis=0),
            recording.data.max(axis=0),
            recording.dof_names,
            source=recording.source,
        )

    @property
    def n_sensors(self) -> int:
        return int(self.mins.size)

    def apply(self, trial: Trial) -> Trial:
        """The trial with every sensor mapped to ``(raw - min) / (max - min)``, clipped to [0, 1].

        Returns a trial of the same shape (n_frames, n_sensors) with units ``"unit"``.
        """
        if trial.n_dof != self.n_sensors:
            raise InputError(
                f"calibration has {self.n_sensors} sensors, the trial {trial.n_dof}",
                source=trial.source or None,
            )
        if self.dof_names is not None and trial.dof_names != self.dof_names:
            raise InputError(
                f"sensor names {list(trial.dof_names)} differ from the calibration's {list(self.dof_names)}",
                source=trial.source or None,
                field="dof_names",
            )
        scaled = np.clip((trial.data - self.mins) / (self.maxs - self.mins), 0.0, 1.0)
        meta = {**trial.meta, "calibration": self.source or "min/max"}
        return replace(trial, data=scaled, units=("unit",) * trial.n_dof, meta=meta)
