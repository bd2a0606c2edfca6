"""Sampled plans in a plan's Rerun recording: the samples as a fan of thin curves around the plan, in the plan's
own position plots (``{plan entity}/position/{dof}/samples``, beside ``.../plan``)."""

from __future__ import annotations

from collections.abc import Sequence

import numpy as np
import rerun as rr

from fpca.arrays import FloatArray
from fpca.errors import InputError
from service.recording.stream import Colour, send_curves

FAN_COLOUR: Colour = (31, 119, 180)  # the plan's blue family, drawn thin under it
FAN_WIDTH = 0.75


def checked_samples(samples: FloatArray, dof_names: Sequence[str]) -> FloatArray:
    """``samples`` as float64 (n, n_frames, n_dof), rad; raises InputError when the shape does not fit the DOF."""
    X = np.asarray(samples, dtype=np.float64)
    if X.ndim != 3 or X.shape[2] != len(dof_names):
        raise InputError(f"samples must be (n, n_frames, {len(dof_names)}), got {X.shape}", field="samples")
    return X


def log_samples(stream: rr.RecordingStream, plan_entity: str, samples: FloatArray, dof_names: Sequence[str],
                frame_rate: float | None = None) -> None:
    """The samples (n, n_frames, n_dof), rad, under ``{plan_entity}/position/{dof}/samples``: per DOF one wide
    entity of n series (``sample 0`` ...), logged in bulk on the plan's timelines (``t`` with ``frame_rate``, Hz)."""
    X = checked_samples(samples, dof_names)
    names = [f"sample {i}" for i in range(X.shape[0])]
    for j, dof in enumerate(dof_names):
        send_curves(stream, f"{plan_entity}/position/{rr.escape_entity_path_part(dof)}/samples", X[:, :, j].T, names,
                    [FAN_COLOUR] * len(names), frame_rate, [FAN_WIDTH] * len(names))
