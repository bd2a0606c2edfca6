"""Stored trials as the library's data: a :class:`~fpca.motion.Trial` (the arm's 4 DOF when a BVH skeleton came
with the frames), a motion set for builds, and the CSV and BVH documents of ``GET .../trials/{trial}``.

Exports write every value with ``repr`` (the shortest text that reads back as the same float64), so a file
written here reads back bit-identical.
"""

from __future__ import annotations

from collections.abc import Sequence
from typing import Any

import numpy as np

from fpca.errors import InputError
from fpca.io.bvh import BvhMotion, Skeleton, _HierarchyParser
from fpca.motion import MotionSet, Trial
from service.ingest.storage import TrialRow

UNLABELLED = "unlabelled"


def parse_skeleton(text: str, source: str) -> Skeleton:
    """The joints of a BVH HIERARCHY text (InputError naming the line when malformed)."""
    lines = text.splitlines()
    if not any(line.strip().upper() == "HIERARCHY" for line in lines[:5]):
        raise InputError("the skeleton must start with HIERARCHY (the BVH hierarchy text)", source=source,
                         field="skeleton")
    skeleton, _ = _HierarchyParser([*lines, "MOTION"], source).parse()
    return skeleton


def channel_names(skeleton: Skeleton) -> list[str]:
    """``Joint.Channel`` of every channel in file order (the columns of a BVH frame)."""
    return [f"{j.name}.{c}" for j in skeleton.joints for c in j.channels]


def motion_trial(row: TrialRow, frames: np.ndarray) -> Trial:
    """The trial as the analysis reads it: with a skeleton, the arm's 4 DOF (rad) from the BVH channels;
    otherwise the frames as declared. ``frames``: (n_frames, n_dof) as stored."""
    start = row.start
    source = f"{row.dataset}/{row.trial}"
    label = start.get("label") or UNLABELLED
    if start.get("skeleton"):
        from fpca.io.arm import arm_trial

        motion = BvhMotion(parse_skeleton(start["skeleton"], source), frames, 1.0 / start["frame_rate"], source)
        return arm_trial(motion, label=label)
    return Trial(data=frames, dof_names=tuple(start["dof_names"]), units=tuple(start["units"]),
                 frame_rate=start["frame_rate"], label=label, source=source)


def motion_set(trials: Sequence[tuple[TrialRow, np.ndarray]], what: str,
               styles: Sequence[str] | None = None) -> MotionSet:
    """The motion set of stored trials ``(row, frames)``, optionally only those classes."""
    chosen = [motion_trial(row, frames) for row, frames in trials]
    if styles:
        chosen = [t for t in chosen if t.label in set(styles)]
    if not chosen:
        raise InputError(f"{what} has no complete trials" + (f" of {list(styles)}" if styles else ""),
                         field="dataset")
    return MotionSet(chosen)


def trial_csv(row: TrialRow, frames: np.ndarray) -> str:
    """A CSV table: a time column ``t`` (s) and one column per DOF, a header row (the glove CSV reader reads it)."""
    rate = float(row.start["frame_rate"])
    lines = [",".join(["t", *row.start["dof_names"]])]
    lines += [",".join([repr(i / rate), *map(repr, f.tolist())]) for i, f in enumerate(frames)]
    return "\n".join(lines) + "\n"


def trial_bvh(row: TrialRow, frames: np.ndarray) -> str:
    """The BVH file of a trial that came with a skeleton: its hierarchy text, then the frames."""
    skeleton = row.start.get("skeleton")
    if not skeleton:
        raise InputError(f"trial {row.dataset}/{row.trial} came without a skeleton: ask for json or csv",
                         field="format")
    out = [skeleton.rstrip("\n"), "MOTION", f"Frames: {len(frames)}", f"Frame Time: {1.0 / row.start['frame_rate']!r}"]
    out += [" ".join(map(repr, f.tolist())) for f in frames]
    return "\n".join(out) + "\n"


def ingest_motion_set(source: dict[str, Any], styles: Sequence[str] | None) -> MotionSet:
    """The motion set a build reads from an ingest dataset's complete trials (``{"name", "digest", "trials":
    [(row, frames), ...]}``, :meth:`service.core.ingest.Recorder.build_source`), in the build worker."""
    return motion_set(source["trials"], f"ingest dataset {source['name']!r}", styles)
