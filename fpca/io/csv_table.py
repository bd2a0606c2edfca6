"""Numeric CSV tables: the one parser behind the glove and curve readers, with errors naming file, line, column.

A table is an optional header row of column names, then rows of numbers. The delimiter is the most
frequent of ``,`` ``;`` and tab in the first row (whitespace if none); blank lines and lines starting
with ``#`` are skipped. Every value row keeps its file line, so later checks (e.g. a time column that
does not increase) can say where the fault is.
"""

from __future__ import annotations

import csv
from dataclasses import dataclass
from pathlib import Path

import numpy as np

from fpca.arrays import FloatArray
from fpca.errors import InputError
from fpca.io.text_file import read_text

DELIMITERS = (",", ";", "\t")


@dataclass(frozen=True, eq=False)
class CsvTable:
    """A parsed numeric CSV.

    Attributes
    ----------
    source : str
        The file, for error messages.
    names : tuple of str, length n_columns
        Column names from the header, or generated (``unnamed`` of :func:`read_csv_table`) without one.
    values : array, shape (n_rows, n_columns)
        The numbers, all finite, in the file's units.
    lines : tuple of int, length n_rows
        File line (1-based) of every value row.
    header_line : int or None
        File line of the header row; None when the file has no header.
    """

    source: str
    names: tuple[str, ...]
    values: FloatArray
    lines: tuple[int, ...]
    header_line: int | None

    @property
    def has_header(self) -> bool:
        return self.header_line is not None

    @property
    def n_rows(self) -> int:
        return int(self.values.shape[0])

    def check_times_increase(self, column: int, unit: str = "") -> None:
        """Raise :class:`InputError` at the first row where column ``column`` does not strictly increase.

        ``unit`` (e.g. ``" s"``) is appended to the values in the message.
        """
        times = self.values[:, column]
        bad = np.flatnonzero(np.diff(times) <= 0)
        if bad.size:
            k = int(bad[0]) + 1
            raise InputError(
                f"time does not strictly increase: {times[k]:g}{unit} after {times[k - 1]:g}{unit} "
                f"({bad.size} such step(s))",
                source=self.source,
                line=self.lines[k],
                field=self.names[column],
            )


def read_csv_table(path: str | Path, *, header: bool | None = None, unnamed: str = "column_{}") -> CsvTable:
    """Read a numeric CSV file (see the module docstring for the layout).

    Parameters
    ----------
    path : path of the file (UTF-8, an optional byte-order mark is ignored)
    header : bool or None
        True: the first row is a header. None: it is one if any of its cells is not a number.
    unnamed : str
        Column names without a header, formatted with the 0-based column index.

    Returns
    -------
    CsvTable

    Raises
    ------
    DataNotFoundError
        The file does not exist.
    InputError
        Unreadable or not UTF-8, empty, a header without data rows, an empty or duplicate column name, a
        ragged row, an empty, non-numeric, NaN or infinite cell (with line, column number and name).
    """
    source = Path(path)
    rows = _split_rows(read_text(source), source)
    if not rows:
        raise InputError("empty file: no header and no data rows", source=source)
    first_line, first = rows[0]
    if header is None:
        header = not all(_is_number(cell) for cell in first)
    if header:
        names = tuple(first)
        _check_header(names, source, first_line)
        rows = rows[1:]
        if not rows:
            raise InputError(
                "header only: the file has a header row but no data rows", source=source, line=first_line
            )
    else:
        names = tuple(unnamed.format(j) for j in range(len(first)))
    reference = "the header has" if header else "the first row has"
    values = np.array([_parse_row(cells, line, names, reference, source) for line, cells in rows], dtype=np.float64)
    return CsvTable(
        str(source), names, values, tuple(line for line, _ in rows), first_line if header else None
    )


def _split_rows(text: str, source: Path) -> list[tuple[int, list[str]]]:
    """(file line number, stripped cells) of every non-blank, non-comment line."""
    content = [
        (i, line)
        for i, line in enumerate(text.splitlines(), start=1)
        if line.strip() and not line.lstrip().startswith("#")
    ]
    if not content:
        return []
    first = content[0][1]
    counts = {d: first.count(d) for d in DELIMITERS}
    delimiter = max(counts, key=lambda d: counts[d])
    if counts[delimiter] == 0:
        return [(i, line.split()) for i, line in content]
    rows = []
    for i, line in content:
        try:
            cells = next(csv.reader([line], delimiter=delimiter))
        except csv.Error as exc:
            raise InputError(f"malformed CSV row ({exc})", source=source, line=i) from None
        rows.append((i, [cell.strip() for cell in cells]))
    return rows


def _is_number(cell: str) -> bool:
    try:
        float(cell)
    except ValueError:
        return False
    return True


def _check_header(names: tuple[str, ...], source: Path, line: int) -> None:
    for j, name in enumerate(names):
        if not name:
            raise InputError(f"empty column name in header column {j + 1}", source=source, line=line)
    seen: set[str] = set()
    for name in names:
        if name in seen:
            raise InputError(
                f"duplicate column name {name!r} in the header", source=source, line=line, field=name
            )
        seen.add(name)


def _parse_row(cells: list[str], line: int, names: tuple[str, ...], reference: str, source: Path) -> list[float]:
    if len(cells) != len(names):
        raise InputError(
            f"ragged row: {len(cells)} cells where {reference} {len(names)} columns", source=source, line=line
        )
    out = []
    for j, (cell, name) in enumerate(zip(cells, names, strict=True)):
        try:
            value = float(cell)
        except ValueError:
            what = "empty cell" if not cell else f"non-numeric cell {cell!r}"
            raise InputError(f"{what} in column {j + 1}", source=source, line=line, field=name) from None
        if not np.isfinite(value):
            what = "NaN" if np.isnan(value) else "infinite"
            raise InputError(f"{what} value {cell!r} in column {j + 1}", source=source, line=line, field=name)
        out.append(value)
    return out
