"""The README's and the documentation site's service examples run as written against a live service: the first
plan (README and docs/first-plan.md), the HTTP tour with curl (health, listing, a plan, an upload, a build followed
by server-sent events, a download, metrics), the Rerun example (a recorded plan downloaded and verified) and the
Zenoh client example. Only the base URL and the Zenoh endpoint are substituted with the ones the test started the
service on. Each block runs in a temporary folder and writes into its ``out/`` (tests/docs/blocks.py)."""

from __future__ import annotations

import json
import os
import re
import subprocess
import sys
from pathlib import Path

import pytest

from fpca.kernel_set import KernelSet
from tests.docs.blocks import block_ids, known_kinds, marked_blocks
from tests.support.paths import PROJECT_ROOT
from tests.support.service_process import ServiceProcess

FIRST_PLAN = marked_blocks("first-plan", "sh")
RERUN = marked_blocks("rerun", "sh")
ZENOH = marked_blocks("zenoh", "python")
# run here and in test_readme_api.py; "ros2" in tests/ros2/test_docs.py
TESTED_KINDS = {"first-plan", "cli-plan", "http-tour", "rerun", "replay", "zenoh", "python-api", "ros2"}
FPCA = ".venv/bin/fpca"  # how a block runs the CLI in a clone; here: this interpreter's ``-m service.cli``


def run_sh(script: str, svc: ServiceProcess, cwd: Path, data_root: Path) -> subprocess.CompletedProcess[str]:
    """A shell block as written, with the service's base URL; the venv's ``bin`` (``rerun``) on the PATH."""
    script = script.replace("http://127.0.0.1:8000", svc.base_url).replace(FPCA, f"{sys.executable} -m service.cli")
    path = f"{Path(sys.executable).parent}{os.pathsep}{os.environ.get('PATH', '')}"
    env = {**os.environ, "FPCA_DATA": str(data_root), "PATH": path, "FPCA_ZENOH_CONNECT": svc.zenoh_endpoint,
           "PYTHONPATH": str(PROJECT_ROOT)}
    run = subprocess.run(["bash", "-euo", "pipefail", "-c", script], cwd=cwd, capture_output=True, text=True,
                         timeout=600, env=env)
    assert run.returncode == 0, run.stdout[-3000:] + run.stderr[-3000:]
    return run


def test_every_tested_marker_has_a_test() -> None:
    assert known_kinds() == TESTED_KINDS


@pytest.mark.parametrize("page, script", FIRST_PLAN, ids=block_ids(FIRST_PLAN))
def test_the_first_plan_runs_as_written(served_kernel_set: ServiceProcess, data_root: Path, tmp_path: Path,
                                        page: str, script: str) -> None:
    run = run_sh(script, served_kernel_set, tmp_path, data_root)
    method, frames, residual = run.stdout.split()
    assert method == "closed-form" and frames == "90" and float(residual) < 1e-8
    assert json.loads((tmp_path / "out" / "plan.json").read_text())["kernel_set"]["name"] == "default"


def test_the_cli_plan_runs_as_written(served_kernel_set: ServiceProcess, data_root: Path, tmp_path: Path) -> None:
    ((page, script),) = marked_blocks("cli-plan", "sh")
    lines = run_sh(script, served_kernel_set, tmp_path, data_root).stdout.splitlines()
    assert lines[0].startswith("planned 90 frames for 'normal' on default@1 at 30 Hz (map objective")
    assert [line.split(":")[0].strip() for line in lines[1:3]] == ["start", "end"] and len(lines) == 4


def test_the_replay_example_runs_as_written(served_kernel_set: ServiceProcess, data_root: Path,
                                            tmp_path: Path) -> None:
    ((page, script),) = marked_blocks("replay", "sh")
    out = run_sh(script, served_kernel_set, tmp_path, data_root).stdout.splitlines()
    ended = [line for line in out if line.startswith("lab-2026-12-15/")]
    assert len(ended) == 3 and all(": complete, " in line and "class normal" in line for line in ended), out
    dataset = json.loads(out[-1])
    assert dataset["name"] == "lab-2026-12-15" and dataset["n_complete"] == 3


def test_the_http_tour_runs_as_written(served_kernel_set: ServiceProcess, data_root: Path, tmp_path: Path) -> None:
    ((page, script),) = marked_blocks("http-tour", "sh")
    assert page == "docs/http.md"
    out = run_sh(script, served_kernel_set, tmp_path, data_root).stdout
    assert '"status":"ok"' in out and '"kernel_sets"' in out
    plan = json.loads((tmp_path / "out" / "plan.json").read_text())
    assert plan["max_residual"] < 1e-8 and len(plan["trajectory"]) == 90
    assert [r["constraint"] for r in plan["residuals"]][:1] == ["start"]
    events = [json.loads(line[6:]) for line in out.splitlines() if line.startswith("data: ")]
    assert events and events[-1]["state"] == "succeeded" and events[-1]["result"]["name"] == "mine"
    mine = KernelSet.from_bytes((tmp_path / "out" / "mine-1.npz").read_bytes())
    assert mine.digest == events[-1]["result"]["digest"] and set(mine.labels) == {"normal", "elderly"}
    assert re.search(r"fpca_plan_solve_seconds_count \d", out)
    assert sorted(p.name for p in tmp_path.iterdir()) == ["out"]  # nothing written beside out/


@pytest.mark.parametrize("page, script", RERUN, ids=block_ids(RERUN))
def test_the_rerun_example_runs_as_written(served_kernel_set: ServiceProcess, data_root: Path, tmp_path: Path,
                                           page: str, script: str) -> None:
    run_sh(script, served_kernel_set, tmp_path, data_root)
    assert (tmp_path / "out" / "recording-url").read_text().startswith("/v1/recordings/")
    recording = tmp_path / "out" / "plan.rrd"
    assert recording.stat().st_size > 1000 and recording.read_bytes()[:4] == b"RRF2"


@pytest.mark.parametrize("page, code", ZENOH, ids=block_ids(ZENOH))
def test_the_zenoh_example_runs_as_written(served_kernel_set: ServiceProcess, page: str, code: str) -> None:
    code = code.replace('connect="tcp/127.0.0.1:7447"', f'connect="{served_kernel_set.zenoh_endpoint}"')
    run = subprocess.run([sys.executable, "-c", code], cwd=PROJECT_ROOT, capture_output=True, text=True, timeout=120)
    assert run.returncode == 0, run.stderr[-3000:]
    version, frames, residual = run.stdout.split()
    assert version == "1" and frames == "90" and float(residual) < 1e-8
