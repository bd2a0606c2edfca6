"""Motion sets named on the command line: a dataset (``bandai``, ``west``) or a folder / file of recordings."""

from __future__ import annotations

from collections.abc import Iterable, Sequence
from pathlib import Path
from typing import TYPE_CHECKING

if TYPE_CHECKING:
    from fpca.motion import MotionSet

BANDAI_NAMES = ("bandai", "bandai-namco-2")
WEST_NAMES = ("west", "west-cyberglove")


def load_motion_set(source: str, *, motion: str, styles: Sequence[str] | None, data: str | None,
                    progress: bool) -> tuple[MotionSet, dict[str, object]]:
    """The motion set and a description of where it came from (stored with the kernel set)."""
    from fpca.datasets.bandai import load_bandai
    from fpca.datasets.recordings import load_recordings
    from fpca.datasets.west import load_west

    if source in BANDAI_NAMES:
        return load_bandai(data, motion, styles, progress=progress), {"source": "bandai-namco-2", "motion": motion}
    if source in WEST_NAMES:
        return load_west(data), {"source": "west-cyberglove"}
    return load_recordings(Path(source), progress=_file_bar if progress else None), {"source": source}


def _file_bar(files: Iterable[Path]) -> Iterable[Path]:
    from tqdm import tqdm

    return tqdm(list(files), desc="reading", unit="file", leave=False)
