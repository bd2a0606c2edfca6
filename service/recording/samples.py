"""Sampled plans in a plan's Rerun recording: the samples as a fan of thin curves around the plan, in the plan's
own position plots (``{plan entity}/position/{dof}/samples``, beside ``.../plan``)."""

from __future__ import annotations

from collections.abc import Sequence

import numpy as np
import rerun as rr

from fpca.arrays import FloatArray
from fpca.errors import InputError
from fpca.planning.constraints import PlanResult
from service.recording.plans import PLAN_APPLICATION_ID, PlanLayout
from service.recording.stream import Colour, close_stream, open_stream, recording_bytes, send_curves

FAN_COLOUR: Colour = (31, 119, 180)  # the plan's blue family, drawn thin under it
FAN_WIDTH = 0.75


def log_samples(stream: rr.RecordingStream, plan_entity: str, samples: FloatArray, dof_names: Sequence[str],
                frame_rate: float | None = None) -> None:
    """The samples (n, n_frames, n_dof), rad, under ``{plan_entity}/position/{dof}/samples``: per DOF one wide
    entity of n series (``sample 0`` ...), logged in bulk on the plan's timelines (``t`` with ``frame_rate``, Hz)."""
    X = np.asarray(samples, dtype=np.float64)
    if X.ndim != 3 or X.shape[2] != len(dof_names):
        raise InputError(f"samples must be (n, n_frames, {len(dof_names)}), got {X.shape}", field="samples")
    names = [f"sample {i}" for i in range(X.shape[0])]
    for j, dof in enumerate(dof_names):
        send_curves(stream, f"{plan_entity}/position/{rr.escape_entity_path_part(dof)}/samples", X[:, :, j].T, names,
                    [FAN_COLOUR] * len(names), frame_rate, [FAN_WIDTH] * len(names))


def plan_with_samples_bytes(result: PlanResult, plan_id: str, samples: FloatArray) -> bytes:
    """One plan's recording with its samples' fan, as the bytes of a finished ``.rrd`` (the plan's layout, as
    :func:`service.recording.plans.plan_recording_bytes` records it, plus :func:`log_samples`)."""
    layout = PlanLayout.of({"plan": result}, plan_id, None, None, None, None, None, None)

    def write(path: object) -> None:
        stream, target = open_stream(layout.blueprint(), "plan_with_samples_bytes", str(path), None,
                                     PLAN_APPLICATION_ID)
        layout.log(stream)
        log_samples(stream, layout.base, samples, layout.names, layout.frame_rate)
        close_stream(stream, target)

    return recording_bytes(write)
