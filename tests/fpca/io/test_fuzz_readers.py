"""Property-based fuzzing (hypothesis, seeded) of the glove CSV, calibration, CSV table, text/JSON and MAT readers.

Seeds are real: the first samples of the West & Hogan raw CyberGlove recording (subject 1, object 1: irregular
clock, 23 sensors) written as a glove CSV, and the West ``.mat`` files themselves. Mutations: truncation, byte
flips, inserted and deleted bytes, repeated and dropped lines, cells replaced by huge, tiny, NaN, infinite,
empty or non-numeric values, rows with too many or too few cells (channel counts that lie), clocks with absurd
spans or spacings, deeply nested JSON; and MAT files written from generated cell arrays of every shape.

The property: every input ends in :class:`~fpca.errors.InputError` (the documented error, naming the file) or a
valid trial (finite values, at least ``MIN_FRAMES`` frames, at most :data:`fpca.io.glove_csv.MAX_FRAMES`);
no other exception. Inputs are bounded (CSV seeds of ~80 rows, MAT files the size of the real ones), so time
and memory are too; the limits the readers enforce are stated in docs/RELIABILITY.md.
"""

from __future__ import annotations

import contextlib
import io
import json
from pathlib import Path
from typing import Any

import numpy as np
import pytest
import scipy.io
from hypothesis import HealthCheck, given, settings
from hypothesis import strategies as st

from fpca.errors import InputError
from fpca.io.calibration import GloveCalibration
from fpca.io.csv_table import read_csv_table
from fpca.io.glove_csv import MAX_FRAMES, read_glove_calibration, read_glove_csv
from fpca.io.text_file import read_json
from fpca.io.west_mat import load_mat_variable, read_west_cell
from fpca.motion import MIN_FRAMES
from tests.support.mutations import byte_mutations

EXAMPLES = 300
FUZZ = settings(max_examples=EXAMPLES, deadline=None, derandomize=True, database=None,
                suppress_health_check=[HealthCheck.too_slow, HealthCheck.function_scoped_fixture,
                                       HealthCheck.data_too_large])
EXTREMES = ["nan", "NaN", "inf", "-inf", "Infinity", "1e308", "-1e308", "1e400", "1e-308", "5e-324", "-0", "0",
            "", " ", "abc", "0x10", "1_000", "1,5", "--1", "1e", "\x00", "9" * 400, "1.7976931348623157e308"]


@pytest.fixture(scope="module")
def west_dir(data_root: Path) -> Path:
    return data_root / "west-cyberglove"


@pytest.fixture(scope="module")
def glove_seed(west_dir: Path) -> str:
    """80 raw CyberGlove samples (time in s, 23 sensors) of subject 1, object 1, as a glove CSV."""
    x = np.asarray(load_mat_variable(west_dir / "X_R2G_SUBJECTbyOBJECT_raw.mat")[0, 0], dtype=float)[:80]
    t = np.asarray(load_mat_variable(west_dir / "t_R2G_SUBJECTbyOBJECT_raw.mat")[0, 0], dtype=float)[:80, 0]
    out = io.StringIO()
    out.write(",".join(["time"] + [f"sensor{j}" for j in range(x.shape[1])]) + "\n")
    for ti, row in zip(t, x, strict=True):
        out.write(",".join([f"{ti:.3f}"] + [f"{v:g}" for v in row]) + "\n")
    return out.getvalue()


def check_trial(trial: Any) -> None:
    assert trial.data.ndim == 2 and MIN_FRAMES <= trial.data.shape[0] <= MAX_FRAMES
    assert trial.data.shape[1] == len(trial.dof_names) >= 1
    assert np.isfinite(trial.data).all() and np.isfinite(trial.frame_rate) and trial.frame_rate > 0


def read_or_refuse(read: Any, path: Path) -> Any:
    """The reader's result, or None when it refused with InputError (which must name the file)."""
    try:
        return read(path)
    except InputError as exc:
        assert exc.source is None or path.name in str(exc.source), exc
        return None


# ------------------------------------------------------------------------------------------ mutations


