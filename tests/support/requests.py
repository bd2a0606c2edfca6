"""Requests the service tests send: the thesis task (start / top / end of a real ``normal`` raise)."""

from __future__ import annotations

from pathlib import Path
from typing import Any

from fpca.datasets.bandai import load_bandai
from fpca.preprocess import length_normalise


def thesis_task(data_root: Path, n: int = 75) -> dict[str, Any]:
    """A plan request (wire JSON) through the first real ``normal`` raise, length-normalised to ``n`` frames: its
    poses at frames 0, n // 2 and n - 1 (rad), zero velocity at all three, 30 fps."""
    trial = length_normalise(load_bandai(data_root, styles=["normal"])[0], n).data
    frames = (0, n // 2, n - 1)
    cons = [{"kind": "position", "frame": f, "values": trial[f].tolist(), "name": name}
            for f, name in zip(frames, ("start", "top", "end"), strict=True)]
    cons += [{"kind": "velocity", "frame": f, "values": [0.0] * 4, "name": f"{name} velocity"}
             for f, name in zip(frames, ("start", "top", "end"), strict=True)]
    return {"class": "normal", "n_frames": n, "frame_rate": 30.0, "constraints": cons}
