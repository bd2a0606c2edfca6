"""``tools/mutation/targets.toml`` covers every module of ``service/``, ``clients/`` and ``fpca/registration/``,
and every test file it names exists (``make mutation`` is not CI: this keeps its configuration honest)."""

from __future__ import annotations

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
