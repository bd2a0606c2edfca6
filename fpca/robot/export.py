"""Writing and reading timestamped NAO joint trajectories (JSON or CSV, radians).

JSON layout::

    {"robot": "NAO", "chain": "RArm", "joint_names": ["RShoulderPitch", ...], "units": "rad",
     "frame_rate": 30.0, "time": [0.0, ...], "positions": [[q1, q2, q3, q4], ...],
     "limits": {"RShoulderPitch": [-2.0857, 2.0857], ...}}

CSV layout: a header ``time,RShoulderPitch,RShoulderRoll,RElbowYaw,RElbowRoll`` then one row per frame (time in
s, angles in rad). Numbers are written with ``repr`` so they read back bit for bit. A trajectory is written only
if every value lies within the arm's limits: a robot must never receive a command it cannot follow.
"""

from __future__ import annotations

import csv
import io
import json
import math
from pathlib import Path
from typing import Any

import numpy as np
from numpy.typing import ArrayLike

from fpca.arrays import FloatArray
from fpca.errors import InputError
from fpca.io.atomic import atomic_write_text
from fpca.io.text_file import read_text
from fpca.robot.nao import NAO_RIGHT, NaoArm, as_joint_array, check_limits

FORMATS = ("json", "csv")


def _positive_rate(frame_rate: float) -> float:
    try:
        rate = float(frame_rate)
    except (TypeError, ValueError):
        rate = math.nan
    if not (math.isfinite(rate) and rate > 0):
        raise InputError(f"frame_rate must be a positive number (Hz), got {frame_rate!r}", field="frame_rate")
    return rate


def _validated(q: ArrayLike, arm: NaoArm) -> FloatArray:
    arr = as_joint_array(q)
    if arr.shape[0] == 0:
        raise InputError("the trajectory has no frames", field="q")
    violations = check_limits(arr, arm)
    if violations:
        v = violations[0]
        raise InputError(f"{v.joint} at frame {v.frame} is {v.value:.6g} rad, beyond its limit {v.limit:.6g} rad "
                         f"({len(violations)} value(s) out of range in all); clip or re-plan before export",
                         field=v.joint)
    return arr


def format_trajectory_json(q: FloatArray, time: FloatArray, frame_rate: float, arm: NaoArm) -> str:
    doc = {
        "robot": "NAO",
        "chain": arm.name,
        "joint_names": list(arm.joint_names),
        "units": "rad",
        "frame_rate": float(frame_rate),
        "time": time.tolist(),
        "positions": q.tolist(),
        "limits": {n: arm.limits[k].tolist() for k, n in enumerate(arm.joint_names)},
    }
    return json.dumps(doc, indent=1) + "\n"


def format_trajectory_csv(q: FloatArray, time: FloatArray, arm: NaoArm) -> str:
    lines = [",".join(("time", *arm.joint_names))]
    lines += [",".join(repr(float(v)) for v in (t, *row)) for t, row in zip(time, q, strict=True)]
    return "\n".join(lines) + "\n"


def export_trajectory(q: ArrayLike, frame_rate: float, path: str | Path, *, fmt: str = "json",
                      arm: NaoArm = NAO_RIGHT) -> Path:
    """Write a joint trajectory for the robot, atomically.

    Parameters
    ----------
    q : array, shape (n_frames, 4), rad
        Joint angles in ``arm.joint_names`` order.
    frame_rate : float, Hz
        Frame ``i`` is at time ``i / frame_rate`` s.
    path : str or Path
    fmt : "json" or "csv"

    Raises
    ------
    InputError
        For a bad shape, a non-finite value, a bad frame rate, or any value outside the joint limits (naming
        the first such joint and frame; ``field`` is the joint name).
    """
    if fmt not in FORMATS:
        raise InputError(f"fmt must be one of {FORMATS}, got {fmt!r}", field="fmt")
    rate = _positive_rate(frame_rate)
    arr = _validated(q, arm)
    time = np.arange(arr.shape[0], dtype=np.float64) / rate
    text = format_trajectory_json(arr, time, rate, arm) if fmt == "json" else format_trajectory_csv(arr, time, arm)
    return atomic_write_text(path, text)


