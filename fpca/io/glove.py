"""Data-glove recordings: CSV exports (e.g. a 5DT glove), the West CyberGlove .mat cells, calibration.

Two readers produce :class:`~fpca.motion.Trial` objects at a fixed frame rate:

- :func:`read_glove_csv` reads one recording per CSV file (one column per sensor, optional time column);
- :func:`read_west_cell` reads the 7 x 5 (subject x object) MATLAB cell arrays of West & Hogan's
  reach-and-grasp CyberGlove data.

Irregularly time-stamped samples are put on a fixed-rate grid by :func:`resample_uniform` (linear
interpolation). :class:`GloveCalibration` maps raw sensor values to [0, 1] as in the thesis's 5DT
workflow (each sensor's range in a calibration recording where the hand opens and closes fully).
"""

from __future__ import annotations

import csv
import re
from collections.abc import Callable, Sequence
from dataclasses import dataclass, replace
from pathlib import Path

import numpy as np
from numpy.typing import ArrayLike, NDArray

from fpca.errors import DataNotFoundError, InputError
from fpca.motion import MIN_FRAMES, Trial

FloatArray = NDArray[np.float64]

#: Header names (lower-cased, letters only: "Time [s]" -> "times") taken as the time column, in seconds.
TIME_COLUMN_NAMES = frozenset(
    {"t", "ts", "time", "times", "timestamp", "timestamps", "sec", "secs", "seconds"}
)
#: Samples whose times stay within this fraction of a period of a uniform grid are used as they are.
UNIFORM_TOLERANCE = 0.05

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


# --------------------------------------------------------------------------------------------------
# Resampling


def resample_uniform(t: ArrayLike, X: ArrayLike, rate: float) -> tuple[FloatArray, FloatArray]:
    """Resample irregularly timed samples onto a fixed-rate grid by linear interpolation.

    Linear rather than PCHIP: it is exact at the recorded samples, never overshoots (calibrated values
    stay inside [0, 1]), and is cheap; smoothness comes later from the penalised B-spline fit, which
    would also absorb PCHIP's extra C1 continuity. The grid starts at ``t[0]`` and stops at the last
    grid point not after ``t[-1]``, so nothing is extrapolated.

    Parameters
    ----------
    t : array, shape (n_samples,)
        Sample times, s, strictly increasing.
    X : array, shape (n_samples,) or (n_samples, n_channels)
        Samples, any units.
    rate : float
        Output sampling rate, Hz.

    Returns
    -------
    t_new : array, shape (n_new,)
        ``t[0] + k / rate``, s.
    X_new : array, shape (n_new,) or (n_new, n_channels)
        Interpolated samples, same units as ``X``.
    """
    times = np.asarray(t, dtype=np.float64)
    values = np.asarray(X, dtype=np.float64)
    _check_resample_input(times, values, rate)
    n_new = int(np.floor((times[-1] - times[0]) * rate + 1e-9)) + 1
    t_new = times[0] + np.arange(n_new) / rate
    left = np.clip(np.searchsorted(times, t_new, side="right") - 1, 0, len(times) - 2)
    weight = (t_new - times[left]) / (times[left + 1] - times[left])
    if values.ndim == 2:
        weight = weight[:, None]
    X_new = values[left] * (1.0 - weight) + values[left + 1] * weight
    return t_new, X_new


def _check_resample_input(times: FloatArray, values: FloatArray, rate: float) -> None:
    if times.ndim != 1 or times.size < 2:
        raise InputError(f"times must be 1-D with at least 2 samples, got shape {times.shape}")
    if values.ndim not in (1, 2) or values.shape[0] != times.size:
        raise InputError(f"samples of shape {values.shape} do not match {times.size} times")
    if not (np.isfinite(times).all() and np.isfinite(values).all()):
        raise InputError("times and samples must be finite")
    if np.any(np.diff(times) <= 0):
        raise InputError("times must be strictly increasing")
    if not (np.isfinite(rate) and rate > 0):
        raise InputError(f"resampling rate must be positive, got {rate}")


def _on_fixed_grid(times: FloatArray, rate: float) -> bool:
    """Whether ``times`` already lie (within :data:`UNIFORM_TOLERANCE` of a period) on ``t0 + k / rate``."""
    grid = times[0] + np.arange(times.size) / rate
    return bool(np.max(np.abs(times - grid)) * rate <= UNIFORM_TOLERANCE)


# --------------------------------------------------------------------------------------------------
# CSV glove recordings


@dataclass(frozen=True)
class _Table:
    """A parsed CSV: column names, numeric values and the file line of every value row."""

    names: tuple[str, ...]
    values: FloatArray  # (n_rows, n_columns)
    lines: tuple[int, ...]
    has_header: bool


