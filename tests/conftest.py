"""Shared fixtures: the real data root (``FPCA_DATA`` or ``../shared/data``), never the network."""

from __future__ import annotations

from pathlib import Path

import pytest
from threadpoolctl import threadpool_limits

from fpca.datasets.location import data_root as data_root_of
from fpca.errors import DataNotFoundError

# One BLAS/OpenMP thread, as the CLI and service run: the matrices are small, and threads oversubscribe
# the 2 shared cores (measured: a recognition step 0.26 s alone, 18 s with threads under load).
_THREAD_LIMIT = threadpool_limits(1)

PROJECT_ROOT = Path(__file__).resolve().parents[1]


@pytest.fixture(scope="session")
def data_root() -> Path:
    """The real data: ``$FPCA_DATA``, ``../shared/data`` or the cache (never downloaded by tests)."""
    try:
        return data_root_of()
    except DataNotFoundError as exc:
        pytest.fail(f"the tests need the real data: {exc}", pytrace=False)


@pytest.fixture(scope="session")
def fda_dir(data_root: Path) -> Path:
    return data_root / "fda"


@pytest.fixture(scope="session")
def west_dir(data_root: Path) -> Path:
    return data_root / "west-cyberglove"


@pytest.fixture(scope="session")
def bandai_dir(data_root: Path) -> Path:
    return data_root / "bandai-namco-2"
