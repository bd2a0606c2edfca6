"""The operator's line: the moment the ``default`` kernel set becomes plannable is logged once, whether it was
built now (its version event) or was already in the store at start."""

from __future__ import annotations

import logging

import pytest

from service.api.health import DefaultBuild


def test_the_default_version_event_is_logged_once_as_plannable(caplog: pytest.LogCaptureFixture) -> None:
    pending = DefaultBuild("default", job="j-1")
    with caplog.at_level(logging.INFO, logger="fpca.service"):
        pending.on_event("job", {"id": "j-1", "state": "running"})
        pending.on_event("version", {"name": "other", "version": 4, "digest": "ab" * 32})
        assert not pending.done and not caplog.records
        pending.on_event("version", {"name": "default", "version": 1, "digest": "3f0c9a52d1e8" + "0" * 52})
        pending.on_event("version", {"name": "default", "version": 2, "digest": "cd" * 32})
    assert pending.done
    (record,) = caplog.records
    assert record.getMessage() == "kernel set 'default' is plannable: version 1, digest 3f0c9a52d1e8"