# --------------------------------------------------------------------------------------------- reading


def read_trajectory(path: str | Path) -> tuple[FloatArray, FloatArray, tuple[str, ...]]:
    """Read a trajectory written by :func:`export_trajectory` (JSON or CSV, told apart by the content).

    Returns
    -------
    t : array, shape (n_frames,), s
    q : array, shape (n_frames, n_joints), rad
    names : tuple of str, the joint names

    Raises
    ------
    DataNotFoundError
        The file does not exist (an :class:`~fpca.errors.InputError` too).
    InputError
        For an unreadable file, malformed JSON / CSV, missing keys, ragged rows, non-numeric or
        non-finite values, or times that do not increase.
    """
    path = Path(path)
    text = read_text(path)
    if not text.strip():
        raise InputError("empty file", source=path, line=1)
    if text.lstrip().startswith("{"):
        t, q, names = _parse_json(text, path)
    else:
        t, q, names = _parse_csv(text, path)
    if t.size and np.any(np.diff(t) <= 0):
        frame = int(np.argmax(np.diff(t) <= 0)) + 1
        raise InputError(f"time does not increase at frame {frame}", source=path, field="time")
    return t, q, names


def _number_array(values: Any, shape_hint: str, path: Path, field: str) -> FloatArray:
    try:
        arr = np.array(values, dtype=np.float64)
    except (TypeError, ValueError):
        raise InputError(f"{field} must be {shape_hint} of numbers", source=path, field=field) from None
    if not np.all(np.isfinite(arr)):
        raise InputError(f"{field} has a non-finite value", source=path, field=field)
    return arr


def _parse_json(text: str, path: Path) -> tuple[FloatArray, FloatArray, tuple[str, ...]]:
    try:
        doc = json.loads(text)
    except json.JSONDecodeError as exc:
        raise InputError(f"malformed JSON: {exc.msg}", source=path, line=exc.lineno) from None
    if not isinstance(doc, dict):
        raise InputError("JSON trajectory must be an object", source=path)
    for key in ("joint_names", "time", "positions"):
        if key not in doc:
            raise InputError(f"missing key {key!r}", source=path, field=key)
    if doc.get("units", "rad") != "rad":
        raise InputError(f"units must be 'rad', got {doc['units']!r}", source=path, field="units")
    names = doc["joint_names"]
    if not isinstance(names, list) or not names or not all(isinstance(n, str) for n in names):
        raise InputError("joint_names must be a non-empty list of strings", source=path, field="joint_names")
    t = _number_array(doc["time"], "a list", path, "time")
    q = _number_array(doc["positions"], "a list of rows", path, "positions")
    if t.ndim != 1:
        raise InputError("time must be a flat list", source=path, field="time")
    if q.ndim != 2 or q.shape != (t.size, len(names)):
        raise InputError(f"positions must be {t.size} rows of {len(names)} values (one per joint), "
                         f"got shape {q.shape}", source=path, field="positions")
    return t, q, tuple(names)


def _parse_csv(text: str, path: Path) -> tuple[FloatArray, FloatArray, tuple[str, ...]]:
    rows = [(n, r) for n, r in enumerate(csv.reader(io.StringIO(text)), start=1) if r]
    header_line, header = rows[0]
    header = [h.strip() for h in header]
    if header[0] != "time" or len(header) < 2 or not all(header[1:]):
        raise InputError(f"header must be 'time,<joint>,...', got {','.join(header)!r}", source=path,
                         line=header_line)
    data = np.empty((len(rows) - 1, len(header)), dtype=np.float64)
    for k, (line, row) in enumerate(rows[1:]):
        if len(row) != len(header):
            raise InputError(f"row has {len(row)} values, the header names {len(header)} columns", source=path,
                             line=line)
        try:
            data[k] = [float(v) for v in row]
        except ValueError:
            raise InputError(f"non-numeric value in row {','.join(row)[:60]!r}", source=path, line=line) from None
        if not np.all(np.isfinite(data[k])):
            raise InputError("non-finite value in row", source=path, line=line)
    return data[:, 0].copy(), data[:, 1:].copy(), tuple(header[1:])