@st.composite
def csv_mutations(draw: st.DrawFn, seed: str) -> str:
    """``seed`` after 1-5 line or cell edits: extreme cells, lying cell counts, repeated/dropped/reordered lines,
    absurd clocks, other delimiters."""
    lines = seed.splitlines()
    for _ in range(draw(st.integers(1, 5))):
        op = draw(st.sampled_from(["cell", "cell", "add_cells", "drop_cells", "repeat", "drop", "swap", "clock",
                                   "delimiter", "header"]))
        k = draw(st.integers(0, len(lines) - 1)) if lines else 0
        if not lines:
            break
        cells = lines[k].split(",")
        if op == "cell":
            cells[draw(st.integers(0, len(cells) - 1))] = draw(st.sampled_from(EXTREMES) | st.text(max_size=8))
            lines[k] = ",".join(cells)
        elif op == "add_cells":
            lines[k] = ",".join(cells + ["1"] * draw(st.integers(1, 5)))
        elif op == "drop_cells":
            lines[k] = ",".join(cells[:draw(st.integers(0, len(cells) - 1))])
        elif op == "repeat":
            lines[k:k] = [lines[k]] * draw(st.integers(1, 5))
        elif op == "drop":
            del lines[k:k + draw(st.integers(1, 10))]
        elif op == "swap" and len(lines) > 2:
            j = draw(st.integers(1, len(lines) - 1))
            lines[k], lines[j] = lines[j], lines[k]
        elif op == "clock" and len(lines) > 2:  # a time column with a lying span or spacing
            scale = draw(st.sampled_from([1e-300, 1e-12, 1e-6, 1e6, 1e12, 1e300]))
            for m in range(1, len(lines)):
                row = lines[m].split(",")
                with contextlib.suppress(ValueError):  # a cell already made non-numeric stays so
                    row[0] = repr(float(row[0]) * (scale if m == len(lines) - 1 or draw(st.booleans()) else 1.0))
                lines[m] = ",".join(row)
        elif op == "delimiter":
            lines = [line.replace(",", draw(st.sampled_from([";", "\t", " ", "|"]))) for line in lines]
        elif op == "header":
            lines[0] = ",".join(draw(st.lists(st.sampled_from(["time", "t", "s", "", "time", "Time [s]"]),
                                              min_size=1, max_size=30)))
    return "\n".join(lines) + draw(st.sampled_from(["\n", "", "\r\n"]))


# ------------------------------------------------------------------------------------------ glove CSV


@given(data=st.data())
@FUZZ
def test_glove_csv_mutations_read_or_refuse(glove_seed: str, tmp_path: Path, data: st.DataObject) -> None:
    text = data.draw(csv_mutations(glove_seed))
    path = tmp_path / "glove.csv"
    path.write_text(text, encoding="utf-8")
    trial = read_or_refuse(read_glove_csv, path)
    if trial is not None:
        check_trial(trial)


@given(data=st.data())
@FUZZ
def test_glove_csv_byte_mutations_read_or_refuse(glove_seed: str, tmp_path: Path, data: st.DataObject) -> None:
    path = tmp_path / "glove.csv"
    path.write_bytes(data.draw(byte_mutations(glove_seed.encode())))
    trial = read_or_refuse(read_glove_csv, path)
    if trial is not None:
        check_trial(trial)


def test_the_glove_seed_itself_reads(glove_seed: str, tmp_path: Path) -> None:
    path = tmp_path / "glove.csv"
    path.write_text(glove_seed)
    trial = read_glove_csv(path)
    check_trial(trial)
    assert trial.n_dof == 23 and trial.meta["resampled"] is True  # the raw clock is irregular


@given(times=st.lists(st.floats(-1e308, 1e308, allow_nan=False), min_size=4, max_size=40, unique=True),
       rate=st.none() | st.floats(1e-300, 1e300))
@FUZZ
def test_glove_csv_clocks_of_any_span_and_spacing(times: list[float], rate: float | None, tmp_path: Path) -> None:
    path = tmp_path / "clock.csv"
    path.write_text("time,a,b\n" + "".join(f"{t!r},{i},{-i}\n" for i, t in enumerate(sorted(times))))
    trial = read_or_refuse(lambda p: read_glove_csv(p, frame_rate=rate), path)
    if trial is not None:
        check_trial(trial)


# ------------------------------------------------------------------------------------------ calibration


@given(mins=st.lists(st.floats(allow_nan=True, allow_infinity=True), min_size=0, max_size=6),
       maxs=st.lists(st.floats(allow_nan=True, allow_infinity=True), min_size=0, max_size=6))
@FUZZ
def test_calibration_ranges_are_valid_or_refused(mins: list[float], maxs: list[float]) -> None:
    try:
        cal = GloveCalibration.from_minmax(mins, maxs)
    except InputError:
        return
    assert cal.n_sensors == len(mins) == len(maxs) >= 1
    assert np.isfinite(cal.mins).all() and np.isfinite(cal.maxs).all() and (cal.maxs > cal.mins).all()


@given(data=st.data())
@FUZZ
def test_calibration_recordings_read_or_refuse(glove_seed: str, tmp_path: Path, data: st.DataObject) -> None:
    path = tmp_path / "calibration.csv"
    path.write_text(data.draw(csv_mutations(glove_seed)))
    cal = read_or_refuse(read_glove_calibration, path)
    if cal is not None:
        assert np.isfinite(cal.mins).all() and (cal.maxs > cal.mins).all()


