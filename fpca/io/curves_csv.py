"""Read sampled curves from CSV: a header row, then one row per sample time (time first, then curves).

This is the layout of the functional-data reference sets in ``data/fda/`` (e.g. ``pinch_N.csv``:
``t_s,rep01,...,rep20``, 151 rows).
"""

from __future__ import annotations

from pathlib import Path

from fpca.arrays import FloatArray
from fpca.errors import InputError
from fpca.io.csv_table import read_csv_table


def read_curves_csv(path: str | Path) -> tuple[FloatArray, FloatArray, tuple[str, ...]]:
    """Read curves sampled at common times.

    Parameters
    ----------
    path : str or Path
        CSV file: a header row (time column name, then one name per curve), then numeric rows, parsed by
        :func:`fpca.io.csv_table.read_csv_table` (``,`` ``;`` or tab; ``#`` comment lines skipped).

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
    DataNotFoundError
        The file does not exist (an :class:`~fpca.errors.InputError` too).
    InputError
        Empty file, fewer than 2 columns, ragged rows, a non-numeric cell (with its line and column),
        fewer than 2 samples, or times that do not strictly increase.
    """
    table = read_csv_table(path, header=True)
    if len(table.names) < 2:
        raise InputError(
            f"need at least 2 columns (time, then one or more curves), got {len(table.names)}",
            source=table.source,
            line=table.header_line,
        )
    if table.n_rows < 2:
        raise InputError(f"need at least 2 sample rows, got {table.n_rows}", source=table.source)
    table.check_times_increase(0)
    return table.values[:, 0].copy(), table.values[:, 1:].copy(), table.names[1:]
