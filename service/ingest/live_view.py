"""Ingested frames on the service's live Rerun stream, as they arrive.

Entities per trial (``{dataset}/{trial}``)::

    /ingest/{dataset}/{trial}/values      Scalars, one wide entity: every DOF of every frame (names static)
    /ingest/{dataset}/{trial}/skeleton    Points3D, the joints (file's length unit), when a skeleton came
    /ingest/{dataset}/{trial}/bones       LineStrips3D, parent -> child segments

on the timelines ``frame`` (the frame's ``seq``) and ``t`` (seconds, seq / frame rate). Batches go out with
``send_columns`` (one call per batch and entity, not one ``log`` per frame).
"""

from __future__ import annotations

import threading
import time
from typing import TYPE_CHECKING, Protocol

import numpy as np
import rerun as rr

from fpca.io.bvh import BvhMotion, Skeleton, forward_kinematics

if TYPE_CHECKING:
    from service.live import LiveRecording

ROOT = "/ingest"
LIVE_INTERVAL_S = 0.25  # frames go to the viewer at most this often per trial (each send costs ~1 ms)


def entity(dataset: str, trial: str) -> str:
    return f"{ROOT}/{dataset}/{trial}"


def log_start(live: LiveRecording | None, dataset: str, trial: str, dof_names: list[str],
              skeleton: bool = False) -> None:
    """Name the series of a new trial (static); a skeleton's space is Y up, as BVH is."""
    if live is None:
        return

    def write(rec: rr.RecordingStream) -> None:
        rec.log(f"{entity(dataset, trial)}/values", rr.SeriesLines(names=dof_names), static=True)
        if skeleton:
            rec.log(ROOT, rr.ViewCoordinates.RIGHT_HAND_Y_UP, static=True)

    live.log(write)


def log_frames(live: LiveRecording | None, dataset: str, trial: str, first_seq: int, frames: np.ndarray,
               frame_rate: float, skeleton: Skeleton | None) -> None:
    """One batch of frames (n, n_dof) whose first is ``first_seq``; the skeleton animated when there is one."""
    if live is None or len(frames) == 0:
        return
    n, n_dof = frames.shape
    seqs = np.arange(first_seq, first_seq + n)
    indexes = [rr.TimeColumn("frame", sequence=seqs), rr.TimeColumn("t", duration=seqs / frame_rate)]
    base = entity(dataset, trial)
    positions = _joint_positions(skeleton, frames, frame_rate) if skeleton is not None else None

    def write(rec: rr.RecordingStream) -> None:
        rec.send_columns(f"{base}/values", indexes=indexes,
                         columns=rr.Scalars.columns(scalars=frames.reshape(-1)).partition([n_dof] * n))
        if positions is not None and skeleton is not None:
            n_joints = positions.shape[1]
            rec.send_columns(f"{base}/skeleton", indexes=indexes,
                             columns=rr.Points3D.columns(positions=positions.reshape(-1, 3)).partition([n_joints] * n))
            bones = [(j.parent, i) for i, j in enumerate(skeleton.joints) if j.parent >= 0]
            strips = [positions[f, [p, c]] for f in range(n) for p, c in bones]
            rec.send_columns(f"{base}/bones", indexes=indexes,
                             columns=rr.LineStrips3D.columns(strips=strips).partition([len(bones)] * n))

    live.log(write)


class LiveTrial(Protocol):
    """What the live view needs of a trial being received (``service.core.ingest.OpenTrial`` is one)."""

    @property
    def dataset(self) -> str: ...
    @property
    def trial(self) -> str: ...
    @property
    def frame_rate(self) -> float: ...
    @property
    def skeleton(self) -> Skeleton | None: ...


class LiveBuffer:
    """Stored frames waiting to be logged live, per trial: sent every ``LIVE_INTERVAL_S`` (and when a trial
    ends), so a viewer sees a 4 Hz update of every trial whatever the frame rate."""

    def __init__(self) -> None:
        self._lock = threading.Lock()
        self._pending: dict[tuple[str, str], tuple[LiveTrial, int, list[np.ndarray]]] = {}
        self._due = 0.0

    def add(self, trial: LiveTrial, first_seq: int, frames: np.ndarray) -> None:
        with self._lock:
            key = (trial.dataset, trial.trial)
            if key in self._pending:
                self._pending[key][2].append(frames)
            else:
                self._pending[key] = (trial, first_seq, [frames])

    def send(self, live: LiveRecording | None, ended: LiveTrial | None = None) -> None:
        """Log what is due: everything once the interval has passed, else only the ``ended`` trial's frames."""
        now = time.monotonic()
        with self._lock:
            if now >= self._due:
                batches, self._pending = list(self._pending.values()), {}
                self._due = now + LIVE_INTERVAL_S
            elif ended is not None and (ended.dataset, ended.trial) in self._pending:
                batches = [self._pending.pop((ended.dataset, ended.trial))]
            else:
                return
        for t, seq, parts in batches:
            frames = parts[0] if len(parts) == 1 else np.concatenate(parts)
            log_frames(live, t.dataset, t.trial, seq, frames, t.frame_rate, t.skeleton)


def _joint_positions(skeleton: Skeleton, frames: np.ndarray, frame_rate: float) -> np.ndarray:
    """Global joint positions (n_frames, n_joints, 3) of a batch of BVH channel frames."""
    positions = forward_kinematics(BvhMotion(skeleton, frames, 1.0 / frame_rate))
    return np.stack([positions[j.name] for j in skeleton.joints], axis=1)
