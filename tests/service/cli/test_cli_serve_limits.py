"""``fpca serve``'s flags for what one client may cost (issue 19): they reach the settings, and a bad value is one
line naming the setting (exit 2), before anything starts."""

from __future__ import annotations

import subprocess
import sys

import pytest

from service.cli import serve as serve_cli
from service.settings import Settings
from tests.support.paths import PROJECT_ROOT


def test_the_flags_reach_the_settings(monkeypatch: pytest.MonkeyPatch) -> None:
    seen: dict[str, Settings] = {}
    monkeypatch.setattr("service.serve.serve", lambda settings: seen.setdefault("settings", settings) and 0)
    opts = serve_cli.ServeOptions(cache_bytes=64 * 1024 * 1024, plan_deadline_s=0.5, max_plan_cost=10**8)
    serve_cli.run(opts)
    settings = seen["settings"]
    assert (settings.cache_bytes, settings.plan_deadline_s, settings.max_plan_cost) == (64 * 1024 * 1024, 0.5, 10**8)


@pytest.mark.parametrize(("flag", "value", "field"), [("--plan-deadline", "-1", "plan_deadline_s"),
                                                       ("--cache-bytes", "10", "cache_bytes"),
                                                       ("--max-plan-cost", "0", "max_plan_cost")])
def test_a_bad_value_is_one_line_naming_the_setting(flag: str, value: str, field: str) -> None:
    run = subprocess.run([sys.executable, "-m", "service.cli", "serve", flag, value, "--port", "0"],
                         capture_output=True, text=True, timeout=120, cwd=PROJECT_ROOT)
    assert run.returncode == 2, run.stderr
    lines = run.stderr.strip().splitlines()
    assert len(lines) == 1 and (field in lines[0] or flag in lines[0]) and "Traceback" not in run.stderr, run.stderr
