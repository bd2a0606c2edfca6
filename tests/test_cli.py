"""The command line, run in-process: outputs people and machines read, and errors without tracebacks."""

from __future__ import annotations

import json
from pathlib import Path

import numpy as np
import pytest

from fpca.kernel_set import KernelSet
from service.cli import main


def test_analyze_writes_kernels_and_reports_every_table(data_root: Path, tmp_path: Path,
                                                         capsys: pytest.CaptureFixture[str]) -> None:
    out = tmp_path / "kernels"
    code = main(["analyze", "bandai", "--data", str(data_root), "--styles", "elderly", "exhausted", "normal",
                 "--repetitions", "3", "--out", str(out)])
    text = capsys.readouterr().out
    assert code == 0
    for heading in ("Principal postures", "Functional PCA per principal posture", "Recovery RMS error",
                    "Outliers", "Recognition by nearest class centroid", "seen class", "unseen class",
                    "10-fold CV", "final-pose PCA", "k-means groups"):
        assert heading in text, heading
    ks = KernelSet.load(out)
    assert set(ks.labels) == {"elderly", "exhausted", "normal"}
    summary = json.loads((out / "analysis.json").read_text())
    assert summary["kernel_set_digest"] == ks.digest
    ratios = [r["variance_ratio"] for r in summary["principal_postures"]]
    assert sum(ratios) == pytest.approx(1.0) and ratios == sorted(ratios, reverse=True)


def test_analyze_json_is_machine_readable(data_root: Path, capsys: pytest.CaptureFixture[str]) -> None:
    code = main(["analyze", "bandai", "--data", str(data_root), "--styles", "elderly", "feminine",
                 "--no-recognition", "--dtw", "--json"])
    assert code == 0
    result = json.loads(capsys.readouterr().out)
    assert result["n_trials"] == 36 + 55 and result["classes"] == ["elderly", "feminine"]
    rec = result["recovery_rms_by_harmonics"]
    assert all(b < a for a, b in zip(rec, rec[1:], strict=False))


def test_fda_json_has_the_documented_fields(data_root: Path, capsys: pytest.CaptureFixture[str]) -> None:
    csv = data_root / "fda" / "pinch_N.csv"
    code = main(["fda", str(csv), "--domain", "0", "0.3", "--n-basis", "25", "--lam", "1e-6", "--components", "3",
                 "--grid", "31", "--json"])
    assert code == 0
    result = json.loads(capsys.readouterr().out)
    grid = np.array(result["grid"])
    assert grid[0] == 0.0 and grid[-1] == 0.3 and len(grid) == 31
    assert np.array(result["harmonics"]).shape == (3, 31)
    assert np.array(result["scores"]).shape == (20, 3) and len(result["mean"]) == 31
    assert 0.5 < result["explained_variance_ratio"][0] < 1.0
    assert result["eigenvalues"] == sorted(result["eigenvalues"], reverse=True)


@pytest.mark.parametrize("argv, message", [
    (["analyze", "/nonexistent/folder"], "/nonexistent/folder: no such file or folder"),
    (["analyze", "tests/malformed/truncated_frames.bvh"], "truncated_frames.bvh, line 46: truncated"),
    (["fda", "tests/malformed/glove_empty.csv", "--domain", "0", "1", "--n-basis", "5", "--components", "2"],
     "glove_empty.csv"),
    (["fda", "x.csv", "--domain", "0", "1", "--n-basis", "5", "--components", "2", "--lam", "1", "--gcv"],
     "either --lam or --gcv"),
])
def test_bad_input_is_one_error_line_and_exit_2(argv: list[str], message: str,
                                                capsys: pytest.CaptureFixture[str]) -> None:
    code = main(argv)
    err = capsys.readouterr().err
    assert code == 2
    assert err.startswith("error: ") and message in err and "Traceback" not in err
