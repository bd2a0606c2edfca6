"""Crash consistency by mechanism: run a write path in a child process that SIGKILLs itself at one named step
(``FPCA_CRASH_AT``, ``service.faults``), then restart over its store as the service starts
(``build_service``: the start-up store check, ``tmp/`` emptied, trials left receiving ended, jobs reconciled)
and look at what it serves; ``fpca store check`` must then be clean.

Kernel sets are learned once per session from real Bandai raises (a few trials of two styles, two distinct
sets so that two versions have two blobs)."""

from __future__ import annotations

import os
import signal
import subprocess
import sys
from collections.abc import Iterator
from contextlib import contextmanager
from pathlib import Path

import pytest

from fpca.datasets.bandai import list_bandai
from fpca.io.arm import read_arm_trial
from fpca.kernel_build import build_kernel_set
from fpca.motion import MotionSet
from service.core.service import Service, build_service
from service.settings import Settings
from service.store import check_store
from tests.support.paths import PROJECT_ROOT


@pytest.fixture(scope="session")
def kernel_files(tmp_path_factory: pytest.TempPathFactory, data_root: Path) -> tuple[Path, Path]:
    """Two serialised kernel sets of real raises (normal and elderly, 4 trials each, two disjoint choices)."""
    folder = tmp_path_factory.mktemp("kernels")
    files = {style: [f for f in list_bandai(data_root, styles=[style])][:8] for style in ("normal", "elderly")}
    out = []
    for i, part in enumerate((slice(0, 4), slice(4, 8))):
        trials = [read_arm_trial(str(f.path), label=f.style) for fs in files.values() for f in fs[part]]
        path = folder / f"kernels-{i}.npz"
        path.write_bytes(build_kernel_set(MotionSet(trials)).to_bytes())
        out.append(path)
    return out[0], out[1]


def write(path: str, home: Path, *args: str | Path | int,
          crash_at: str | None = None) -> subprocess.CompletedProcess[str]:
    """Run write path ``path`` (``tests/service/crash/writers.py``) on the store at ``home`` in a child process.
    With ``crash_at``, the child must die by its own SIGKILL at that point (else the point was never reached:
    the test fails); without, it must finish."""
    env = {k: v for k, v in os.environ.items() if k != "FPCA_CRASH_AT"}
    if crash_at is not None:
        env["FPCA_CRASH_AT"] = crash_at
    done = subprocess.run([sys.executable, "-m", "tests.service.crash.writers", path, str(home), *map(str, args)],
                          cwd=PROJECT_ROOT, env=env, capture_output=True, text=True, timeout=300)
    want = -signal.SIGKILL if crash_at is not None else 0
    assert done.returncode == want, (f"{path} with FPCA_CRASH_AT={crash_at}: exit {done.returncode}, expected {want}"
                                     f"\n{done.stdout[-2000:]}\n{done.stderr[-3000:]}")
    return done


@contextmanager
def restarted(home: Path) -> Iterator[Service]:
    """The service's start over ``home`` (no build workers, no live stream): its start-up check must find
    nothing wrong, and ``fpca store check`` (run after it) neither."""
    service = build_service(Settings(home=home), jobs_enabled=False, live_enabled=False)
    try:
        assert service.status.store_problems == [], service.status.store_problems
        assert check_store(home) == []
        yield service
    finally:
        service.close()


def blob_files(home: Path) -> list[Path]:
    """Every file under ``blobs/`` (what a reader could find by name)."""
    return sorted(p for p in (home / "blobs").rglob("*") if p.is_file())