def read_glove_csv(
    path: str | Path,
    *,
    time_column: str | int | None = "auto",
    frame_rate: float | None = None,
    calibration: GloveCalibration | None = None,
    label: str = "",
    dof_units: str | Sequence[str] = "unit",
) -> Trial:
    """Read one glove recording from a CSV file: one column per sensor, optionally a time column.

    The delimiter is the most frequent of ``,`` ``;`` and tab in the first row (whitespace if none);
    blank lines and lines starting with ``#`` are skipped. The first row is a header of sensor names
    if any of its cells is not a number; otherwise the sensor columns (all but the time column) are named
    ``sensor_0, sensor_1, ...``.

    Time column (seconds) with ``time_column="auto"``: with a header, the first column named like
    ``t``, ``time``, ``timestamp``, ``seconds`` (case, spaces, brackets and unit suffixes such as
    ``"Time [s]"`` ignored; see :data:`TIME_COLUMN_NAMES`); without a header, the first column if it
    is strictly increasing (there are other columns). Pass a name or a 0-based index to choose, or
    ``None`` when there is no time column (then ``frame_rate`` is required).

    With a time column the samples are put on a fixed grid: at ``frame_rate`` if given, else at the
    mean rate if the samples already lie on its grid (within 5 % of a period: a regular clock with
    jitter), else at the median sampling rate. Samples already on the grid are kept as they are;
    otherwise they are resampled by :func:`resample_uniform`. ``calibration`` is applied last.

    Parameters
    ----------
    path : path of the CSV file
    time_column : "auto", column name, 0-based column index, or None
    frame_rate : float, Hz, optional
    calibration : GloveCalibration, optional
        Maps raw values to [0, 1] (units become ``"unit"``).
    label : str
        Motion class of the recording.
    dof_units : str or sequence of str
        Units of the sensor columns (one for all, or one per sensor).

    Returns
    -------
    Trial
        ``data`` of shape (n_frames, n_sensors); ``meta`` has ``t0`` (s, first time or 0),
        ``time_column`` (its name; its index if the file has no header; or None) and ``resampled`` (bool).

    Raises
    ------
    InputError
        Empty file, header without data, ragged row, non-numeric / NaN / infinite cell (with line and
        column), time not increasing, unknown time column, missing frame rate.
    DataNotFoundError
        The file does not exist.
    """
    table = _parse_csv(Path(path))
    if table.values.shape[0] < MIN_FRAMES:
        raise InputError(
            f"only {table.values.shape[0]} data row(s), a recording needs at least {MIN_FRAMES}", source=path
        )
    time_index = _time_column_index(table, time_column, path)
    sensor_index = [j for j in range(len(table.names)) if j != time_index]
    if not sensor_index:
        raise InputError("no sensor columns besides the time column", source=path)
    if table.has_header:
        names = tuple(table.names[j] for j in sensor_index)
    else:  # number the sensors, not the file columns
        names = tuple(f"sensor_{k}" for k in range(len(sensor_index)))
    data = table.values[:, sensor_index]
    units = (dof_units,) * len(names) if isinstance(dof_units, str) else tuple(dof_units)
    if time_index is None:
        if frame_rate is None:
            raise InputError("no time column: give frame_rate (Hz)", source=path, field="frame_rate")
        rate, t0, resampled = float(frame_rate), 0.0, False
    else:
        times = table.values[:, time_index]
        _check_times_increase(times, table, time_index, path)
        data, rate, resampled = _fixed_rate(times, data, frame_rate)
        t0 = float(times[0])
    meta: dict[str, object] = {
        "t0": t0,
        "time_column": None
        if time_index is None
        else table.names[time_index]
        if table.has_header
        else time_index,
        "resampled": resampled,
    }
    trial = Trial(data, names, units, rate, label=label, source=str(path), meta=meta)
    return trial if calibration is None else calibration.apply(trial)


def _fixed_rate(
    times: FloatArray, data: FloatArray, frame_rate: float | None
) -> tuple[FloatArray, float, bool]:
    """Samples on a fixed grid: as they are if already regular, else resampled (median rate by default)."""
    if frame_rate is None:
        # jittered but regular clocks (e.g. 60 Hz stamped in whole ms) sit on the grid of their mean rate
        mean_rate = float((times.size - 1) / (times[-1] - times[0]))
        if _on_fixed_grid(times, mean_rate):
            return data, mean_rate, False
    rate = float(frame_rate) if frame_rate is not None else float(1.0 / np.median(np.diff(times)))
    if _on_fixed_grid(times, rate):
        return data, rate, False
    return resample_uniform(times, data, rate)[1], rate, True


