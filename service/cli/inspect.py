"""``fpca inspect FILE``: what the project makes of a BVH recording (arm found and why, unit, up axis, DOF)."""

from __future__ import annotations

import argparse
import json
from dataclasses import dataclass
from pathlib import Path
from typing import TYPE_CHECKING

from service.cli.options import add_arm_options, arm_selection

if TYPE_CHECKING:
    from fpca.io.arm import ArmSelection


@dataclass(frozen=True)
class InspectOptions:
    file: Path
    arm: ArmSelection
    json: bool = False
    out: Path | None = None

    @classmethod
    def from_args(cls, ns: argparse.Namespace) -> InspectOptions:
        return cls(file=Path(ns.file), arm=arm_selection(ns), json=ns.json, out=Path(ns.out) if ns.out else None)


def register(sub: argparse._SubParsersAction[argparse.ArgumentParser]) -> None:
    i = sub.add_parser("inspect", help="what the project makes of a BVH recording: the arm, unit, up axis, DOF")
    i.add_argument("file", help="a .bvh or .bvh.gz recording")
    i.add_argument("--json", action="store_true", help="machine-readable output")
    i.add_argument("--out", metavar="DOF.csv", help="write the DOF per frame (frame, then one column per DOF, rad)")
    add_arm_options(i)
    i.set_defaults(run=lambda ns: run(InspectOptions.from_args(ns)))


def run(opts: InspectOptions) -> int:
    from fpca.io.atomic import atomic_write_text
    from fpca.io.bvh import read_bvh
    from fpca.io.inspection import dof_csv, inspect_recording, inspection_text

    report = inspect_recording(read_bvh(opts.file), opts.arm)
    if opts.out is not None:
        atomic_write_text(opts.out, dof_csv(report))
    print(json.dumps(report.to_dict(), indent=2) if opts.json else inspection_text(report))
    return 0
