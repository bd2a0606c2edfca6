"""Motion sets named on the command line: a dataset (``bandai``, ``west``) or a folder / file of recordings."""

from __future__ import annotations

from collections.abc import Iterable, Sequence
from pathlib import Path
from typing import TYPE_CHECKING

if TYPE_CHECKING:
    from fpca.io.arm import ArmSelection
    from fpca.motion import MotionSet

BANDAI_NAMES = ("bandai", "bandai-namco-2")
WEST_NAMES = ("west", "west-cyberglove")


def load_motion_set(source: str, *, motion: str, styles: Sequence[str] | None, data: str | None,
                    progress: bool, arm: ArmSelection | None = None) -> tuple[MotionSet, dict[str, object]]:
    """The motion set and a description of where it came from (stored with the kernel set); ``arm`` says which
    arm of BVH recordings (default: the right arm, found by the skeleton)."""
    from fpca.datasets.bandai import load_bandai
    from fpca.datasets.recordings import load_recordings
    from fpca.datasets.west import load_west

    if source in BANDAI_NAMES:
        info: dict[str, object] = {"source": "bandai-namco-2", "motion": motion}
        return load_bandai(data, motion, styles, progress=progress, selection=arm), info | _arm_info(arm)
    if source in WEST_NAMES:
        return load_west(data), {"source": "west-cyberglove"}
    ms = load_recordings(Path(source), progress=_file_bar if progress else None, arm=arm)
    return ms, {"source": source} | _arm_info(arm)


def _arm_info(arm: ArmSelection | None) -> dict[str, object]:
    """The arm options in the provenance, only when they differ from the defaults (so old digests stay)."""
    if arm is None or (arm.arm is None and arm.side == "right" and arm.unit is None):
        return {}
    return {"arm": arm.arm if isinstance(arm.arm, str | None) else ",".join(arm.arm.joints), "side": arm.side,
            "unit": arm.unit}


def _file_bar(files: Iterable[Path]) -> Iterable[Path]:
    from tqdm import tqdm

    bar: Iterable[Path] = tqdm(list(files), desc="reading", unit="file", leave=False)
    return bar
