"""The Python example of the README and of docs/python.md runs as written, and the main docstrings' examples hold
(doctests)."""

from __future__ import annotations

import doctest
import importlib
import re
from pathlib import Path

import pytest

from fpca.io.bvh import read_bvh
from tests.docs.blocks import block_ids, marked_blocks

DOCTEST_MODULES = ("fpca.arrays", "fpca.params", "fpca.motion_kernels", "fpca.planning", "fpca.planning.constraints")


PYTHON_API = marked_blocks("python-api", "python")


@pytest.mark.parametrize("page, code", PYTHON_API, ids=block_ids(PYTHON_API))
def test_the_python_api_example_runs_as_written(tmp_path: Path, monkeypatch: pytest.MonkeyPatch,
                                                capsys: pytest.CaptureFixture[str], page: str, code: str) -> None:
    monkeypatch.chdir(tmp_path)
    namespace: dict[str, object] = {}
    exec(compile(code, page, "exec"), namespace)  # noqa: S102 - the README and docs are ours
    out = capsys.readouterr().out
    assert re.match(r"(closed-form|active-set|piqp) \(90, 4\) max residual \d\.\de-\d\d", out), out
    plan = namespace["plan"]
    assert plan.max_residual < 1e-8  # type: ignore[attr-defined]
    written = read_bvh(tmp_path / "out" / "novel_raise.bvh")
    assert written.frames.shape[0] == 90
    assert sorted(p.name for p in tmp_path.iterdir()) == ["out"]  # nothing written beside out/


@pytest.mark.parametrize("module", DOCTEST_MODULES)
def test_docstring_examples(module: str) -> None:
    result = doctest.testmod(importlib.import_module(module), optionflags=doctest.ELLIPSIS)
    assert result.failed == 0
