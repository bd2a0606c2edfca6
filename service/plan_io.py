"""Plan requests and results on the wire (JSON) and in files (JSON, CSV, BVH).

A request document::

    {"class": "normal", "n_frames": 120, "frame_rate": 30, "objective": "velocity", "score_bounds": false,
     "joint_limits": [[lo, hi], ...] | "nao", "velocity_limits": [...],
     "constraints": [{"kind": "position", "frame": 0, "values": [..], "name": "start"},
                     {"kind": "velocity", "time": 0.5, "values": [0, null, 0, 0]}]}

Angles in rad (``"units": "deg"`` switches values and limits to degrees); ``null`` leaves a joint free.
Every problem is reported with the path of the offending field (``constraints[2].values``).
"""

from __future__ import annotations

import json
from collections.abc import Mapping, Sequence
from pathlib import Path
from typing import Any

import numpy as np

from fpca.errors import InputError
from fpca.io.atomic import atomic_write_text
from fpca.planning.constraints import KINDS, Constraint, PlanRequest, PlanResult

REQUEST_KEYS = {"class", "n_frames", "frame_rate", "duration", "objective", "weights", "score_bounds", "joint_limits",
                "velocity_limits", "constraints", "units", "limit_stride"}


def _number(value: Any, where: str, source: str | None) -> float:
    if isinstance(value, bool) or not isinstance(value, int | float):
        raise InputError(f"{where} must be a number, got {value!r}", source=source, field=where)
    return float(value)


def _vector(value: Any, n: int, where: str, source: str | None, allow_null: bool = False) -> np.ndarray:
    if not isinstance(value, Sequence) or isinstance(value, str) or len(value) != n:
        raise InputError(f"{where} must be a list of {n} numbers", source=source, field=where)
    out = np.empty(n)
    for i, v in enumerate(value):
        if v is None and allow_null:
            out[i] = np.nan
        else:
            out[i] = _number(v, f"{where}[{i}]", source)
    return out


def request_from_dict(doc: Mapping[str, Any], n_dof: int, *, source: str | None = None,
                      nao_limits: np.ndarray | None = None) -> tuple[str | None, PlanRequest]:
    """(class label or None, PlanRequest) from a request document; InputError names the field."""
    if not isinstance(doc, Mapping):
        raise InputError("a plan request must be a JSON object", source=source)
    unknown = sorted(set(doc) - REQUEST_KEYS)
    if unknown:
        raise InputError(f"unknown field(s) {unknown}; known: {sorted(REQUEST_KEYS)}", source=source, field=unknown[0])
    scale = {"rad": 1.0, "deg": np.pi / 180.0}.get(doc.get("units", "rad"))
    if scale is None:
        raise InputError("units must be 'rad' or 'deg'", source=source, field="units")
    n_frames = doc.get("n_frames")
    if isinstance(n_frames, bool) or not isinstance(n_frames, int):
        raise InputError("n_frames must be an integer", source=source, field="n_frames")
    constraints = []
    raw = doc.get("constraints", [])
    if not isinstance(raw, list):
        raise InputError("constraints must be a list", source=source, field="constraints")
    for i, c in enumerate(raw):
        where = f"constraints[{i}]"
        if not isinstance(c, Mapping):
            raise InputError(f"{where} must be an object", source=source, field=where)
        kind = c.get("kind", "position")
        if kind not in KINDS:
            raise InputError(f"{where}.kind must be one of {KINDS}", source=source, field=f"{where}.kind")
        values = _vector(c.get("values"), n_dof, f"{where}.values", source, allow_null=True) * scale
        frame = c.get("frame")
        if frame is not None and (isinstance(frame, bool) or not isinstance(frame, int)):
            raise InputError(f"{where}.frame must be an integer", source=source, field=f"{where}.frame")
        t = c.get("time")
        constraints.append(Constraint(kind, values, frame=frame,
                                      time=None if t is None else _number(t, f"{where}.time", source),
                                      name=str(c.get("name", ""))))
    limits = doc.get("joint_limits")
    if limits == "nao":
        if nao_limits is None:
            raise InputError("joint_limits 'nao' needs kernels in NAO joints", source=source, field="joint_limits")
        joint_limits: np.ndarray | None = nao_limits
    elif limits is None:
        joint_limits = None
    else:
        if not isinstance(limits, list) or len(limits) != n_dof:
            raise InputError(f"joint_limits must be {n_dof} [lower, upper] pairs or 'nao'", source=source,
                             field="joint_limits")
        joint_limits = np.array([_vector(p, 2, f"joint_limits[{i}]", source) for i, p in enumerate(limits)]) * scale
    vlim = doc.get("velocity_limits")
    velocity_limits = None if vlim is None else _vector(vlim, n_dof, "velocity_limits", source) * scale
    rate, duration = doc.get("frame_rate"), doc.get("duration")
    weights = doc.get("weights", [1.0, 1.0])
    label = doc.get("class")
    if label is not None and not isinstance(label, str):
        raise InputError("class must be a string", source=source, field="class")
    w = _vector(weights, 2, "weights", source)
    try:
        request = PlanRequest(
            n_frames=n_frames, constraints=tuple(constraints),
            frame_rate=None if rate is None else _number(rate, "frame_rate", source),
            duration=None if duration is None else _number(duration, "duration", source),
            joint_limits=joint_limits, velocity_limits=velocity_limits,
            score_bounds=bool(doc.get("score_bounds", True)), objective=str(doc.get("objective", "velocity")),
            weights=(float(w[0]), float(w[1])),
            limit_stride=int(doc.get("limit_stride", 5)))
    except InputError as exc:
        raise InputError(exc.reason, source=source, field=exc.field) from None
    return label, request


def read_request(path: str | Path, n_dof: int, nao_limits: np.ndarray | None = None) -> tuple[str | None, PlanRequest]:
    path = Path(path)
    return request_from_dict(read_json(path), n_dof, source=str(path), nao_limits=nao_limits)


def read_json(path: Path) -> Any:
    """A JSON file's content; InputError naming the file (and line) when it is missing or malformed."""
    try:
        return json.loads(path.read_text())
    except FileNotFoundError:
        raise InputError("file not found", source=path) from None
    except json.JSONDecodeError as exc:
        raise InputError(f"not valid JSON: {exc.msg}", source=path, line=exc.lineno) from None


def result_csv(result: PlanResult) -> str:
    """time (s) and one column per DOF (rad)."""
    t = np.arange(result.n_frames) / result.frame_rate
    lines = [",".join(["time", *result.dof_names])]
    lines += [",".join([f"{ti:.6f}", *(f"{v:.10g}" for v in row)])
              for ti, row in zip(t, result.trajectory, strict=True)]
    return "\n".join(lines) + "\n"


def write_result(result: PlanResult, path: str | Path) -> Path:
    """Write a plan as .json (everything) or .csv (timestamped joint angles), atomically."""
    path = Path(path)
    if path.suffix == ".csv":
        return atomic_write_text(path, result_csv(result))
    if path.suffix == ".json":
        return atomic_write_text(path, json.dumps(result.to_dict(), indent=1))
    raise InputError("output must end in .json, .csv or .bvh", source=path)
