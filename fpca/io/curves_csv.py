"""Read sampled curves from CSV: a header row, then one row per sample time (time first, then curves).

This is the layout of the functional-data reference sets in ``data/fda/`` (e.g. ``pinch_N.csv``:
``t_s,rep01,...,rep20``, 151 rows).
"""

from __future__ import annotations

import csv
from pathlib import Path

import numpy as np
from numpy.typing import NDArray

from fpca.errors import InputError

FloatArray = NDArray[np.float64]


def read_curves_csv(path: str | Path) -> tuple[FloatArray, FloatArray, tuple[str, ...]]:
    """Read curves sampled at common times.

    Parameters
    ----------
    path : str or Path
        CSV file: a header row (time column name, then one name per curve), then numeric rows.

    Returns
    -------
    t : array, shape (n_samples,)
        Sample times (strictly increasing), in the file's time unit.
    Y : array, shape (n_samples, n_curves)
        Curve values, in the file's units.
    names : tuple of str, length n_curves
        Curve names from the header.

    Raises
    ------
    InputError
        Empty file, fewer than 2 columns, ragged rows, a non-numeric cell (with its line and column),
        fewer than 2 samples, or times that do not strictly increase.
    """
    source = Path(path)
    try:
        with source.open(newline="", encoding="utf-8-sig") as handle:
            rows = [(number, row) for number, row in enumerate(csv.reader(handle), start=1) if row]
    except OSError as exc:
        raise InputError(f"cannot read file: {exc.strerror or exc}", source=source) from exc
    except (UnicodeDecodeError, csv.Error) as exc:
        raise InputError(f"not a readable CSV text file: {exc}", source=source) from exc
    if not rows:
        raise InputError("empty file: expected a header row and sample rows", source=source)
    header_line, header = rows[0]
    names = tuple(name.strip() for name in header)
    if len(names) < 2:
        raise InputError(
            f"need at least 2 columns (time, then one or more curves), got {len(names)}",
            source=source,
            line=header_line,
        )
    values = np.array([_parse_row(row, number, names, source) for number, row in rows[1:]], dtype=np.float64)
    if values.shape[0] < 2:
        raise InputError(f"need at least 2 sample rows, got {values.shape[0]}", source=source)
    t = values[:, 0]
    _check_increasing(t, [number for number, _ in rows[1:]], names[0], source)
    return t.copy(), values[:, 1:].copy(), names[1:]


def _parse_row(row: list[str], number: int, names: tuple[str, ...], source: Path) -> list[float]:
    if len(row) != len(names):
        raise InputError(
            f"ragged row: {len(row)} cells where the header has {len(names)} columns",
            source=source,
            line=number,
        )
    out = []
    for column, cell in enumerate(row, start=1):
        try:
            value = float(cell)
        except ValueError:
            raise InputError(
                f"non-numeric cell {cell.strip()!r} in column {column}",
                source=source,
                line=number,
                field=names[column - 1],
            ) from None
        if not np.isfinite(value):
            raise InputError(
                f"non-finite cell {cell.strip()!r} in column {column}",
                source=source,
                line=number,
                field=names[column - 1],
            )
        out.append(value)
    return out


def _check_increasing(t: FloatArray, lines: list[int], name: str, source: Path) -> None:
    bad = np.flatnonzero(np.diff(t) <= 0)
    if bad.size:
        i = int(bad[0]) + 1
        raise InputError(
            f"time must strictly increase: {t[i]:g} follows {t[i - 1]:g}", source=source, line=lines[i], field=name
        )
