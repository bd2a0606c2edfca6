"""Planned trajectories in files: JSON (the plan document, :class:`service.schemas.PlanResultOut`), CSV
(timestamped joint angles) or BVH (written into a recorded skeleton)."""

from __future__ import annotations

from pathlib import Path
from typing import TYPE_CHECKING

import numpy as np

from fpca.errors import InputError
from fpca.io.atomic import atomic_write_text
from fpca.planning.constraints import PlanResult

if TYPE_CHECKING:
    from fpca.io.arm import ArmSelection

OUTPUT_SUFFIXES = (".json", ".csv", ".bvh", ".bvh.gz")


def result_csv(result: PlanResult) -> str:
    """time (s) and one column per DOF (rad)."""
    t = np.arange(result.n_frames) / result.frame_rate
    lines = [",".join(["time", *result.dof_names])]
    lines += [",".join([f"{ti:.6f}", *(f"{v:.10g}" for v in row)])
              for ti, row in zip(t, result.trajectory, strict=True)]
    return "\n".join(lines) + "\n"


def write_result(result: PlanResult, document: bytes, path: str | Path, reference: str | Path | None = None,
                 arm: ArmSelection | None = None) -> Path:
    """Write a plan atomically as .json (its plan ``document``), .csv or .bvh[.gz] (the arm motion written into the
    skeleton of the ``reference`` BVH file, into its ``arm``: by default the right arm found by the skeleton); the
    suffix decides."""
    path = Path(path)
    if path.name.endswith((".bvh", ".bvh.gz")):
        from fpca.io.arm_export import write_arm_bvh
        from fpca.io.bvh import read_bvh

        if reference is None:
            raise InputError("a .bvh output needs --reference BVH (the skeleton to write the arm motion into)",
                             source=path)
        return write_arm_bvh(path, read_bvh(reference), result.trajectory, arm, frame_time=1.0 / result.frame_rate)
    if path.suffix == ".csv":
        return atomic_write_text(path, result_csv(result))
    if path.suffix == ".json":
        return atomic_write_text(path, document.decode())
    raise InputError(f"output must end in {', '.join(OUTPUT_SUFFIXES)}", source=path)
