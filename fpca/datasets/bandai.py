"""Bandai Namco Research Motion Dataset 2: BVH trials by motion and style (labels from the JSON files)."""

from __future__ import annotations

import json
from collections.abc import Iterable, Sequence
from dataclasses import dataclass
from pathlib import Path

from fpca.errors import DataNotFoundError, InputError
from fpca.io.arm import ArmJoints, ArmSelection, read_arm_trial
from fpca.motion import MotionSet

BANDAI_FOLDER = "bandai-namco-2"
BANDAI_MOTIONS = ("raise-up-right-hand", "wave-right-hand")
BANDAI_STYLES = ("active", "elderly", "exhausted", "feminine", "masculine", "normal", "youthful")


@dataclass(frozen=True)
class BandaiFile:
    """One recording: its path, motion (content) and style label."""

    path: Path
    motion: str
    style: str


def bandai_dir(root: str | Path | None = None) -> Path:
    """The Bandai folder inside the data root (see :func:`fpca.datasets.location.data_root`)."""
    if root is not None and Path(root).is_dir():
        base = Path(root)
    else:
        from fpca.datasets.location import data_root

        base = data_root(root)
    folder = base / BANDAI_FOLDER if (base / BANDAI_FOLDER).is_dir() else base
    if not any(folder.glob("*/*.bvh*")):
        raise DataNotFoundError(f"no Bandai BVH files under {folder} (expected {BANDAI_FOLDER}/<motion>/*.bvh.gz)")
    return folder


def _style_labels(folder: Path) -> list[str]:
    cfg = folder / "cfg" / "style_label.txt"
    if not cfg.exists():
        return []
    return [line.strip().removeprefix("dataset-2_") for line in cfg.read_text().splitlines() if line.strip()]


def _style_of(path: Path, labels: Sequence[str]) -> str:
    """Style from the JSON label next to the file when present, else from the name pattern."""
    label_file = path.with_name(path.name.split(".bvh")[0] + ".json")
    if label_file.exists() and labels:
        try:
            index = int(json.loads(label_file.read_text())["style"])
            return labels[index]
        except (ValueError, KeyError, IndexError, TypeError) as exc:
            raise InputError(f"bad style label ({exc})", source=label_file, field="style") from None
    parts = path.name.split("_")  # dataset-2_{motion}_{style}_{id}.bvh.gz
    if len(parts) < 4:
        raise InputError("cannot tell the style: no JSON label and the name is not "
                         "dataset-2_{motion}_{style}_{id}.bvh[.gz]", source=path)
    return parts[-2]


def list_bandai(root: str | Path | None = None, motion: str = "raise-up-right-hand",
                styles: Iterable[str] | None = None) -> list[BandaiFile]:
    """The recordings of one motion, sorted by style then name; ``styles`` filters."""
    folder = bandai_dir(root)
    motion_dir = folder / motion
    if not motion_dir.is_dir():
        known = sorted(p.name for p in folder.iterdir() if p.is_dir() and p.name != "cfg")
        raise DataNotFoundError(f"no motion {motion!r} under {folder}; found {known}")
    labels = _style_labels(folder)
    wanted = set(styles) if styles is not None else None
    files = [BandaiFile(p, motion, _style_of(p, labels))
             for p in sorted(motion_dir.glob("*.bvh*")) if p.name.endswith((".bvh", ".bvh.gz"))]
    if wanted is not None:
        unknown = wanted - {f.style for f in files}
        if unknown:
            raise InputError(f"unknown style(s) {sorted(unknown)} for {motion}", field="styles")
        files = [f for f in files if f.style in wanted]
    return sorted(files, key=lambda f: (f.style, f.path.name))


def load_bandai(root: str | Path | None = None, motion: str = "raise-up-right-hand",
                styles: Iterable[str] | None = None, arm: ArmJoints | str | None = None,
                progress: bool = False, selection: ArmSelection | None = None) -> MotionSet:
    """The arm's 4 DOF (rad) of every recording of a motion, labelled by style.

    ``arm`` names the chain (default: found by the skeleton: Bandai's ``Shoulder_R`` ... ``Hand_R``);
    ``selection`` gives the chain, the side and the unit at once (it wins over ``arm``).
    """
    sel = selection or ArmSelection(arm)
    files = list_bandai(root, motion, styles)
    iterator: Iterable[BandaiFile] = files
    if progress:
        from tqdm import tqdm

        iterator = tqdm(files, desc=f"reading {motion}", unit="trial", leave=False)
    return MotionSet(read_arm_trial(str(f.path), sel.arm, label=f.style, side=sel.side, unit=sel.unit)
                     for f in iterator)
