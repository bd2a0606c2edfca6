"""Data-glove recordings exported as CSV (e.g. a 5DT glove): one column per sensor, optional time column.

:func:`read_glove_csv` gives a :class:`~fpca.motion.Trial` at a fixed frame rate, resampling irregular
time stamps (:mod:`fpca.io.resample`) and optionally applying a :class:`~fpca.io.calibration.GloveCalibration`;
:func:`read_glove_calibration` makes that calibration from a recording in which the hand opens and closes fully.
The table itself is parsed by :mod:`fpca.io.csv_table`.
"""

from __future__ import annotations

import re
from collections.abc import Sequence
from pathlib import Path

import numpy as np

from fpca.errors import InputError
from fpca.io.calibration import GloveCalibration
from fpca.io.csv_table import CsvTable, read_csv_table
from fpca.io.resample import to_fixed_rate
from fpca.motion import MIN_FRAMES, Trial

#: Most frames a recording may have once on its fixed grid (~2.8 h at 100 Hz): a clock whose span or spacing lies
#: (a stray 1e9 s stamp, samples 1 ns apart) would otherwise ask for a grid of billions of frames.
MAX_FRAMES = 1_000_000

#: Header names (lower-cased, letters only: "Time [s]" -> "times") taken as the time column, in seconds.
TIME_COLUMN_NAMES = frozenset(
    {"t", "ts", "time", "times", "timestamp", "timestamps", "sec", "secs", "seconds"}
)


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
    otherwise they are resampled by :func:`~fpca.io.resample.resample_uniform`. ``calibration`` is
    applied last.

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
    DataNotFoundError
        The file does not exist (an :class:`~fpca.errors.InputError` too).
    InputError
        Empty file, header without data, ragged row, non-numeric / NaN / infinite cell (with line and
        column), time not increasing, unknown time column, missing frame rate.
    """
    table = read_csv_table(path, unnamed="sensor_{}")
    if table.n_rows < MIN_FRAMES:
        raise InputError(
            f"only {table.n_rows} data row(s), a recording needs at least {MIN_FRAMES}", source=table.source
        )
    time_index = _time_column_index(table, time_column)
    sensor_index = [j for j in range(len(table.names)) if j != time_index]
    if not sensor_index:
        raise InputError("no sensor columns besides the time column", source=table.source)
    if table.has_header:
        names = tuple(table.names[j] for j in sensor_index)
    else:  # number the sensors, not the file columns
        names = tuple(f"sensor_{k}" for k in range(len(sensor_index)))
    data = table.values[:, sensor_index]
    units = (dof_units,) * len(names) if isinstance(dof_units, str) else tuple(dof_units)
    if time_index is None:
        if frame_rate is None:
            raise InputError("no time column: give frame_rate (Hz)", source=table.source, field="frame_rate")
        rate, t0, resampled = float(frame_rate), 0.0, False
    else:
        table.check_times_increase(time_index, unit=" s")
        times = table.values[:, time_index]
        _check_grid_size(times, frame_rate, table.source)
        data, rate, resampled = to_fixed_rate(times, data, frame_rate)
        t0 = float(times[0])
    meta: dict[str, object] = {
        "t0": t0,
        "time_column": _time_column_label(table, time_index),
        "resampled": resampled,
    }
    trial = Trial(data, names, units, rate, label=label, source=table.source, meta=meta)
    return trial if calibration is None else calibration.apply(trial)


def read_glove_calibration(
    path: str | Path, *, time_column: str | int | None = "auto", frame_rate: float | None = None
) -> GloveCalibration:
    """The calibration of a glove from a CSV recording in which the hand opens and closes fully.

    The file is read as by :func:`read_glove_csv` (``time_column`` and ``frame_rate`` as there); a frame
    rate is not needed for calibration, so 1 Hz stands in when the file has no time column and none is given.
    Each sensor's range is its min/max over the recording (:meth:`GloveCalibration.from_recording`).

    Raises
    ------
    InputError
        As :func:`read_glove_csv`; also a sensor whose range is zero (the hand did not open and close).
    """
    try:
        recording = read_glove_csv(path, time_column=time_column, frame_rate=frame_rate)
    except InputError as exc:
        if exc.field != "frame_rate":
            raise
        recording = read_glove_csv(path, time_column=time_column, frame_rate=1.0)
    return GloveCalibration.from_recording(recording)


def _check_grid_size(times: np.ndarray, frame_rate: float | None, source: str) -> None:
    """InputError when the fixed grid of ``times`` (s, increasing) would exceed :data:`MAX_FRAMES` frames."""
    with np.errstate(over="ignore", divide="ignore"):
        span = float(times[-1] - times[0])
        rate = float(frame_rate) if frame_rate is not None else float(1.0 / np.median(np.diff(times)))
        n_frames = span * rate + 1.0
    if not (np.isfinite(span) and np.isfinite(rate)):
        raise InputError(f"the time column spans {span:g} s at {rate:g} Hz: not a clock this reader can grid",
                         source=source, field="time")
    if n_frames > MAX_FRAMES:
        raise InputError(f"{span:g} s at {rate:g} Hz would make {n_frames:.3g} frames; at most {MAX_FRAMES} "
                         "(does the time column lie, or is it not in seconds?)", source=source, field="time")


def _time_column_index(table: CsvTable, time_column: str | int | None) -> int | None:
    if time_column is None:
        return None
    if isinstance(time_column, int):
        if not 0 <= time_column < len(table.names):
            raise InputError(
                f"time column index {time_column} out of range (file has {len(table.names)} columns)",
                source=table.source,
                field="time_column",
            )
        return time_column
    if time_column != "auto":
        if time_column not in table.names:
            raise InputError(
                f"no time column named {time_column!r}; columns are {list(table.names)}",
                source=table.source,
                field="time_column",
            )
        return table.names.index(time_column)
    if table.has_header:
        for j, name in enumerate(table.names):
            if re.sub(r"[^a-z]", "", name.lower()) in TIME_COLUMN_NAMES:
                return j
        return None
    first = table.values[:, 0]
    if len(table.names) > 1 and first.size > 1 and bool(np.all(np.diff(first) > 0)):
        return 0
    return None


def _time_column_label(table: CsvTable, time_index: int | None) -> str | int | None:
    """What ``meta["time_column"]`` records: the column's name, its index without a header, or None."""
    if time_index is None or not table.has_header:
        return time_index
    return table.names[time_index]