def _read_text(path: Path) -> str:
    if not path.exists():
        raise DataNotFoundError(f"{path}: no such file")
    try:
        return path.read_text(encoding="utf-8-sig")
    except (OSError, UnicodeDecodeError) as exc:
        raise InputError(f"cannot read the file as UTF-8 text ({exc})", source=path) from exc


def _split_rows(text: str) -> list[tuple[int, list[str]]]:
    """(file line number, cells) of every non-blank, non-comment line."""
    content = [
        (i, line)
        for i, line in enumerate(text.splitlines(), start=1)
        if line.strip() and not line.lstrip().startswith("#")
    ]
    if not content:
        return []
    first = content[0][1]
    counts = {d: first.count(d) for d in (",", ";", "\t")}
    delimiter = max(counts, key=lambda d: counts[d])
    if counts[delimiter] == 0:
        return [(i, line.split()) for i, line in content]
    return [(i, [c.strip() for c in next(csv.reader([line], delimiter=delimiter))]) for i, line in content]


def _is_number(cell: str) -> bool:
    try:
        float(cell)
    except ValueError:
        return False
    return True


def _parse_csv(path: Path) -> _Table:
    rows = _split_rows(_read_text(path))
    if not rows:
        raise InputError("empty file: no header and no data rows", source=path)
    has_header = not all(_is_number(c) for c in rows[0][1])
    if has_header:
        header_line, names = rows[0][0], tuple(rows[0][1])
        _check_header(names, path, header_line)
        rows = rows[1:]
        if not rows:
            raise InputError(
                "header only: the file has a header row but no data rows", source=path, line=header_line
            )
    else:
        names = tuple(f"sensor_{j}" for j in range(len(rows[0][1])))
    values = np.array([_parse_row(cells, line, names, has_header, path) for line, cells in rows])
    return _Table(names, values, tuple(line for line, _ in rows), has_header)


def _check_header(names: tuple[str, ...], path: Path, line: int) -> None:
    for j, name in enumerate(names):
        if not name:
            raise InputError(f"empty column name in header column {j + 1}", source=path, line=line)
    seen: set[str] = set()
    for name in names:
        if name in seen:
            raise InputError(
                f"duplicate column name {name!r} in the header", source=path, line=line, field=name
            )
        seen.add(name)


def _parse_row(
    cells: list[str], line: int, names: tuple[str, ...], has_header: bool, path: Path
) -> list[float]:
    if len(cells) != len(names):
        reference = "the header has" if has_header else "the first row has"
        raise InputError(
            f"ragged row: {len(cells)} values where {reference} {len(names)} columns", source=path, line=line
        )
    out = []
    for j, (cell, name) in enumerate(zip(cells, names, strict=True)):
        try:
            value = float(cell)
        except ValueError:
            what = "empty cell" if not cell else f"non-numeric value {cell!r}"
            raise InputError(f"{what} in column {j + 1}", source=path, line=line, field=name) from None
        if not np.isfinite(value):
            what = "NaN" if np.isnan(value) else "infinite"
            raise InputError(f"{what} value {cell!r} in column {j + 1}", source=path, line=line, field=name)
        out.append(value)
    return out


def _time_column_index(table: _Table, time_column: str | int | None, path: str | Path) -> int | None:
    if time_column is None:
        return None
    if isinstance(time_column, int):
        if not 0 <= time_column < len(table.names):
            raise InputError(
                f"time column index {time_column} out of range (file has {len(table.names)} columns)",
                source=path,
                field="time_column",
            )
        return time_column
    if time_column != "auto":
        if time_column not in table.names:
            raise InputError(
                f"no time column named {time_column!r}; columns are {list(table.names)}",
                source=path,
                field="time_column",
            )
        return table.names.index(time_column)
    if table.has_header:
        for j, name in enumerate(table.names):
            if re.sub(r"[^a-z]", "", name.lower()) in TIME_COLUMN_NAMES:
                return j
        return None
    first = table.values[:, 0]
    if len(table.names) > 1 and first.size > 1 and np.all(np.diff(first) > 0):
        return 0
    return None


def _check_times_increase(times: FloatArray, table: _Table, time_index: int, path: str | Path) -> None:
    steps = np.diff(times)
    bad = np.flatnonzero(steps <= 0)
    if bad.size:
        k = int(bad[0]) + 1
        raise InputError(
            f"time does not increase: {times[k]:g} s after {times[k - 1]:g} s ({bad.size} such step(s))",
            source=path,
            line=table.lines[k],
            field=table.names[time_index],
        )


# --------------------------------------------------------------------------------------------------
# Calibration


