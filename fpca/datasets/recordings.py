"""A folder (or list) of recordings as one motion set: BVH arm trials, glove CSV files, CyberGlove ``.mat``, and
MCAP bags of ``sensor_msgs/msg/JointState`` (one trial per ``.mcap``: :mod:`fpca.io.mcap_bag`).

Labels: the style of a Bandai-style name (``dataset-2_{motion}_{style}_{id}``), else the parent folder's name
(``all`` for files directly in the folder given). A West-style ``.mat`` cell file (preprocessed,
``X_R2G_SUBJECTbyOBJECT.mat``) gives one trial per repetition, labelled by object.
"""

from __future__ import annotations

from collections.abc import Callable, Iterable, Sequence
from pathlib import Path
from typing import TYPE_CHECKING

from fpca.errors import DataNotFoundError, InputError
from fpca.motion import MotionSet, Trial

if TYPE_CHECKING:
    from fpca.io.arm import ArmSelection

RECORDING_SUFFIXES = (".bvh", ".bvh.gz", ".csv", ".mat", ".mcap")


def is_recording_name(name: str) -> bool:
    return name.lower().endswith(RECORDING_SUFFIXES)


def label_for(file: Path, root: Path) -> str:
    """The motion class of a recording (see the module docstring)."""
    parts = file.name.split("_")
    if len(parts) >= 4 and file.name.startswith("dataset-"):
        return parts[-2]
    return file.parent.name if file.parent != root or root.is_file() else "all"


def recording_files(path: Path) -> list[Path]:
    """Every recording under a folder (sorted), or the one file given."""
    if not path.exists():
        raise DataNotFoundError(f"{path}: no such file or folder")
    files = [path] if path.is_file() else sorted(p for p in path.rglob("*") if is_recording_name(p.name))
    if not files:
        raise InputError("no .bvh, .bvh.gz, .csv, .mat or .mcap recordings found", source=path)
    return files


def read_recording(file: Path, label: str, arm: ArmSelection | None = None) -> list[Trial]:
    """The trials of one file (one, except for a CyberGlove cell file); ``arm``: which arm of a BVH file."""
    from fpca.io.arm import read_arm_trial
    from fpca.io.glove_csv import read_glove_csv
    from fpca.io.mcap_bag import read_mcap_trial
    from fpca.io.west_mat import read_west_cell

    name = file.name.lower()
    if name.endswith(".mcap"):
        return [read_mcap_trial(file, label=label)]
    if name.endswith(".csv"):
        return [read_glove_csv(file, label=label)]
    if name.endswith(".mat"):
        return list(read_west_cell(file))
    if arm is None:
        return [read_arm_trial(str(file), label=label)]
    return [read_arm_trial(str(file), arm.arm, label=label, side=arm.side, unit=arm.unit)]


def load_recordings(path: str | Path, progress: Callable[[Iterable[Path]], Iterable[Path]] | None = None,
                    root: Path | None = None, arm: ArmSelection | None = None) -> MotionSet:
    """Every recording under ``path`` as one MotionSet (all must share a DOF layout)."""
    path = Path(path)
    files = recording_files(path)
    return load_files(files, root or path, progress, arm)


def load_files(files: Sequence[Path], root: Path,
               progress: Callable[[Iterable[Path]], Iterable[Path]] | None = None,
               arm: ArmSelection | None = None) -> MotionSet:
    labels = {f: label_for(f, root) for f in files}
    _check_labelled(labels, root)
    iterator: Iterable[Path] = progress(files) if progress else files
    trials: list[Trial] = []
    for f in iterator:
        trials.extend(read_recording(f, labels[f], arm))
    return MotionSet(trials)


def _check_labelled(labels: dict[Path, str], root: Path) -> None:
    """Refuse a folder where some files carry a class (by name or subfolder) and others none: the unlabelled ones
    would form a class ``all`` of their own, and the analysis would fail later without naming them."""
    unlabelled = [f for f, label in labels.items() if label == "all" and f.suffix.lower() != ".mat"]
    if not unlabelled or len(unlabelled) == len(labels):
        return
    named = ", ".join(str(f.relative_to(root)) if f.is_relative_to(root) else str(f) for f in unlabelled[:3])
    more = f" and {len(unlabelled) - 3} more" if len(unlabelled) > 3 else ""
    raise InputError(f"{named}{more}: no class in the file name (dataset-..._<class>_NNN.bvh) or folder, while the "
                     f"other {len(labels) - len(unlabelled)} file(s) have one; rename it or move it into a folder "
                     "named after its class", source=root)
