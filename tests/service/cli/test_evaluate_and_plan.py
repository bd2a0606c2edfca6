"""The `fpca evaluate` and `fpca plan` commands on real raises: the documented JSON, plans written as JSON, CSV and
BVH, and errors naming the argument (the evaluation protocol itself: tests/fpca/planning/test_evaluation.py)."""

from __future__ import annotations

import json
from collections.abc import Iterable
from pathlib import Path

import numpy as np
import pytest

from fpca.datasets.bandai import load_bandai
from fpca.io.bvh import read_bvh
from service.cli import main
from service.cli.plan import plan_summary
from service.schemas import KernelSetRef, PlanResultOut


def test_evaluate_json_has_the_documented_layout(data_root: Path, tmp_path: Path,
                                                 capsys: pytest.CaptureFixture[str]) -> None:
    code = main(["evaluate", "--train", "bandai", "--data", str(data_root), "--styles", "elderly", "--holdout", "0.2",
                 "--json", "--out", str(tmp_path)])
    assert code == 0
    doc = json.loads(capsys.readouterr().out)
    trial = doc["trials"][0]
    assert {"name", "class", "n_frames", "sse", "hand_rmse_cm", "max_residual"} <= set(trial)
    assert {"optimal", "map", "quintic", "cubic", "linear", "mean", "promp"} <= set(trial["sse"])
    for method in ("optimal", "promp"):
        assert {"median_sse", "mean_sse", "median_hand_rmse_cm"} <= set(doc["summary"][method])
    side = next(tmp_path.glob("*_side_by_side.bvh"))
    assert len(read_bvh(side).skeleton.joints) == 5 * 22 + 1


def test_plan_command_writes_json_csv_and_bvh(data_root: Path, tmp_path: Path,
                                              capsys: pytest.CaptureFixture[str]) -> None:
    kernels = tmp_path / "kernels"
    assert main(["analyze", "bandai", "--data", str(data_root), "--styles", "normal", "--no-recognition",
                 "--n-harmonics", "20", "--out", str(kernels)]) == 0
    capsys.readouterr()
    trial = load_bandai(data_root, "raise-up-right-hand", styles=("normal",))[0]
    x = trial.data

    def pose(v: Iterable[float]) -> str:
        return ",".join(f"{a:.10f}" for a in v)

    base = ["plan", str(kernels), "--class", "normal", "--n-frames", str(trial.n_frames), "--frame-rate", "30",
            "--start", pose(x[0]), "--via", f"30:{pose(x[30])}", "--end", pose(x[-1]), "--zero-velocity",
            "--no-score-bounds"]
    assert main([*base, "--out", str(tmp_path / "plan.json")]) == 0
    doc = json.loads((tmp_path / "plan.json").read_text())
    assert doc["max_residual"] <= 1e-8 and len(doc["trajectory"]) == trial.n_frames
    result = PlanResultOut.model_validate(doc)  # the summary names a file's kernel set by name, a stored one @version
    assert f"for 'normal' on {result.kernel_set.name} at 30 Hz (" in plan_summary(result, None)
    stored = result.model_copy(update={"kernel_set": KernelSetRef(name="default", version=3,
                                                                  digest=result.kernel_set.digest)})
    assert "for 'normal' on default@3 at 30 Hz (" in plan_summary(stored, None)
    assert main([*base, "--out", str(tmp_path / "plan.csv")]) == 0
    rows = (tmp_path / "plan.csv").read_text().splitlines()
    assert rows[0].startswith("time,shoulder_x_right") and len(rows) == trial.n_frames + 1
    assert main([*base, "--out", str(tmp_path / "plan.bvh"), "--reference", trial.source]) == 0
    from fpca.io.arm import arm_dof

    back = arm_dof(read_bvh(tmp_path / "plan.bvh"))
    np.testing.assert_allclose(back, np.array(doc["trajectory"]), atol=1e-6 * np.ptp(back))


@pytest.mark.parametrize("extra, message", [
    (["--start", "0,0,0"], "--start: 3 values for 4 joints"),
    (["--via", "x:0,0,0,0"], "expected FRAME:v1,v2"),
    # worded for the flag: the kernel set's reason, without its own "field 'class'" (the flag says where)
    (["--class", "clumsy"], "error: --class: unknown motion class 'clumsy'; known: ['normal']\n"),
])
def test_plan_command_errors_name_the_argument(data_root: Path, tmp_path: Path, extra: list[str], message: str,
                                               capsys: pytest.CaptureFixture[str]) -> None:
    kernels = tmp_path / "k"
    main(["analyze", "bandai", "--data", str(data_root), "--styles", "normal", "--no-recognition",
          "--out", str(kernels)])
    capsys.readouterr()
    argv = ["plan", str(kernels), "--class", "normal", "--n-frames", "50", "--start", "0,0,0,0", "--end", "0,0,0,0"]
    code = main(argv + extra)
    err = capsys.readouterr().err
    assert code == 2 and message in err and "Traceback" not in err