@dataclass(frozen=True, eq=False)
class GloveCalibration:
    """Per-sensor raw range of a glove, mapping raw values to [0, 1] (the 5DT calibration workflow).

    Attributes
    ----------
    mins, maxs : array, shape (n_sensors,)
        Raw value of each sensor with the hand fully open / fully closed (raw units). Read-only.
    dof_names : tuple of str or None
        Sensor names the calibration was made for; when given, :meth:`apply` checks them.
    source : str
        Where the ranges came from (the calibration recording), for error messages.
    """

    mins: FloatArray
    maxs: FloatArray
    dof_names: tuple[str, ...] | None = None
    source: str = ""

    def __post_init__(self) -> None:
        mins = np.array(self.mins, dtype=np.float64, copy=True).reshape(-1)
        maxs = np.array(self.maxs, dtype=np.float64, copy=True).reshape(-1)
        where = self.source or None
        if mins.shape != maxs.shape or mins.size == 0:
            raise InputError(f"{mins.size} minima for {maxs.size} maxima", source=where)
        if self.dof_names is not None and len(self.dof_names) != mins.size:
            raise InputError(f"{len(self.dof_names)} sensor names for {mins.size} ranges", source=where)
        if not (np.isfinite(mins).all() and np.isfinite(maxs).all()):
            raise InputError("calibration ranges must be finite", source=where)
        flat = np.flatnonzero(maxs <= mins)
        if flat.size:
            j = int(flat[0])
            name = self.dof_names[j] if self.dof_names is not None else f"sensor_{j}"
            raise InputError(
                f"zero range sensor {name!r}: max {maxs[j]:g} <= min {mins[j]:g}; the "
                "calibration recording must open and close the hand fully",
                source=where,
                field=name,
            )
        mins.setflags(write=False)
        maxs.setflags(write=False)
        object.__setattr__(self, "mins", mins)
        object.__setattr__(self, "maxs", maxs)
        if self.dof_names is not None:
            object.__setattr__(self, "dof_names", tuple(self.dof_names))

    @classmethod
    def from_minmax(
        cls, mins: ArrayLike, maxs: ArrayLike, dof_names: Sequence[str] | None = None
    ) -> GloveCalibration:
        """A calibration from known per-sensor ranges, each of shape (n_sensors,), raw units."""
        return cls(
            np.asarray(mins, dtype=np.float64),
            np.asarray(maxs, dtype=np.float64),
            None if dof_names is None else tuple(dof_names),
        )

    @classmethod
    def from_recording(cls, recording: Trial | str | Path, **read_options: object) -> GloveCalibration:
        """The per-sensor min/max of a calibration recording (the user opens and closes the hand).

        ``recording`` is a trial or the path of a glove CSV (read with :func:`read_glove_csv` and
        ``read_options``; a frame rate is not needed for calibration, so 1 Hz stands in if none is
        given).
        """
        if not isinstance(recording, Trial):
            options = {"frame_rate": None, **read_options}
            try:
                recording = read_glove_csv(recording, **options)  # type: ignore[arg-type]
            except InputError as exc:
                if exc.field != "frame_rate":
                    raise
                recording = read_glove_csv(recording, **{**options, "frame_rate": 1.0})  # type: ignore[arg-type]
        return cls(
            recording.data.min(axis=0),
            recording.data.max(axis=0),
            recording.dof_names,
            source=recording.source,
        )

    @property
    def n_sensors(self) -> int:
        return int(self.mins.size)

    def apply(self, trial: Trial) -> Trial:
        """The trial with every sensor mapped to ``(raw - min) / (max - min)``, clipped to [0, 1].

        Returns a trial of the same shape (n_frames, n_sensors) with units ``"unit"``.
        """
        if trial.n_dof != self.n_sensors:
            raise InputError(
                f"calibration has {self.n_sensors} sensors, the trial {trial.n_dof}",
                source=trial.source or None,
            )
        if self.dof_names is not None and trial.dof_names != self.dof_names:
            raise InputError(
                f"sensor names {list(trial.dof_names)} differ from the calibration's {list(self.dof_names)}",
                source=trial.source or None,
                field="dof_names",
            )
        scaled = np.clip((trial.data - self.mins) / (self.maxs - self.mins), 0.0, 1.0)
        meta = {**trial.meta, "calibration": self.source or "min/max"}
        return replace(trial, data=scaled, units=("unit",) * trial.n_dof, meta=meta)


# --------------------------------------------------------------------------------------------------
# West CyberGlove .mat cells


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
        raise DataNotFoundError(f"{path}: no such file")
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
        values = np.asarray(entry, dtype=np.float64)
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
