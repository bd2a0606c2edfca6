"""West & Hogan's reach-and-grasp CyberGlove data: the 7 x 5 (subject x object) MATLAB cell arrays.

:func:`read_west_cell` splits each cell into its repetitions and gives one :class:`~fpca.motion.Trial`
each (raw cells resampled to a fixed rate by :func:`~fpca.io.resample.resample_uniform`);
:func:`load_mat_variable` reads one variable of a MATLAB v5/v7 file with errors naming the file.
"""

from __future__ import annotations

from collections.abc import Callable, Sequence
from pathlib import Path

import numpy as np
from numpy.typing import NDArray

from fpca.arrays import FloatArray
from fpca.errors import DataNotFoundError, InputError
from fpca.io.resample import resample_uniform
from fpca.motion import Trial

#: The 23 CyberGlove joint angles of the West data, in file column order (rad).
WEST_DOF_NAMES = (
    "T Rot", "T MCP", "T IP", "T ABD",
    "I MCP", "I PIP", "I DIP", "I ABD",
    "M MCP", "M PIP", "M DIP", "M ABD",
    "R MCP", "R PIP", "R DIP", "R ABD",
    "L MCP", "L PIP", "L DIP", "L ABD",
    "PA", "W Pitch", "W Yaw",
)  # fmt: skip
#: The cell columns, in the order of the published data (reach-and-grasp experiment).
WEST_OBJECTS = ("scissors", "zip tie", "screwdriver", "wire harness tied", "wire harness untied")
WEST_SUBJECTS = 7
#: Each published cell holds this many reach-and-grasp repetitions one after the other.
WEST_REPETITIONS = 4
#: A backward jump of the raw clock by more than this (s) starts the next repetition; the published
#: raw cells restart their clock at about 4 s for each of their four repetitions.
WEST_CLOCK_RESET_S = 1.0


def read_west_cell(
    x_path: str | Path,
    t_path: str | Path | None = None,
    *,
    subject: int | Sequence[int] | None = None,
    obj: int | Sequence[int] | None = None,
    frame_rate: float = 100.0,
) -> list[Trial]:
    """Read a West & Hogan 7 x 5 (subject x object) CyberGlove cell array into trials.

    Two kinds of file (see the data's README.md):

    - raw, ``X_R2G_SUBJECTbyOBJECT_raw.mat`` with its times ``t_R2G_SUBJECTbyOBJECT_raw.mat``
      (``t_path``): each cell holds n x 23 irregularly timed samples of four repetitions one after the
      other, each repetition's clock restarting (a backward jump of more than
      :data:`WEST_CLOCK_RESET_S`). Every repetition is resampled to ``frame_rate`` by
      :func:`resample_uniform`.
    - preprocessed, ``X_R2G_SUBJECTbyOBJECT.mat`` (no ``t_path``): each cell is 800 x 23, four
      length-normalised repetitions of 200 frames (the blocks ``X_R2G_bySubject`` interleaves). Their
      sampling rate is not published: ``frame_rate`` is stored as a nominal rate
      (``meta["nominal_frame_rate"]`` is True).

    Parameters
    ----------
    x_path : path of the joint-angle cell file
    t_path : path of the matching time cell file, raw data only
    subject, obj : 1-based index or indices to read (default all 7 subjects / all 5 objects)
    frame_rate : float, Hz

    Returns
    -------
    list of Trial
        In subject, object, repetition order; each (n_frames, 23) in rad, DOF names
        :data:`WEST_DOF_NAMES`, label the object name (:data:`WEST_OBJECTS`), source
        ``"<x_path>#subject,object,repetition"`` (1-based), meta ``subject``, ``object``, ``repetition``.

    Raises
    ------
    DataNotFoundError
        A file does not exist (an :class:`~fpca.errors.InputError` too).
    InputError
        Not a readable .mat file, missing variable, cell array of the wrong shape, a cell with the wrong
        column count, times and samples of different lengths, times not increasing.
    """
    x_path = Path(x_path)
    cells = _west_cells(x_path, n_columns=len(WEST_DOF_NAMES))
    times = None if t_path is None else _west_cells(Path(t_path), n_columns=1)
    subjects = _west_indices(subject, WEST_SUBJECTS, "subject", x_path)
    objects = _west_indices(obj, len(WEST_OBJECTS), "obj", x_path)
    trials: list[Trial] = []
    for s in subjects:
        for o in objects:
            data = cells[s - 1][o - 1]
            if times is None:
                blocks = _equal_repetitions(data, x_path, s, o)
            else:
                blocks = _timed_repetitions(times[s - 1][o - 1], data, Path(t_path or ""), s, o, frame_rate)
            for r, block in enumerate(blocks, start=1):
                meta: dict[str, object] = {
                    "subject": s,
                    "object": o,
                    "repetition": r,
                    "nominal_frame_rate": times is None,
                }
                trials.append(
                    Trial(
                        block,
                        WEST_DOF_NAMES,
                        ("rad",) * len(WEST_DOF_NAMES),
                        frame_rate,
                        label=WEST_OBJECTS[o - 1],
                        source=f"{x_path}#{s},{o},{r}",
                        meta=meta,
                    )
                )
    return trials


