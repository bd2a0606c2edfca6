"""``fpca demo`` end to end on a small real data root (22 Bandai raises of 3 styles, linked from the data
folder into a temporary one), into a temporary folder: every output is written and reads back as documented.
About a minute on a loaded machine (the full demo reads all 371 raises)."""

from __future__ import annotations

import json
from pathlib import Path

import numpy as np
import pytest

from fpca.datasets.bandai import load_bandai
from fpca.io.arm import arm_dof
from fpca.io.bvh import read_bvh
from fpca.kernel_set import KernelSet
from service.cli import main
from service.schemas import PlanResultOut

STYLES = {"normal": 10, "elderly": 6, "feminine": 6}  # normal needs >= 7 trials for its 24 novel-motion constraints
MOTION = "raise-up-right-hand"


@pytest.fixture(scope="module")
def small_root(data_root: Path, tmp_path_factory: pytest.TempPathFactory) -> Path:
    root = tmp_path_factory.mktemp("data")
    folder = root / "bandai-namco-2" / MOTION
    folder.mkdir(parents=True)
    source = data_root / "bandai-namco-2" / MOTION
    for style, count in STYLES.items():
        for bvh in sorted(source.glob(f"*_{style}_*.bvh.gz"))[:count]:
            for f in (bvh, bvh.with_name(bvh.name.removesuffix(".bvh.gz") + ".json")):
                if f.exists():
                    (folder / f.name).symlink_to(f)
    return root


@pytest.fixture(scope="module")
def demo_out(small_root: Path, tmp_path_factory: pytest.TempPathFactory) -> Path:
    out = tmp_path_factory.mktemp("demo")
    assert main(["demo", "--data", str(small_root), "--out", str(out)]) == 0
    return out


def test_demo_writes_kernels_analysis_and_recording(demo_out: Path) -> None:
    out = demo_out
    ks = KernelSet.load(out)
    assert set(ks.labels) == set(STYLES)
    analysis = json.loads((out / "analysis.json").read_text())
    assert analysis["n_trials"] == sum(STYLES.values()) and sorted(analysis["classes"]) == sorted(STYLES)
    assert analysis["kernel_set_digest"] == ks.digest
    assert (out / "analysis.rrd").stat().st_size > 10_000


def test_demo_evaluates_30_percent_of_each_style(demo_out: Path) -> None:
    out = demo_out
    evaluation = json.loads((out / "evaluation.json").read_text())
    held_out = sum(round(0.3 * n) for n in STYLES.values())
    assert len(evaluation["trials"]) == held_out == 7
    assert {"quintic", "mean", "promp"} <= set(evaluation["methods"])
    assert len(list(out.glob("evaluation_*.rrd"))) == 1


def test_demo_novel_motion_meets_its_task_and_reads_back_as_bvh(demo_out: Path, small_root: Path) -> None:
    out = demo_out
    plan = json.loads((out / "novel_normal.json").read_text())
    trajectory = np.array(plan["trajectory"])
    PlanResultOut.model_validate(plan)  # the one plan document
    assert plan["max_residual"] <= 1e-8 and trajectory.shape == (len(plan["times"]), 4)
    recorded = np.concatenate([t.data for t in load_bandai(small_root, MOTION, styles=["normal"])])
    lo, hi = recorded.min(axis=0) - np.radians(5), recorded.max(axis=0) + np.radians(5)
    assert np.all(trajectory >= lo - 1e-9) and np.all(trajectory <= hi + 1e-9)  # the style's range +- 5 deg
    velocities = np.array(plan["velocities"])
    np.testing.assert_allclose(velocities[[0, -1]], 0.0, atol=1e-8)
    back = arm_dof(read_bvh(out / "novel_normal.bvh"))
    np.testing.assert_allclose(back, trajectory, atol=1e-6 * np.ptp(back))
    assert (out / "novel_normal.rrd").stat().st_size > 1000


def test_demo_exports_the_nao_task(demo_out: Path) -> None:
    out = demo_out
    nao = json.loads((out / "nao_table_6_1.json").read_text())
    assert nao["robot"] == "NAO" and nao["units"] == "rad" and len(nao["time"]) == 409  # thesis table 6.1
    rows = (out / "nao_table_6_1.csv").read_text().splitlines()
    assert rows[0] == "time," + ",".join(nao["joint_names"]) and len(rows) == 410
