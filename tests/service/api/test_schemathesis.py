"""Schemathesis against the running service: every check, seeded, at least 2000 generated cases in all phases
(examples, coverage, fuzzing, and stateful sequences that follow the OpenAPI links upload -> build -> job and
build -> plan), no failure.

The store is filled before the service starts (a kernel set of two real Bandai styles, built in this process)
so generated plans and classifications reach the planner; every third upload carries real recordings
(tests/support/schemathesis_hooks.py) so stateful sequences build and plan; the configuration
(tests/support/schemathesis.toml) says which documented answers count as accepting schema-valid data, and why.
"""

from __future__ import annotations

import os
import re
import subprocess
import sys
from pathlib import Path

from tests.support.paths import PROJECT_ROOT, TESTS_DIR
from tests.support.service_process import start_with_kernel_set

TOKEN = "schemathesis-token"
MIN_CASES = 2000
CONFIG = TESTS_DIR / "support" / "schemathesis.toml"


def test_schemathesis_finds_no_failure(tmp_path: Path, data_root: Path) -> None:
    svc = start_with_kernel_set(tmp_path / "home", data_root, {"FPCA_TOKEN": TOKEN})
    try:
        run = subprocess.run(
            [sys.executable, "-m", "schemathesis.cli", "--config-file", str(CONFIG), "--no-color", "run",
             f"{svc.base_url}/openapi.json", "--checks", "all",
             # every check, without the default 10 s response-time limit (no test depends on the machine's speed:
             # a loaded machine took 14 s for an upload; a stuck request still fails by the 60 s request timeout),
             # and without use_after_free, off in the config for the reason given there (`--checks all` re-enables it)
             "--max-response-time", "600", "--exclude-checks", "use_after_free", "--max-examples", "150", "--seed", "1",
             "--workers", "1", "-H", f"Authorization: Bearer {TOKEN}", "--request-timeout", "60"],
            capture_output=True, text=True, timeout=2400, cwd=PROJECT_ROOT,
            env={**os.environ, "SCHEMATHESIS_HOOKS": "tests.support.schemathesis_hooks",
                 "PYTHONPATH": str(PROJECT_ROOT)})
    finally:
        svc.stop()
    out = run.stdout + run.stderr
    print("\n" + "\n".join(line for line in out.splitlines()
                            if re.search(r"passed|failed|Scenarios|API Links|generated|\(in [0-9.]+s\)", line)))
    assert run.returncode == 0, out[-6000:]
    counted = re.search(r"(\d+) generated, (\d+) passed", out)
    assert counted is not None, out[-3000:]
    generated, passed = map(int, counted.groups())
    assert generated >= MIN_CASES and passed == generated, counted.group(0)
    assert "Internal Server Error" not in svc.log()
