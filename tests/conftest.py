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


# No silent skips: every test dependency is declared (pyproject's dev extra), so a skip means one is missing
# (`importorskip`, a missing CLI) and the run must say so by failing, not shrink quietly (CI would stay green).
_NO_SKIP = "skipped, which this suite does not allow (a declared test dependency is missing?): "


def _skip_reason(longrepr: object) -> str:
    return str(longrepr[2]) if isinstance(longrepr, tuple) and len(longrepr) == 3 else str(longrepr)


@pytest.hookimpl(hookwrapper=True)
def pytest_runtest_makereport(item: pytest.Item, call: pytest.CallInfo[None]):  # type: ignore[no-untyped-def]
    report = (yield).get_result()
    if report.skipped and not hasattr(report, "wasxfail"):
        report.outcome = "failed"
        report.longrepr = _NO_SKIP + _skip_reason(report.longrepr)


@pytest.hookimpl(hookwrapper=True)
def pytest_make_collect_report(collector: pytest.Collector):  # type: ignore[no-untyped-def]
    report = (yield).get_result()
    if report.skipped:
        report.outcome = "failed"
        report.longrepr = _NO_SKIP + _skip_reason(report.longrepr)
