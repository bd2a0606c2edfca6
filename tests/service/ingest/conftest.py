"""The ingest tests' shared fixture: a hand-driven publisher (:class:`tests.support.ingest_rig.Rig`) on the module's
``served`` service, its dataset named after the test."""

from __future__ import annotations

from collections.abc import Iterator

import pytest

from tests.support.ingest_rig import Rig
from tests.support.service_process import ServiceProcess


@pytest.fixture
def rig(served: ServiceProcess, request: pytest.FixtureRequest) -> Iterator[Rig]:
    r = Rig(served.zenoh_endpoint, request.node.name.replace("test_", "")[:60].replace("_", "-"))
    try:
        yield r
    finally:
        r.close()
