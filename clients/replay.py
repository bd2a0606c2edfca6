"""Replay recordings over Zenoh as a mocap rig or data glove would stream them live: one trial per file (a
CyberGlove cell file holds several), each published on ``fpca/v1/ingest/{dataset}/{trial}`` at its frame rate.

    from clients.replay import read_trials, Replayer

    with Replayer("tcp/127.0.0.1:7447") as rig:
        for trial in read_trials(["dataset-2_raise-up-right-hand_normal_001.bvh.gz"]):
            rig.replay(trial, dataset="lab-2026-12-15", rate=1.0)

A BVH trial streams every channel with its skeleton (the hierarchy text); a glove recording streams its
sensors. While a trial streams the publisher holds a liveliness token on the trial's key, so the service
knows at once when it goes away. Messages go reliable and blocking (never dropped under congestion).
The message formats are in :mod:`service.ingest` (JSON, or the binary frames of
:func:`service.schemas.encode_frames`).
"""

from __future__ import annotations

import gzip
import json
import threading
from collections.abc import Callable, Iterable, Sequence
from dataclasses import dataclass, field
from pathlib import Path
from time import monotonic, sleep
from time import time as wall_time
from typing import Any

import numpy as np
import zenoh

from clients.zenoh_client import _chunk, _endpoints
from service.schemas import FRAMES_ENCODING, encode_frames
from service.zenoh_config import Mode, zenoh_config

ROOT = "fpca/v1"


@dataclass(frozen=True, eq=False)
class ReplayTrial:
    """One recording to stream: ``frames`` (n_frames, n_dof) as the file holds them (BVH: every channel, cm and
    deg), the start document's fields, and the trial's name."""

    name: str
    frames: np.ndarray
    dof_names: tuple[str, ...]
    units: tuple[str, ...]
    frame_rate: float
    label: str | None = None
    skeleton: str | None = None

    def start(self, token: str | None = None, classify_with: str | None = None) -> dict[str, Any]:
        doc: dict[str, Any] = {"dof_names": list(self.dof_names), "units": list(self.units),
                               "frame_rate": self.frame_rate}
        for key, value in (("label", self.label), ("skeleton", self.skeleton), ("classify_with", classify_with),
                           ("token", token)):
            if value is not None:
                doc[key] = value
        return doc


def read_trials(files: Iterable[str | Path]) -> list[ReplayTrial]:
    """The trials of BVH (``.bvh``, ``.bvh.gz``) and glove (``.csv``, ``.mat``) recordings, labelled as builds
    label them (a Bandai name's style, else the folder's name)."""
    from fpca.datasets.recordings import label_for, read_recording

    out = []
    for f in map(Path, files):
        label = label_for(f, f.parent)
        if f.name.lower().endswith((".bvh", ".bvh.gz")):
            out.append(_bvh_trial(f, label))
            continue
        trials = read_recording(f, label)
        for i, t in enumerate(trials):
            name = _stem(f) if len(trials) == 1 else f"{_stem(f)}-{i}"
            out.append(ReplayTrial(name, np.asarray(t.data), t.dof_names, t.units, t.frame_rate, t.label or None))
    return out


def _bvh_trial(path: Path, label: str) -> ReplayTrial:
    from fpca.io.bvh import ROTATION_CHANNELS, read_bvh

    motion = read_bvh(path)
    raw = path.read_bytes()
    text = (gzip.decompress(raw) if raw[:2] == b"\x1f\x8b" else raw).decode("utf-8-sig")
    hierarchy = text[:text.upper().index("\nMOTION")] + "\n"
    names = tuple(f"{j.name}.{c}" for j in motion.skeleton.joints for c in j.channels)
    units = tuple("deg" if c in ROTATION_CHANNELS else "cm" for j in motion.skeleton.joints for c in j.channels)
    return ReplayTrial(_stem(path), np.asarray(motion.frames), names, units, motion.frame_rate, label, hierarchy)


