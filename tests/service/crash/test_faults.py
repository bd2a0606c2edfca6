"""``service.faults.crash_point``: inert unless ``FPCA_CRASH_AT`` names the point; then a SIGKILL of the process
at its first pass, or at its n-th with ``name#n`` (each case in a child process, importing only the module)."""

from __future__ import annotations

import os
import signal
import subprocess
import sys

import pytest

from tests.support.paths import PROJECT_ROOT

PASSES = ("from service.faults import crash_point\n"
          "for i in range(3):\n    crash_point('a.b')\n    print(i, flush=True)\n")


def run(spec: str | None) -> subprocess.CompletedProcess[str]:
    env = {k: v for k, v in os.environ.items() if k != "FPCA_CRASH_AT"}
    if spec is not None:
        env["FPCA_CRASH_AT"] = spec
    return subprocess.run([sys.executable, "-c", PASSES], cwd=PROJECT_ROOT, env=env, capture_output=True,
                          text=True, timeout=60)


@pytest.mark.parametrize(("spec", "code", "printed"), [
    (None, 0, ["0", "1", "2"]), ("", 0, ["0", "1", "2"]), ("a.c", 0, ["0", "1", "2"]), ("a", 0, ["0", "1", "2"]),
    ("a.b", -signal.SIGKILL, []), ("a.b#1", -signal.SIGKILL, []), ("a.b#2", -signal.SIGKILL, ["0"]),
    ("a.b#3", -signal.SIGKILL, ["0", "1"]), ("a.b#4", 0, ["0", "1", "2"])])
def test_a_crash_point_kills_the_process_only_where_and_when_it_is_named(spec: str | None, code: int,
                                                                         printed: list[str]) -> None:
    done = run(spec)
    assert (done.returncode, done.stdout.split()) == (code, printed), done.stderr
    if spec:
        assert "never set it in a deployment" in done.stderr  # a process with the hook set says so