def load_mat_variable(
    path: Path, names: Sequence[str] = (), fallback: Callable[[NDArray[np.generic]], bool] | None = None
) -> NDArray[np.generic]:
    """One variable of a MATLAB v5/v7 .mat file: the first of ``names`` present.

    ``names`` default to the file stem and the stem without ``_raw`` (the West files store variable
    ``X_R2G_SUBJECTbyOBJECT`` in ``X_R2G_SUBJECTbyOBJECT_raw.mat``). If none is present and the file
    holds a single variable for which ``fallback`` is true (a renamed file), that variable is used.
    """
    import scipy.io

    if not path.exists():
        raise DataNotFoundError("file not found", source=path)
    try:
        content = scipy.io.loadmat(str(path))
    except NotImplementedError as exc:  # scipy's answer to v7.3 (HDF5) files
        raise InputError(
            f"MATLAB v7.3 (HDF5) files are not supported, save with -v7 ({exc})", source=path
        ) from exc
    except Exception as exc:  # loadmat raises ValueError, TypeError, OSError, MatReadError, zlib errors...
        raise InputError(
            f"not a MATLAB .mat file or unreadable ({type(exc).__name__}: {exc})", source=path
        ) from exc
    variables = {k: np.asarray(v) for k, v in content.items() if not k.startswith("__")}
    wanted = tuple(names) or tuple(dict.fromkeys((path.stem.removesuffix("_raw"), path.stem)))
    for name in wanted:
        if name in variables:
            return variables[name]
    if len(variables) == 1 and fallback is not None and fallback(next(iter(variables.values()))):
        return next(iter(variables.values()))
    found = ", ".join(f"{k!r} {v.shape}" for k, v in variables.items()) or "none"
    raise InputError(
        f"missing variable {wanted[0]!r} (variables found: {found})", source=path, field=wanted[0]
    )


def _west_cells(path: Path, n_columns: int) -> list[list[FloatArray]]:
    """The (7, 5) cell array of ``path`` as nested lists of (n_rows, n_columns) float arrays."""
    cell = load_mat_variable(path, fallback=lambda v: v.dtype == object)
    if cell.dtype != object:
        raise InputError(
            f"expected a {WEST_SUBJECTS} x {len(WEST_OBJECTS)} cell array (subject x object), "
            f"got a {cell.dtype} array of shape {cell.shape}",
            source=path,
        )
    if cell.shape != (WEST_SUBJECTS, len(WEST_OBJECTS)):
        raise InputError(
            f"cell array of the wrong shape {cell.shape}: expected {WEST_SUBJECTS} subjects x "
            f"{len(WEST_OBJECTS)} objects",
            source=path,
        )
    out: list[list[FloatArray]] = []
    for s in range(WEST_SUBJECTS):
        out.append([_west_entry(cell[s, o], path, s + 1, o + 1, n_columns) for o in range(len(WEST_OBJECTS))])
    return out


def _west_entry(entry: object, path: Path, s: int, o: int, n_columns: int) -> FloatArray:
    where = f"cell({s},{o})"
    try:
        raw = np.asarray(entry)
        if np.iscomplexobj(raw):  # a cast would silently drop the imaginary part
            raise InputError(f"{where} is a complex matrix: glove samples are real", source=path, field=where)
        values = np.asarray(raw, dtype=np.float64)
    except InputError:
        raise
    except (TypeError, ValueError):
        raise InputError(f"{where} is not a numeric matrix", source=path, field=where) from None
    if n_columns == 1 and values.ndim == 1:
        values = values[:, None]
    if values.ndim != 2 or values.shape[1] != n_columns:
        raise InputError(
            f"{where} has shape {values.shape}: expected {n_columns} column(s)", source=path, field=where
        )
    if not np.isfinite(values).all():
        row = int(np.argwhere(~np.isfinite(values))[0][0]) + 1
        raise InputError(f"{where} has non-finite values (first at row {row})", source=path, field=where)
    return values


def _west_indices(chosen: int | Sequence[int] | None, count: int, what: str, path: Path) -> list[int]:
    if chosen is None:
        indices = list(range(1, count + 1))
    elif isinstance(chosen, (int, np.integer)):
        indices = [int(chosen)]
    else:
        indices = [int(i) for i in chosen]
    for i in indices:
        if not 1 <= i <= count:
            raise InputError(f"{what} {i} out of range 1..{count}", source=path, field=what)
    return indices


def _equal_repetitions(data: FloatArray, path: Path, s: int, o: int) -> list[FloatArray]:
    n = data.shape[0]
    if n % WEST_REPETITIONS:
        raise InputError(
            f"cell({s},{o}) has {n} rows, not {WEST_REPETITIONS} equal repetitions; "
            "raw recordings need their time file (t_path)",
            source=path,
            field=f"cell({s},{o})",
        )
    return list(data.reshape(WEST_REPETITIONS, n // WEST_REPETITIONS, data.shape[1]))


def _timed_repetitions(
    times: FloatArray, data: FloatArray, t_path: Path, s: int, o: int, frame_rate: float
) -> list[FloatArray]:
    where = f"cell({s},{o})"
    t = times[:, 0]
    if t.size != data.shape[0]:
        raise InputError(
            f"{where}: {t.size} times for {data.shape[0]} samples (times and data length mismatch)",
            source=t_path,
            field=where,
        )
    steps = np.diff(t)
    resets = np.flatnonzero(steps < -WEST_CLOCK_RESET_S)
    bounds = np.r_[0, resets + 1, t.size]
    blocks = []
    for start, stop in zip(bounds[:-1], bounds[1:], strict=True):
        bad = np.flatnonzero(steps[start : stop - 1] <= 0)
        if bad.size:
            k = start + int(bad[0]) + 1
            raise InputError(
                f"{where}: non-monotonic times, {t[k]:g} s at row {k + 1} after {t[k - 1]:g} s",
                source=t_path,
                field=where,
            )
        if stop - start < 2:
            raise InputError(
                f"{where}: a repetition with a single sample at row {start + 1}", source=t_path, field=where
            )
        blocks.append(resample_uniform(t[start:stop], data[start:stop], frame_rate)[1])
    return blocks
