"""``tools/mutation/targets.toml`` covers every module of ``service/``, ``clients/`` and ``fpca/registration/``,
and every test file it names exists (``make mutation`` is not CI: this keeps its configuration honest)."""

from __future__ import annotations

import sys
import tomllib
from pathlib import Path

from tests.support.paths import PROJECT_ROOT

TARGETS = PROJECT_ROOT / "tools" / "mutation" / "targets.toml"


def test_every_service_client_and_registration_module_is_a_mutation_target_with_existing_tests() -> None:
    config = tomllib.loads(TARGETS.read_text())
    listed = {f: tests for module in config["modules"].values() for f, tests in module.items()}
    wanted = {str(p.relative_to(PROJECT_ROOT)) for d in ("service", "clients", "fpca/registration")
              for p in (PROJECT_ROOT / d).rglob("*.py") if p.name not in ("__init__.py", "__main__.py")}
    assert sorted(wanted - set(listed)) == []
    assert "fpca/planning/warp_planner.py" in listed
    missing = sorted({t for tests in listed.values() for t in tests if not (PROJECT_ROOT / t).is_file()})
    assert missing == []
    assert set(config["settings"]["samples"]) <= set(config["modules"])
    assert all(Path(f).suffix == ".py" and (PROJECT_ROOT / f).is_file() for f in listed)


def test_a_killed_mutant_is_found_again_after_its_line_moved_only_where_that_is_unambiguous() -> None:
    import importlib.util

    spec = importlib.util.spec_from_file_location("mutation_run", PROJECT_ROOT / "tools" / "mutation" / "run.py")
    assert spec is not None and spec.loader is not None
    run = importlib.util.module_from_spec(spec)
    sys.modules["mutation_run"] = run  # (its dataclasses look their module up)
    try:
        spec.loader.exec_module(run)
    finally:
        del sys.modules["mutation_run"]

    def mutant(line: int, occurrence: int, old: str) -> object:
        return run.Mutant(file="f.py", line=line, definition="", operator="core/NumberReplacer",
                          occurrence=occurrence, outcome="killed", diff=f"--- a\n+++ b\n-{old}\n+{old}!", seconds=1.0)

    assert run.removed_line("--- a/f.py\n+++ b/f.py\n@@ -3 +3 @@\n-    x = 1\n+    x = 2\n") == "x = 1"
    previous = [mutant(10, 0, "    x = 1"), mutant(20, 1, "    y = 2 + 3"), mutant(20, 2, "    y = 2 + 3")]
    moved = run.moved_mutants(previous)
    assert set(moved) == {("f.py", "core/NumberReplacer", "x = 1")}  # two mutants of one line: not matched
