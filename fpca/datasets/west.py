"""The West & Hogan reach-and-grasp CyberGlove data: trials and the published synergies.

7 subjects x 5 objects x 4 repetitions = 140 trials of 23 joint angles (rad). The published reference
(``X_R2G_bySubject`` with its synergies ``V`` and variance accounted for ``VAF``) checks the principal
posture step: centred PCA of each subject's X reproduces VAF.
"""

from __future__ import annotations

from collections.abc import Sequence
from pathlib import Path
from typing import Literal, NamedTuple

import numpy as np

from fpca.arrays import FloatArray
from fpca.errors import DataNotFoundError, InputError
from fpca.io.west_mat import WEST_DOF_NAMES, WEST_SUBJECTS, load_mat_variable, read_west_cell
from fpca.motion import MotionSet

WEST_FOLDER = "west-cyberglove"
PREPROCESSED_FILE = "X_R2G_SUBJECTbyOBJECT.mat"
RAW_FILE = "X_R2G_SUBJECTbyOBJECT_raw.mat"
RAW_TIMES_FILE = "t_R2G_SUBJECTbyOBJECT_raw.mat"


class WestReference(NamedTuple):
    """The published "all tools" reach-and-grasp PCA, per subject.

    X : array, shape (4000, 23, 7)
        Preprocessed joint angles (rad): frames x DOF x subject.
    V : array, shape (23, 23, 7)
        Synergies: DOF x synergy x subject (columns are principal directions).
    VAF : array, shape (23, 7)
        Variance accounted for by each synergy, per subject (columns sum to 1).
    """

    X: FloatArray
    V: FloatArray
    VAF: FloatArray


def west_dir(root: str | Path | None = None) -> Path:
    """The West folder: ``root`` itself if it holds the .mat files, else ``<data root>/west-cyberglove``."""
    if root is not None and (Path(root) / PREPROCESSED_FILE).exists():
        return Path(root)
    from fpca.datasets.location import data_root

    folder = data_root(root, dataset=WEST_FOLDER) / WEST_FOLDER
    if not (folder / PREPROCESSED_FILE).exists():
        raise DataNotFoundError(
            f"no {PREPROCESSED_FILE} in {folder}; fetch the dataset with "
            "fpca.datasets.location.fetch('west-cyberglove')"
        )
    return folder


def load_west(
    root: str | Path | None = None,
    *,
    variant: Literal["preprocessed", "raw"] = "preprocessed",
    subjects: int | Sequence[int] | None = None,
    frame_rate: float = 100.0,
) -> MotionSet:
    """The reach-and-grasp trials as a motion set, labelled by object.

    Parameters
    ----------
    root : data root or the West folder (default: :func:`fpca.datasets.location.data_root`)
    variant : "preprocessed" (200 length-normalised frames per trial, nominal ``frame_rate``) or
        "raw" (the glove samples resampled to ``frame_rate``)
    subjects : 1-based subject number(s), default all 7
    frame_rate : float, Hz

    Returns
    -------
    MotionSet
        Trials of shape (n_frames, 23), rad, in subject, object, repetition order; ``meta`` holds
        ``subject``, ``object``, ``repetition`` (1-based). See :func:`fpca.io.west_mat.read_west_cell`.
    """
    folder = west_dir(root)
    if variant == "preprocessed":
        trials = read_west_cell(folder / PREPROCESSED_FILE, subject=subjects, frame_rate=frame_rate)
    elif variant == "raw":
        trials = read_west_cell(
            folder / RAW_FILE, folder / RAW_TIMES_FILE, subject=subjects, frame_rate=frame_rate
        )
    else:
        raise InputError(f"unknown variant {variant!r}: use 'preprocessed' or 'raw'", field="variant")
    return MotionSet(trials)


def load_west_by_subject(root: str | Path | None = None) -> WestReference:
    """The published reference: X (4000, 23, 7), V (23, 23, 7), VAF (23, 7); see :class:`WestReference`."""
    folder = west_dir(root)
    n_dof = len(WEST_DOF_NAMES)
    X = _reference_array(folder / "X_R2G_bySubject.mat", (None, n_dof, WEST_SUBJECTS))
    V = _reference_array(folder / "V_R2G_bySubject.mat", (n_dof, n_dof, WEST_SUBJECTS))
    VAF = _reference_array(folder / "VAF_R2G_bySubject.mat", (n_dof, WEST_SUBJECTS))
    return WestReference(X, V, VAF)


def _reference_array(path: Path, shape: tuple[int | None, ...]) -> FloatArray:
    value = load_mat_variable(path, fallback=lambda v: v.dtype != object)
    ok = (
        value.dtype != object
        and value.ndim == len(shape)
        and all(want is None or got == want for got, want in zip(value.shape, shape, strict=True))
    )
    if not ok:
        expected = " x ".join("n" if s is None else str(s) for s in shape)
        raise InputError(f"array of shape {value.shape} ({value.dtype}), expected {expected}", source=path)
    array = np.asarray(value, dtype=np.float64)
    if not np.isfinite(array).all():
        raise InputError("non-finite values in the reference array", source=path)
    return array
