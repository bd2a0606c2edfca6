"""The suite allows no skipped test: conftest.py turns every skip (a missing declared dependency found by
``importorskip``, a ``pytest.skip``) into a failure that says why, so CI cannot stay green with tests gone."""

from __future__ import annotations

import shutil
import subprocess
import sys
from pathlib import Path

from tests.support.paths import PROJECT_ROOT, TESTS_DIR


def _pytest(folder: Path) -> tuple[int, str]:
    done = subprocess.run([sys.executable, "-m", "pytest", "-q", "-rs", "-p", "no:cacheprovider", str(folder)],
                          capture_output=True, text=True, cwd=PROJECT_ROOT, timeout=300)
    return done.returncode, done.stdout


def test_a_missing_module_stops_the_run(tmp_path: Path) -> None:
    shutil.copy(TESTS_DIR / "conftest.py", tmp_path / "conftest.py")
    (tmp_path / "test_missing_module.py").write_text(
        'import pytest\npytest.importorskip("no_such_package_13")\n\ndef test_never():\n    pass\n')
    code, out = _pytest(tmp_path)
    assert code == 2 and "1 error" in out and "no_such_package_13" in out, out  # pytest's "interrupted"
    assert "does not allow" in out and "skipped" not in out.splitlines()[-1]


def test_a_skip_inside_a_test_fails_it(tmp_path: Path) -> None:
    shutil.copy(TESTS_DIR / "conftest.py", tmp_path / "conftest.py")
    (tmp_path / "test_skips.py").write_text(
        "import pytest\n\ndef test_skip():\n    pytest.skip('rerun CLI not installed')\n\n"
        "@pytest.mark.xfail(reason='known', strict=True)\ndef test_xfail():\n    assert False\n\n"
        "def test_passes():\n    pass\n")
    code, out = _pytest(tmp_path)
    assert code == 1 and "1 failed, 1 passed, 1 xfailed" in out, out
    assert "rerun CLI not installed" in out and "does not allow" in out