def _stem(path: Path) -> str:
    name = path.name
    for suffix in (".gz", ".bvh", ".csv", ".mat"):
        name = name.removesuffix(suffix)
    return name


@dataclass
class Replayed:
    """What one replay sent: frames and messages, and when each frame went out (``time.time()``, s)."""

    dataset: str
    trial: str
    n_frames: int = 0
    sent_at: list[float] = field(default_factory=list, repr=False)


class Replayer:
    """A Zenoh session that streams trials (one publisher and one liveliness token per trial)."""

    def __init__(self, connect: str | Sequence[str], mode: Mode = "client") -> None:
        self.session = zenoh.open(zenoh_config(mode=mode, connect=_endpoints(connect)))

    def replay(self, trial: ReplayTrial, dataset: str, *, rate: float = 1.0, binary: bool = False,
               frames_per_message: int = 1, token: str | None = None, classify_with: str | None = None,
               name: str | None = None, stop: threading.Event | None = None) -> Replayed:
        """Stream one trial: start, its frames at ``rate`` x the frame rate (``frames_per_message`` at a time),
        end. ``stop`` set: the stream stops where it is (no end message), as a publisher that dies would."""
        if not rate > 0:
            raise ValueError(f"rate must be positive, got {rate}")
        trial_name = _chunk(name or trial.name, "trial name")
        key = f"{ROOT}/ingest/{_chunk(dataset, 'dataset name')}/{trial_name}"
        done = Replayed(dataset, trial_name)
        token_ = self.session.liveliness().declare_token(key)
        publisher = self.session.declare_publisher(key, congestion_control=zenoh.CongestionControl.BLOCK,
                                                   reliability=zenoh.Reliability.RELIABLE)
        try:
            publisher.put(json.dumps({"start": trial.start(token, classify_with)}).encode(),
                          encoding=zenoh.Encoding.APPLICATION_JSON)
            period = 1.0 / (trial.frame_rate * rate)
            t0 = monotonic()
            for first in range(0, len(trial.frames), frames_per_message):
                if stop is not None and stop.is_set():
                    return done
                last = min(first + frames_per_message, len(trial.frames))  # the chunk's end (the last may be short)
                delay = t0 + (last - 1) * period - monotonic()  # a message goes when its last frame is due
                if delay > 0:
                    sleep(delay)
                chunk = trial.frames[first:last]
                done.sent_at.extend([wall_time()] * len(chunk))
                if binary:
                    publisher.put(encode_frames(first, chunk), encoding=zenoh.Encoding(FRAMES_ENCODING))
                else:
                    values = chunk[0].tolist() if len(chunk) == 1 else chunk.tolist()
                    publisher.put(json.dumps({"seq": first, "values": values}).encode(),
                                  encoding=zenoh.Encoding.APPLICATION_JSON)
                done.n_frames += len(chunk)
            publisher.put(b'{"end": true}', encoding=zenoh.Encoding.APPLICATION_JSON)
        finally:
            publisher.undeclare()
            token_.undeclare()
        return done

    def replay_all(self, trials: Sequence[ReplayTrial], dataset: str, *, parallel: bool = False,
                   on_done: Callable[[Replayed], None] | None = None, **options: Any) -> list[Replayed]:
        """Stream trials one after another (as one performer would), or all at once (``parallel``)."""
        if not parallel:
            out = []
            for t in trials:
                out.append(self.replay(t, dataset, **options))
                if on_done is not None:
                    on_done(out[-1])
            return out
        results: list[Replayed | None] = [None] * len(trials)

        def one(i: int) -> None:
            results[i] = self.replay(trials[i], dataset, **options)

        threads = [threading.Thread(target=one, args=(i,), daemon=True) for i in range(len(trials))]
        for th in threads:
            th.start()
        for th in threads:
            th.join()
        return [r for r in results if r is not None]

    def close(self) -> None:
        self.session.close()

    def __enter__(self) -> Replayer:
        return self

    def __exit__(self, *_exc: object) -> None:
        self.close()