# ------------------------------------------------------------------------------------------ CSV tables, JSON


@given(text=st.text(alphabet=st.sampled_from(list("0123456789.,;\t -+eEnaif#\n\r\"x")), max_size=400))
@FUZZ
def test_csv_tables_of_any_text_parse_or_refuse(text: str, tmp_path: Path) -> None:
    path = tmp_path / "table.csv"
    path.write_text(text)
    table = read_or_refuse(read_csv_table, path)
    if table is not None:
        assert table.values.ndim == 2 and table.values.shape == (len(table.lines), len(table.names))
        assert np.isfinite(table.values).all()


@given(blob=st.binary(max_size=300) | st.integers(1, 200_000).map(lambda n: b"[" * n + b"]" * n)
       | st.integers(1, 200_000).map(lambda n: b'{"a":' * n + b"1" + b"}" * n))
@FUZZ
def test_json_files_of_any_bytes_parse_or_refuse(blob: bytes, tmp_path: Path) -> None:
    path = tmp_path / "request.json"
    path.write_bytes(blob)
    read_or_refuse(read_json, path)


# ------------------------------------------------------------------------------------------ MAT


@given(data=st.data())
@settings(FUZZ, max_examples=150)
def test_west_mat_byte_mutations_read_or_refuse(west_dir: Path, tmp_path: Path, data: st.DataObject) -> None:
    seed = (west_dir / "X_R2G_SUBJECTbyOBJECT.mat").read_bytes()
    path = tmp_path / "X_R2G_SUBJECTbyOBJECT.mat"
    path.write_bytes(data.draw(byte_mutations(seed)))
    trials = read_or_refuse(read_west_cell, path)
    for trial in trials or []:
        check_trial(trial)


CELL_VALUES = st.sampled_from([0.0, 1.0, -1.0, np.nan, np.inf, -np.inf, 1e308, 5e-324])


@st.composite
def cell_arrays(draw: st.DrawFn) -> np.ndarray:
    """A subject x object cell array of numeric matrices: shapes right or lying, values ordinary or extreme."""
    shape = draw(st.sampled_from([(7, 5), (7, 5), (5, 7), (1, 1), (7, 4), (0, 0)]))
    cell = np.empty(shape, dtype=object)
    rows = draw(st.sampled_from([800, 800, 4, 799, 0, 1]))
    cols = draw(st.sampled_from([23, 23, 22, 1, 0]))
    for index in np.ndindex(shape):
        block = np.full((rows, cols), draw(CELL_VALUES) if draw(st.booleans()) else 0.5)
        if draw(st.integers(0, 20)) == 0:
            block = draw(st.sampled_from([np.array("text"), np.zeros((2, 2, 2)), np.array([[1 + 2j]])]))
        cell[index] = block
    return cell


@given(cell=cell_arrays(), compress=st.booleans())
@settings(FUZZ, max_examples=150)
def test_west_mat_cell_arrays_of_any_shape_read_or_refuse(cell: np.ndarray, compress: bool, tmp_path: Path) -> None:
    path = tmp_path / "X_R2G_SUBJECTbyOBJECT.mat"
    scipy.io.savemat(path, {"X_R2G_SUBJECTbyOBJECT": cell}, do_compression=compress)
    trials = read_or_refuse(read_west_cell, path)
    for trial in trials or []:
        check_trial(trial)


@given(data=st.data())
@settings(FUZZ, max_examples=60)
def test_west_raw_pairs_with_mutated_times_read_or_refuse(west_dir: Path, tmp_path: Path,
                                                          data: st.DataObject) -> None:
    t_seed = (west_dir / "t_R2G_SUBJECTbyOBJECT_raw.mat").read_bytes()
    t_path = tmp_path / "t_R2G_SUBJECTbyOBJECT_raw.mat"
    t_path.write_bytes(data.draw(byte_mutations(t_seed)))
    subject, obj = data.draw(st.integers(1, 7)), data.draw(st.integers(1, 5))
    trials = read_or_refuse(lambda p: read_west_cell(west_dir / "X_R2G_SUBJECTbyOBJECT_raw.mat", p,
                                                     subject=subject, obj=obj), t_path)
    for trial in trials or []:
        check_trial(trial)


def test_json_nesting_limit_is_an_input_error(tmp_path: Path) -> None:
    path = tmp_path / "deep.json"
    path.write_text("[" * 100_000 + "]" * 100_000)
    with pytest.raises(InputError, match="nested"):
        read_json(path)
    assert json.loads("[" * 50 + "]" * 50)  # ordinary nesting is fine
