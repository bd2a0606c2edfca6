"""Files in and out: one CSV parser behind the glove and curve readers, one error for a missing file, atomic writes."""

from __future__ import annotations

import os
import stat
from collections.abc import Callable
from pathlib import Path
from typing import TypedDict

import pytest

from fpca.datasets.location import describe_file, load_registry
from fpca.errors import DataNotFoundError, InputError
from fpca.io.arm import read_arm_trial
from fpca.io.atomic import atomic_write_text, atomic_writer
from fpca.io.bvh import read_bvh
from fpca.io.csv_table import read_csv_table
from fpca.io.curves_csv import read_curves_csv
from fpca.io.glove_csv import read_glove_calibration, read_glove_csv
from fpca.io.west_mat import load_mat_variable, read_west_cell
from fpca.robot.export import read_trajectory
from tests.support.paths import MALFORMED_DIR

READERS: dict[str, Callable[[Path], object]] = {
    "glove csv": lambda p: read_glove_csv(p, frame_rate=60.0),
    "glove calibration": read_glove_calibration,
    "curves csv": read_curves_csv,
    "csv table": read_csv_table,
    "bvh": read_bvh,
    "arm trial": lambda p: read_arm_trial(str(p)),
    "west cell": read_west_cell,
    "mat variable": load_mat_variable,
    "robot trajectory": read_trajectory,
    "dataset manifest": load_registry,
    "manifest record": lambda p: describe_file(p.parent, p.name),
}


# --- a missing file --------------------------------------------------------------------------------


@pytest.mark.parametrize("read", READERS.values(), ids=READERS.keys())
def test_every_reader_reports_a_missing_file_as_data_not_found(tmp_path: Path, read) -> None:
    path = tmp_path / "absent.dat"
    with pytest.raises(DataNotFoundError, match="file not found") as err:
        read(path)
    assert err.value.source == str(path) and str(err.value).startswith(str(path))
    assert isinstance(err.value, InputError) and isinstance(err.value, FileNotFoundError)


def test_a_missing_time_file_of_west_cells_is_data_not_found_too(tmp_path: Path) -> None:
    x_path = MALFORMED_DIR / "west_raw_X.mat"
    with pytest.raises(DataNotFoundError, match="absent_t.mat"):
        read_west_cell(x_path, tmp_path / "absent_t.mat")


class _Where(TypedDict):
    """InputError's keyword arguments that say where."""

    source: str
    line: int
    field: str


def test_data_not_found_names_the_place_like_input_error() -> None:
    where: _Where = {"source": "a.csv", "line": 3, "field": "t"}
    assert str(DataNotFoundError("file not found", **where)) == "a.csv, line 3, field 't': file not found"
    assert str(DataNotFoundError("file not found", **where)) == str(InputError("file not found", **where))


# --- one CSV parser ------------------------------------------------------------------------------------


@pytest.mark.parametrize(
    ("text", "message", "line", "field"),
    [
        ("t,a,b\n0,1,2\n1,3\n", "ragged row: 2 cells where the header has 3 columns", 3, None),
        ("t,a,b\n0,1,2\n1,3,4,5\n", "ragged row: 4 cells where the header has 3 columns", 3, None),
        ("t,a,b\n0,1,2\n1,3,x\n", "non-numeric cell 'x' in column 3", 3, "b"),
        ("t,a,b\n0,1,2\n1,,4\n", "empty cell in column 2", 3, "a"),
        ("t,a\n0,nan\n", "NaN value 'nan' in column 2", 2, "a"),
        ("t,a\n0,-inf\n", "infinite value '-inf' in column 2", 2, "a"),
        ("t,a,a\n0,1,2\n", "duplicate column name 'a'", 1, "a"),
        ("t,a\n", "header only", 1, None),
        ("\n# nothing but a comment\n", "empty file", None, None),
    ],
)
def test_glove_and_curve_readers_report_a_bad_table_the_same_way(
    tmp_path: Path, text: str, message: str, line: int | None, field: str | None
) -> None:
    path = tmp_path / "bad.csv"
    path.write_text(text)
    errors = []
    for read in (READERS["glove csv"], read_curves_csv):
        with pytest.raises(InputError) as err:
            read(path)
        errors.append(err.value)
    glove, curves = errors
    assert message in glove.reason and glove.reason == curves.reason
    assert (glove.source, glove.line, glove.field) == (curves.source, curves.line, curves.field)
    assert (glove.source, glove.line, glove.field) == (str(path), line, field)


def test_times_that_do_not_increase_name_line_and_column_in_both_readers(tmp_path: Path) -> None:
    path = tmp_path / "times.csv"
    path.write_text("time,a\n0,1\n0.5,2\n0.5,3\n0.7,4\n1.0,5\n")
    for read in (READERS["glove csv"], read_curves_csv):
        with pytest.raises(InputError, match="time does not strictly increase: 0.5( s)? after 0.5") as err:
            read(path)
        assert (err.value.line, err.value.field) == (4, "time")


def test_csv_table_finds_the_delimiter_skips_comments_and_keeps_file_lines(tmp_path: Path) -> None:
    path = tmp_path / "glove.csv"
    path.write_text("# exported by the glove software\n\ntime; thumb ;index\n0;1;2\n\n0.1;3;4.5\n")
    table = read_csv_table(path)
    assert table.names == ("time", "thumb", "index") and table.header_line == 3
    assert table.values.tolist() == [[0.0, 1.0, 2.0], [0.1, 3.0, 4.5]] and table.lines == (4, 6)


def test_csv_table_without_a_header_names_the_columns(tmp_path: Path) -> None:
    tabs, spaces = tmp_path / "tabs.tsv", tmp_path / "spaces.txt"
    tabs.write_text("0\t1\n1\t2\n")
    spaces.write_text("0  1\n1 2\n")
    for path in (tabs, spaces):
        table = read_csv_table(path, unnamed="sensor_{}")
        assert table.names == ("sensor_0", "sensor_1") and not table.has_header
        assert table.values.tolist() == [[0.0, 1.0], [1.0, 2.0]]
    forced = read_csv_table(tabs, header=True)
    assert forced.names == ("0", "1") and forced.n_rows == 1 and forced.lines == (2,)


# --- atomic writes ---------------------------------------------------------------------------------------


def test_atomic_writer_replaces_the_target_only_when_the_block_completes(tmp_path: Path) -> None:
    target = tmp_path / "out.bin"
    target.write_bytes(b"old")
    with pytest.raises(RuntimeError), atomic_writer(target) as f:
        f.write(b"half of the new")
        raise RuntimeError("rejected")
    assert target.read_bytes() == b"old" and [p.name for p in tmp_path.iterdir()] == ["out.bin"]
    with atomic_writer(target) as f:
        f.write(b"new")
    assert target.read_bytes() == b"new" and [p.name for p in tmp_path.iterdir()] == ["out.bin"]


@pytest.mark.parametrize(("umask", "mode"), [(0o022, 0o644), (0o077, 0o600), (0o002, 0o664)])
def test_atomic_writes_get_the_permissions_the_umask_allows(tmp_path: Path, umask: int, mode: int) -> None:
    previous = os.umask(umask)
    try:
        path = atomic_write_text(tmp_path / "nested" / "report.json", "{}")
    finally:
        os.umask(previous)
    assert stat.S_IMODE(path.stat().st_mode) == mode and path.read_text() == "{}"
