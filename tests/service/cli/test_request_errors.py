"""``fpca plan`` with a bad request file or a bad flag: one line naming the file and field (or the flag),
exit 2, never a plan from a misread value, never "internal error".

The first two are bugs of the old request parser (``service/plan_io.request_from_dict`` up to commit d723d3b):
``"score_bounds": "false"`` was read as true (``bool("false")``) and planned, and ``"limit_stride": "x"`` ended
in "internal error: ValueError" (exit 1). Both tests fail on that commit's code and pass on the wire schema's.
"""

from __future__ import annotations

import json
from pathlib import Path

import pytest

from service.cli import main

GOOD = {"class": "normal", "n_frames": 50, "frame_rate": 30, "constraints": [
    {"kind": "position", "frame": 0, "values": [0.1, -0.6, -1.2, 0.4], "name": "start"},
    {"kind": "position", "frame": 49, "values": [0.1, -0.6, -1.2, 0.3], "name": "end"}]}


@pytest.fixture(scope="module")
def kernels(data_root: Path, tmp_path_factory: pytest.TempPathFactory) -> Path:
    out = tmp_path_factory.mktemp("kernels")
    assert main(["analyze", "bandai", "--data", str(data_root), "--styles", "normal", "--no-recognition",
                 "--n-harmonics", "10", "--out", str(out)]) == 0
    return out


def plan_request(kernels: Path, tmp_path: Path, doc: dict[str, object],
                 capsys: pytest.CaptureFixture[str]) -> tuple[int, str, Path]:
    capsys.readouterr()
    path = tmp_path / "request.json"
    path.write_text(json.dumps(doc))
    code = main(["plan", str(kernels), "--request", str(path)])
    return code, capsys.readouterr().err, path


def test_the_good_request_plans(kernels: Path, tmp_path: Path, capsys: pytest.CaptureFixture[str]) -> None:
    code, err, _ = plan_request(kernels, tmp_path, GOOD, capsys)
    assert code == 0 and err == ""


@pytest.mark.parametrize("value", ["false", "true"])
def test_score_bounds_as_a_string_is_refused_not_read_as_true(kernels: Path, tmp_path: Path, value: str,
                                                              capsys: pytest.CaptureFixture[str]) -> None:
    code, err, path = plan_request(kernels, tmp_path, {**GOOD, "score_bounds": value}, capsys)
    assert code == 2 and err.startswith(f"error: {path}: score_bounds: Input should be a valid boolean"), err
    assert err.count("\n") == 1


def test_a_non_numeric_limit_stride_is_an_input_error(kernels: Path, tmp_path: Path,
                                                      capsys: pytest.CaptureFixture[str]) -> None:
    code, err, path = plan_request(kernels, tmp_path, {**GOOD, "limit_stride": "x"}, capsys)
    assert code == 2 and err.startswith(f"error: {path}: limit_stride: Input should be a valid integer"), err
    assert "internal error" not in err and err.count("\n") == 1


def test_a_boolean_frame_is_refused(kernels: Path, tmp_path: Path, capsys: pytest.CaptureFixture[str]) -> None:
    constraints = [dict(GOOD["constraints"][0], frame=True), GOOD["constraints"][1]]  # type: ignore[index]
    code, err, path = plan_request(kernels, tmp_path, {**GOOD, "constraints": constraints}, capsys)
    assert code == 2 and err.startswith(f"error: {path}: constraints[0].frame: Input should be a valid integer"), err


@pytest.mark.parametrize("start", ["abc", "0.1,x,0,0", "0x1f,0,0,0", "1e999,0,0,0", "0.1;0.2;0;0", "--", "inf"])
def test_a_non_numeric_start_is_one_error_line(kernels: Path, start: str, capsys: pytest.CaptureFixture[str]) -> None:
    capsys.readouterr()
    code = main(["plan", str(kernels), "--n-frames", "50", f"--start={start}", "--end", "0,0,0,0"])
    err = capsys.readouterr().err
    assert code == 2 and err.startswith("error: --start: ") and err.count("\n") == 1, err


def test_a_via_of_two_dashes_is_one_error_line(kernels: Path, capsys: pytest.CaptureFixture[str]) -> None:
    capsys.readouterr()
    code = main(["plan", str(kernels), "--n-frames", "50", "--start", "0,0,0,0", "--end", "0,0,0,0", "--via=--"])
    err = capsys.readouterr().err
    assert code == 2 and err.startswith("error: --via: expected FRAME:v1,v2") and err.count("\n") == 1, err
