"""The README's service examples run as written against a live service: the curl block (health, listing, a
plan, an upload, a build followed by server-sent events, a download, metrics) and the Zenoh client example.
Only the base URL and the Zenoh endpoint are substituted with the ones the test started the service on."""

from __future__ import annotations

import json
import os
import re
import subprocess
import sys
from pathlib import Path

from fpca.kernel_set import KernelSet
from tests.support.paths import PROJECT_ROOT, README
from tests.support.service_process import ServiceProcess

MARKER = "<!-- tested: tests/docs/test_readme_service.py"



def readme_blocks(language: str) -> list[str]:
    text = README.read_text()
    blocks = re.findall(re.escape(MARKER) + r"[^\n]*\n```" + language + r"\n(.*?)```", text, flags=re.S)
    assert blocks, f"no tested {language} block in the README"
    return blocks


def test_readme_curl_examples_run_as_written(served_kernel_set: ServiceProcess, data_root: Path,
                                             tmp_path: Path) -> None:
    (script,) = readme_blocks("sh")
    script = script.replace("BASE=http://127.0.0.1:8000", f"BASE={served_kernel_set.base_url}")
    run = subprocess.run(["bash", "-euo", "pipefail", "-c", script], cwd=tmp_path, capture_output=True, text=True,
                         timeout=600, env={**os.environ, "FPCA_DATA": str(data_root)})
    assert run.returncode == 0, run.stdout[-3000:] + run.stderr[-3000:]
    out = run.stdout
    assert '"status":"ok"' in out and '"kernel_sets"' in out
    plan = json.loads((tmp_path / "plan.json").read_text())
    assert plan["max_residual"] < 1e-8 and len(plan["trajectory"]) == 90
    assert [r["constraint"] for r in plan["residuals"]][:1] == ["start"]
    events = [json.loads(line[6:]) for line in out.splitlines() if line.startswith("data: ")]
    assert events and events[-1]["state"] == "succeeded" and events[-1]["result"]["name"] == "mine"
    mine = KernelSet.from_bytes((tmp_path / "mine-1.npz").read_bytes())
    assert mine.digest == events[-1]["result"]["digest"] and set(mine.labels) == {"normal", "elderly"}
    assert re.search(r"fpca_plan_solve_seconds_count \d", out) or "fpca_plan_solve_seconds_count" in out


def test_readme_zenoh_example_runs_as_written(served_kernel_set: ServiceProcess) -> None:
    (code,) = readme_blocks("python")
    code = code.replace('connect="tcp/127.0.0.1:7447"', f'connect="{served_kernel_set.zenoh_endpoint}"')
    run = subprocess.run([sys.executable, "-c", code], cwd=PROJECT_ROOT, capture_output=True, text=True, timeout=120)
    assert run.returncode == 0, run.stderr[-3000:]
    version, frames, residual = run.stdout.split()
    assert version == "1" and frames == "90" and float(residual) < 1e-8
