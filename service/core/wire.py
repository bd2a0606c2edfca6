"""Wire <-> domain: the wire's plan request as the library's, checked against a kernel set (field paths in every
error); the plan document every transport writes; the wire's views of stored rows."""

from __future__ import annotations

import math
from typing import Any

import numpy as np
import orjson

from fpca.errors import FpcaError
from fpca.kernel_set import KernelSet
from fpca.planning import Constraint, PlanRequest, PlanResult
from fpca.robot.nao import NAO_RIGHT
from service.core.errors import from_fpca_error, invalid, non_finite_plan, not_found
from service.schemas import ErrorBody, JobOut, KernelSetRef, PlanRequestIn
from service.store import VersionRow

DEG = math.pi / 180.0


def ref_of(row: VersionRow) -> KernelSetRef:
    return KernelSetRef(name=row.name, version=row.version, digest=row.digest)


def class_label(ks: KernelSet, label: str | None) -> str:
    """The class a request names (or the only one); 422 / 404 otherwise."""
    if label is None:
        if len(ks.labels) == 1:
            return ks.labels[0]
        raise invalid(f"name the motion class: one of {', '.join(ks.labels)}", field="class")
    if label not in ks.labels:
        raise not_found(f"no motion class {label!r} in this kernel set (known: {', '.join(ks.labels)})",
                        field="class")
    return label


def wire_plan_request(req: PlanRequestIn, ks: KernelSet) -> PlanRequest:
    """The library's PlanRequest of a wire request, checked against the kernel set's DOF (paths in errors)."""
    n_dof = len(ks.dof_names)
    for i, c in enumerate(req.constraints):
        if len(c.values) != n_dof:
            raise invalid(f"constraints[{i}].values: {len(c.values)} values for {n_dof} joints "
                          f"({', '.join(ks.dof_names)})", field=f"constraints[{i}].values")
        if c.frame is not None and c.frame >= req.n_frames:
            raise invalid(f"constraints[{i}].frame: frame {c.frame} is outside 0..{req.n_frames - 1}",
                          field=f"constraints[{i}].frame")
    scale = DEG if req.units == "deg" else 1.0
    # every constraint's values in one array (None -> NaN, a free joint), then one row per constraint
    values = np.array([[math.nan if v is None else v for v in c.values] for c in req.constraints],
                      dtype=np.float64).reshape(len(req.constraints), n_dof) * scale
    try:
        constraints = tuple(Constraint(c.kind, row, frame=c.frame, time=c.time, name=c.name)
                            for c, row in zip(req.constraints, values, strict=True))
        return PlanRequest(n_frames=req.n_frames, constraints=constraints, frame_rate=req.frame_rate,
                           duration=req.duration, joint_limits=_joint_limits(req, ks, scale),
                           velocity_limits=_velocity_limits(req, n_dof, scale), score_bounds=req.score_bounds,
                           objective=req.objective, weights=_mix_weights(req), limit_stride=req.limit_stride)
    except FpcaError as exc:
        raise from_fpca_error(exc) from None


def _joint_limits(req: PlanRequestIn, ks: KernelSet, scale: float) -> np.ndarray | None:
    """(n_dof, 2) lower / upper joint limits in rad, or None."""
    if req.joint_limits is None:
        return None
    if req.joint_limits == "nao":
        if tuple(ks.dof_names) != tuple(NAO_RIGHT.joint_names):
            raise invalid(f"joint_limits 'nao' needs kernels in NAO joints ({', '.join(NAO_RIGHT.joint_names)}); "
                          f"these kernels have {', '.join(ks.dof_names)}", field="joint_limits")
        return np.asarray(NAO_RIGHT.limits)
    n_dof = len(ks.dof_names)
    if len(req.joint_limits) != n_dof:
        raise invalid(f"joint_limits: {len(req.joint_limits)} pairs for {n_dof} joints", field="joint_limits")
    for i, (lo, hi) in enumerate(req.joint_limits):
        if lo > hi:
            raise invalid(f"joint_limits[{i}]: lower {lo} > upper {hi}", field=f"joint_limits[{i}]")
    return np.asarray(req.joint_limits, dtype=np.float64) * scale


def _velocity_limits(req: PlanRequestIn, n_dof: int, scale: float) -> np.ndarray | None:
    """(n_dof,) speed limits in rad/s, or None."""
    if req.velocity_limits is None:
        return None
    if len(req.velocity_limits) != n_dof:
        raise invalid(f"velocity_limits: {len(req.velocity_limits)} values for {n_dof} joints",
                      field="velocity_limits")
    return np.asarray(req.velocity_limits, dtype=np.float64) * scale


def _mix_weights(req: PlanRequestIn) -> tuple[float, float]:
    if sum(req.weights) <= 0:
        raise invalid("weights: not both zero", field="weights")
    return req.weights[0], req.weights[1]


def plan_document(result: PlanResult, label: str, kernel_set: KernelSetRef, recording: str | None = None) -> bytes:
    """The ``PlanResultOut`` document of a plan, serialised directly: every transport and the local CLI write
    this (orjson writes the arrays without a Python float per value: 0.07 ms vs 1.8 ms for json.dumps)."""
    arrays = (result.trajectory, result.velocities, result.accelerations)
    times = np.arange(result.n_frames) / result.frame_rate
    if not all(np.isfinite(a).all() for a in (*arrays, times)):  # orjson would write NaN as null
        raise non_finite_plan()  # the request's own numbers did it (weights near 1e308, a duration of 1e202 s)
    residuals = [{"constraint": c, "kind": k, "frame": f, "joint": j, "target": t, "achieved": a}
                 for (c, k, f, j), t, a in zip(result.residual_labels, result.residual_targets.tolist(),
                                               result.residual_achieved.tolist(), strict=True)]
    doc: dict[str, Any] = {
        "trajectory": arrays[0], "velocities": arrays[1], "accelerations": arrays[2],
        "times": times, "dof_names": list(result.dof_names),
        "residuals": residuals, "max_residual": result.max_residual, "objective": result.objective,
        "objective_value": result.objective_value, "method": result.method, "status": result.status,
        "solve_time_s": result.solve_time_s, "frame_rate": result.frame_rate, "class": label,
        "kernel_set": kernel_set.model_dump(exclude_none=True), "recording": recording,
    }
    return orjson.dumps(doc, option=orjson.OPT_SERIALIZE_NUMPY)


def job_out(job: dict[str, Any]) -> JobOut:
    """The wire's view of a stored job row."""
    return JobOut(id=job["id"], kind=job["kind"], state=job["state"], stage=job["stage"], progress=job["progress"],
                  created_at=job["created_at"], updated_at=job["updated_at"], name=job["name"],
                  result=KernelSetRef(**job["result"]) if job["result"] else None,
                  error=ErrorBody(**job["error"]) if job["error"] else None, stages=job["stages"])

