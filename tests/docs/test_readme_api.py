"""The README's Python example runs as written, and the main docstrings' examples hold (doctests)."""

from __future__ import annotations

import doctest
import importlib
import re
from pathlib import Path

import pytest

from fpca.io.bvh import read_bvh
from tests.support.paths import README

DOCTEST_MODULES = ("fpca.arrays", "fpca.params", "fpca.motion_kernels", "fpca.planning", "fpca.planning.constraints")


def python_blocks(text: str, section: str = "## Python API") -> list[str]:
    """The python code blocks of one README section."""
    body = text.split(section, 1)[1].split("\n## ", 1)[0]
    return re.findall(r"```python\n(.*?)```", body, flags=re.S)


def test_readme_api_example_runs_as_written(tmp_path: Path, monkeypatch: pytest.MonkeyPatch,
                                            capsys: pytest.CaptureFixture[str]) -> None:
    blocks = python_blocks(README.read_text())
    assert blocks, "the README has no python example"
    monkeypatch.chdir(tmp_path)
    namespace: dict[str, object] = {}
    exec(compile(blocks[0], "README.md", "exec"), namespace)  # noqa: S102 - the README is ours
    out = capsys.readouterr().out
    assert re.match(r"(closed-form|active-set|piqp) \(90, 4\) max residual \d\.\de-\d\d", out), out
    plan = namespace["plan"]
    assert plan.max_residual < 1e-8  # type: ignore[attr-defined]
    written = read_bvh(tmp_path / "novel_raise.bvh")
    assert written.frames.shape[0] == 90


@pytest.mark.parametrize("module", DOCTEST_MODULES)
def test_docstring_examples(module: str) -> None:
    result = doctest.testmod(importlib.import_module(module), optionflags=doctest.ELLIPSIS)
    assert result.failed == 0
