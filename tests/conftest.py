"""Shared fixtures: the real data root (``FPCA_DATA`` or ``../shared/data``), never the network."""

from __future__ import annotations

import os
from pathlib import Path

import pytest
from threadpoolctl import threadpool_limits

# One BLAS/OpenMP thread, as the CLI and service run: the matrices are small, and threads oversubscribe
# the 2 shared cores (measured: a recognition step 0.26 s alone, 18 s with threads under load).
_THREAD_LIMIT = threadpool_limits(1)

PROJECT_ROOT = Path(__file__).resolve().parents[1]


def _data_root() -> Path:
    env = os.environ.get("FPCA_DATA")
    candidates = [Path(env)] if env else []
    candidates.append(PROJECT_ROOT.parent / "shared" / "data")
    for c in candidates:
        if (c / "README.md").exists() or c.is_dir():
            return c
    raise RuntimeError(
        f"real data not found (looked in {[str(c) for c in candidates]}); set FPCA_DATA to the data folder "
        "or run `fpca data fetch` to download it into the cache"
    )


@pytest.fixture(scope="session")
def data_root() -> Path:
    return _data_root()


@pytest.fixture(scope="session")
def fda_dir(data_root: Path) -> Path:
    return data_root / "fda"


@pytest.fixture(scope="session")
def west_dir(data_root: Path) -> Path:
    return data_root / "west-cyberglove"


@pytest.fixture(scope="session")
def bandai_dir(data_root: Path) -> Path:
    return data_root / "bandai-namco-2"
