"""docs/RELIABILITY.md is parsed: every promise (a row of a table with a "Checked by" column) names at least one
test, and every test the document names anywhere exists: the file, and the function or class in it (found by
parsing the file with ``ast``, not by importing it). ``::name`` alone refers to the file named last before it."""

from __future__ import annotations

import ast
import re
from functools import cache
from pathlib import Path
from typing import Any

from tests.support.paths import PROJECT_ROOT

DOC = PROJECT_ROOT / "docs" / "RELIABILITY.md"
# `tests/x/test_y.py`, `tests/x/test_y.py::test_z[param]`, `::test_z`, `::TestMachine`
REFERENCE = re.compile(r"`(?P<file>tests/[\w./-]+\.py)?(?:::(?P<name>\w+)(?:\[[^\]`]*\])?)?`")


def cells(row: str) -> list[str]:
    """The cells of a Markdown table row, splitting on ``|`` outside backticks."""
    out, current, in_code = [], "", False
    for ch in row.strip().strip("|"):
        if ch == "`":
            in_code = not in_code
        if ch == "|" and not in_code:
            out.append(current.strip())
            current = ""
        else:
            current += ch
    out.append(current.strip())
    return out


def promises(text: str) -> list[tuple[int, str]]:
    """(line number, the "Checked by" cell) of every body row of every table with a "Checked by" column."""
    found: list[tuple[int, str]] = []
    lines = text.splitlines()
    i = 0
    while i < len(lines):
        if not lines[i].startswith("|"):
            i += 1
            continue
        header = [c.lower() for c in cells(lines[i])]
        column = next((k for k, c in enumerate(header) if c.startswith("checked by")), None)
        i += 2  # the header and the |---| line
        while i < len(lines) and lines[i].startswith("|"):
            if column is not None:
                row = cells(lines[i])
                found.append((i + 1, row[column] if column < len(row) else ""))
            i += 1
    return found


@cache
def defined_names(path: Path) -> frozenset[str]:
    """Test functions, classes and ``TestX = ...`` assignments at the top of a test file (and methods, as
    ``Class::method`` is not used here, by their own name)."""
    tree = ast.parse(path.read_text(), filename=str(path))
    names: set[str] = set()
    for node in ast.walk(tree):
        if isinstance(node, (ast.FunctionDef, ast.AsyncFunctionDef, ast.ClassDef)):
            names.add(node.name)
        elif isinstance(node, ast.Assign):
            names.update(t.id for t in node.targets if isinstance(t, ast.Name))
    return frozenset(names)


def references(text: str) -> list[tuple[int, str, str | None]]:
    """(line, file, name or None) of every test reference, in document order, ``::name`` resolved."""
    out: list[tuple[int, str, str | None]] = []
    last_file: str | None = None
    for number, line in enumerate(text.splitlines(), 1):
        for m in REFERENCE.finditer(line):
            file, name = m.group("file"), m.group("name")
            if file is None and name is None:
                continue
            if file is None:
                assert last_file is not None, f"line {number}: `::{name}` before any test file is named"
                file = last_file
            last_file = file
            out.append((number, file, name))
    return out


def test_every_promise_names_a_test_that_exists() -> None:
    text = DOC.read_text()
    rows = promises(text)
    assert len(rows) > 50  # the parser sees the document's tables
    unchecked = [(line, cell) for line, cell in rows if not any(
        m.group("file") or m.group("name") for m in REFERENCE.finditer(cell))]
    assert unchecked == [], f"promises naming no test (line, cell): {unchecked}"
    missing = []
    for line, file, name in references(text):
        path = PROJECT_ROOT / file
        if not path.is_file():
            missing.append(f"line {line}: {file} does not exist")
        elif name is not None and name not in defined_names(path):
            missing.append(f"line {line}: {file} has no {name}")
    assert missing == [], "\n".join(missing)


def test_the_parser_finds_a_promise_without_a_test_and_a_test_that_does_not_exist() -> None:
    doc = ("| Promise | Checked by |\n|---|---|\n| kept | `tests/docs/test_reliability_promises.py` |\n"
           "| none | - |\n\n| Other | Column |\n|---|---|\n| not a promise | - |\n"
           "see `::test_every_promise_names_a_test_that_exists` and `::test_nothing_like_this`\n")
    assert [cell for _, cell in promises(doc)] == ["`tests/docs/test_reliability_promises.py`", "-"]
    resolved = [(file, name) for _, file, name in references(doc)]
    assert resolved == [("tests/docs/test_reliability_promises.py", None),
                        ("tests/docs/test_reliability_promises.py", "test_every_promise_names_a_test_that_exists"),
                        ("tests/docs/test_reliability_promises.py", "test_nothing_like_this")]
    names = defined_names(PROJECT_ROOT / "tests/docs/test_reliability_promises.py")
    assert "test_every_promise_names_a_test_that_exists" in names and "test_nothing_like_this" not in names


# `FPCA_MAX_UPLOAD_FILES` 2000, `FPCA_MAX_BODY_BYTES` 4 MiB, `FPCA_PLAN_DEADLINE_S` 2 s, `FPCA_MAX_PLAN_COST` 2e9
DEFAULT = re.compile(r"`FPCA_(?P<name>[A-Z_]+)` (?P<number>\d[\d,]*(?:\.\d+)?(?:e\d+)?)(?: (?P<unit>KiB|MiB|GiB|s)\b)?")
UNITS = {None: 1, "s": 1, "KiB": 1 << 10, "MiB": 1 << 20, "GiB": 1 << 30}


def test_every_default_the_document_states_is_the_settings_default(monkeypatch: Any) -> None:
    """The limits' defaults written in docs/RELIABILITY.md (`FPCA_NAME` value unit) are those of
    :class:`service.settings.Settings` without any ``FPCA_*`` variable set."""
    import os

    from service.settings import Settings

    for name in [n for n in os.environ if n.startswith("FPCA_")]:
        monkeypatch.delenv(name)
    defaults = Settings()
    stated = {m["name"].lower(): float(m["number"].replace(",", "")) * UNITS[m["unit"]]
              for m in DEFAULT.finditer(DOC.read_text())}
    assert len(stated) >= 10, stated  # every limit of the tables
    for name, value in stated.items():
        assert getattr(defaults, name) == value, f"FPCA_{name.upper()}: the document says {value}"
