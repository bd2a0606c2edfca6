"""Shared fixtures: the real data root (``FPCA_DATA`` or ``../shared/data``, never the network) and live services
(``served_default``, ``served_kernel_set``: one ``fpca serve`` per test module that asks for one)."""

from __future__ import annotations

import sys
from collections.abc import Generator, Iterator
from pathlib import Path
from typing import TYPE_CHECKING

import pytest
from threadpoolctl import threadpool_limits

from fpca.datasets.location import data_root as data_root_of
from fpca.errors import DataNotFoundError
from tests.support.service_process import ServiceProcess, start, start_with_kernel_set, wait_for_version

if TYPE_CHECKING:
    import pluggy  # pytest's plugin manager: the hook wrappers' result type

# One BLAS/OpenMP thread, as the CLI and service run: the matrices are small, and threads oversubscribe
# the 2 shared cores (measured: a recognition step 0.26 s alone, 18 s with threads under load).
_THREAD_LIMIT = threadpool_limits(1)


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


@pytest.fixture(scope="module")
def served_default(tmp_path_factory: pytest.TempPathFactory, data_root: Path) -> Iterator[ServiceProcess]:
    """``fpca serve`` on loopback with a fresh store, once its ``default`` kernel set is plannable (the build
    from the 371 Bandai raises goes on: its report and recording attach later). Killed at teardown."""
    svc = start(tmp_path_factory.mktemp("fpca-home"), data_root)
    try:
        wait_for_version(svc, "default")
        yield svc
    except BaseException:
        print(svc.log()[-4000:], file=sys.stderr)
        raise
    finally:
        svc.stop()


@pytest.fixture(scope="module")
def served_kernel_set(tmp_path_factory: pytest.TempPathFactory, data_root: Path) -> Iterator[ServiceProcess]:
    """A live service over a store pre-filled with ``default@1`` (see ``start_with_kernel_set``)."""
    svc = start_with_kernel_set(tmp_path_factory.mktemp("fpca-home"), data_root)
    try:
        yield svc
    finally:
        svc.stop()


# No silent skips: every test dependency is declared (pyproject's dev extra), so a skip means one is missing
# (`importorskip`, a missing CLI) and the run must say so by failing, not shrink quietly (CI would stay green).
_NO_SKIP = "skipped, which this suite does not allow (a declared test dependency is missing?): "


def _skip_reason(longrepr: object) -> str:
    return str(longrepr[2]) if isinstance(longrepr, tuple) and len(longrepr) == 3 else str(longrepr)


@pytest.hookimpl(hookwrapper=True)
def pytest_runtest_makereport(
        item: pytest.Item, call: pytest.CallInfo[None]) -> Generator[None, pluggy.Result[pytest.TestReport], None]:
    report = (yield).get_result()
    if report.skipped and not hasattr(report, "wasxfail"):
        report.outcome = "failed"
        report.longrepr = _NO_SKIP + _skip_reason(report.longrepr)


@pytest.hookimpl(hookwrapper=True)
def pytest_make_collect_report(
        collector: pytest.Collector) -> Generator[None, pluggy.Result[pytest.CollectReport], None]:
    report = (yield).get_result()
    if report.skipped:
        report.outcome = "failed"
        report.longrepr = _NO_SKIP + _skip_reason(report.longrepr)
