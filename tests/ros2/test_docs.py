"""docs/ros2.md's tested blocks run as written against the ROS 2 rig (router + service): the PlanMotion client and
the JointState recording from Python, and the bags shell block. Only the router endpoint and the base URL are
substituted, and ``fpca`` runs this tree's CLI. The same test runs the README's "From ROS 2" blocks once the
README has them (DOCUMENTS)."""

from __future__ import annotations

import json
import os
import re
import subprocess
import sys
from pathlib import Path

import numpy as np
import pytest

from fpca.kernel_set import KernelSet
from tests.ros2.conftest import Graph
from tests.support.paths import PROJECT_ROOT, README
from tests.support.service_process import http_json, wait_until

DOC = PROJECT_ROOT / "docs" / "ros2.md"
MARKER = "<!-- tested: ros2 "


def blocks_of(path: Path, language: str) -> list[str]:
    """The code blocks of ``language`` that follow a tested marker in ``path``."""
    found = re.findall(re.escape(MARKER) + r"[^\n]*\n```" + language + r"\n(.*?)```", path.read_text(), flags=re.S)
    assert found, f"no tested {language} block in {path.name}"
    return found


def _python(graph: Graph, code: str) -> str:
    code = code.replace('ROUTER = "tcp/127.0.0.1:7447"', f'ROUTER = "{graph.router.endpoint}"')
    run = subprocess.run([sys.executable, "-c", code], cwd=PROJECT_ROOT, capture_output=True, text=True,
                         timeout=300, env={**os.environ, "PYTHONPATH": str(PROJECT_ROOT)})
    assert run.returncode == 0, run.stderr[-3000:]
    return run.stdout


def test_the_python_blocks_run_as_written(graph: Graph) -> None:
    plan_block, record_block = blocks_of(DOC, "python")
    success, status, points, *names = _python(graph, plan_block).split()
    assert (success, status, points) == ("True", "solved", "60")
    assert "'elbow']" in names[-1]
    assert _python(graph, record_block).split() == ["receiving"]
    base = graph.service.base_url

    def stored() -> dict[str, object] | None:
        code, body = http_json(f"{base}/v1/datasets/robot/trials/wave-1")
        return body if code == 200 and body.get("state") == "complete" else None

    trial = wait_until(stored, 60, message="the recorded trial, complete")
    frames = np.asarray(trial["frames"])
    assert frames.shape == (60, 4) and frames[:, 3].tolist() == [1.0 + i / 100 for i in range(60)]


def test_the_bags_block_runs_as_written(graph: Graph, tmp_path: Path, data_root: Path) -> None:
    (script,) = blocks_of(DOC, "sh")
    script = script.replace("BASE=http://127.0.0.1:8000", f"BASE={graph.service.base_url}")
    script = f'fpca() {{ PYTHONPATH="{PROJECT_ROOT}" "{sys.executable}" -m service.cli "$@"; }}\n' + script
    run = subprocess.run(["bash", "-euo", "pipefail", "-c", script], cwd=tmp_path, capture_output=True, text=True,
                         timeout=900, env={**os.environ, "FPCA_DATA": str(data_root)})
    assert run.returncode == 0, run.stdout[-3000:] + run.stderr[-3000:]
    assert len(list((tmp_path / "bags").glob("*/*.mcap"))) == 12
    analysed = KernelSet.load(tmp_path / "bags-analysis")
    assert set(analysed.labels) == {"normal", "elderly"}
    assert (tmp_path / "plan.mcap").stat().st_size > 1000
    json.loads((tmp_path / "bags-analysis" / "analysis.json").read_text())


def test_the_readme_from_ros2_block_runs_as_written(graph: Graph) -> None:
    (block,) = blocks_of(README, "python")
    assert block == blocks_of(DOC, "python")[0]  # the README shows the page's first example
    assert _python(graph, block).split()[:3] == ["True", "solved", "60"]


@pytest.mark.parametrize("language", ["python", "sh"])
def test_the_document_marks_its_tested_blocks(language: str) -> None:
    assert blocks_of(DOC, language)
