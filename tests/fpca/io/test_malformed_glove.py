"""Malformed glove CSV and West .mat inputs: each gives an InputError naming the file and the fault."""

from __future__ import annotations

import pytest

from fpca.errors import DataNotFoundError, InputError
from fpca.io.glove_csv import read_glove_calibration, read_glove_csv
from fpca.io.west_mat import read_west_cell
from tests.support.paths import MALFORMED_DIR as MALFORMED


def csv_error(name: str) -> InputError:
    with pytest.raises(InputError) as err:
        read_glove_csv(MALFORMED / name, frame_rate=60.0)
    assert name in str(err.value) and err.value.source == str(MALFORMED / name)
    return err.value


def mat_error(name: str, t_name: str | None = None, **options: object) -> InputError:
    with pytest.raises(InputError) as err:
        read_west_cell(MALFORMED / name, None if t_name is None else MALFORMED / t_name, **options)  # type: ignore[arg-type]
    assert (t_name or name) in str(err.value)
    return err.value


def test_empty_csv() -> None:
    assert "empty file" in str(csv_error("glove_empty.csv"))


def test_header_only_csv() -> None:
    err = csv_error("glove_header_only.csv")
    assert "header only" in str(err) and "no data rows" in str(err) and err.line == 1


def test_ragged_csv_names_the_line() -> None:
    err = csv_error("glove_ragged.csv")
    assert "ragged row" in str(err) and "line 3" in str(err) and "2 cells" in str(err) and err.line == 3


def test_non_numeric_cell_names_line_and_column() -> None:
    err = csv_error("glove_non_numeric.csv")
    assert "non-numeric cell 'abc'" in str(err) and "line 4" in str(err) and "column 2" in str(err)
    assert err.field == "thumb_mp"


def test_nan_value_names_line_and_column() -> None:
    err = csv_error("glove_nan_value.csv")
    assert (
        "NaN value" in str(err)
        and "line 3" in str(err)
        and "column 3" in str(err)
        and err.field == "index_mp"
    )


def test_time_that_does_not_increase() -> None:
    err = csv_error("glove_time_not_increasing.csv")
    assert "time does not strictly increase" in str(err) and err.line == 4 and err.field == "time"


def test_zero_range_sensor_in_calibration() -> None:
    path = MALFORMED / "glove_flat_calibration.csv"
    with pytest.raises(InputError) as err:
        read_glove_calibration(path)
    assert "zero range sensor 'index_mp'" in str(err.value) and path.name in str(err.value)


def test_missing_csv_is_data_not_found() -> None:
    with pytest.raises(DataNotFoundError, match="no_such_glove.csv"):
        read_glove_csv(MALFORMED / "no_such_glove.csv", frame_rate=60.0)


def test_not_a_mat_file() -> None:
    assert "not a MATLAB .mat file" in str(mat_error("west_not_a_mat.mat"))


def test_mat_file_given_a_csv() -> None:
    with pytest.raises(InputError, match="glove_ragged.csv.*not a MATLAB .mat file"):
        read_west_cell(MALFORMED / "glove_ragged.csv")


def test_mat_missing_the_variable() -> None:
    err = str(mat_error("west_missing_variable.mat"))
    assert "missing variable 'west_missing_variable'" in err and "'something_else'" in err


def test_mat_cell_of_the_wrong_shape() -> None:
    err = str(mat_error("west_wrong_shape.mat"))
    assert "wrong shape (3, 5)" in err and "7 subjects x 5 objects" in err


def test_mat_cell_entry_with_wrong_column_count() -> None:
    err = mat_error("west_wrong_columns.mat")
    assert (
        "cell(3,2) has shape (4, 10)" in str(err) and "23 column(s)" in str(err) and err.field == "cell(3,2)"
    )


def test_mat_times_and_data_length_mismatch() -> None:
    err = str(mat_error("west_raw_X.mat", "west_raw_t_short.mat", subject=1, obj=1))
    assert "5 times for 6 samples" in err and "length mismatch" in err and "cell(1,1)" in err


def test_mat_non_monotonic_times() -> None:
    err = str(mat_error("west_raw_X.mat", "west_raw_t_backwards.mat", subject=1, obj=1))
    assert "non-monotonic times" in err and "row 4" in err


def test_preprocessed_reader_given_raw_cells_asks_for_times() -> None:
    err = str(mat_error("west_raw_X.mat", subject=1, obj=1))
    assert "6 rows, not 4 equal repetitions" in err and "t_path" in err
