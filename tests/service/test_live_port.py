"""A taken live Rerun port is never advertised: the stream moves to a free port, which the start banner shows (and
the log names both); the banner's recordings line says it is a URL to download, not a file."""

from __future__ import annotations

import logging
import socket
from pathlib import Path

import pytest

from service.live import open_live
from service.serve import banner
from service.settings import Settings


def test_a_taken_live_port_is_replaced_by_a_free_one_and_the_banner_shows_it(
        tmp_path: Path, caplog: pytest.LogCaptureFixture) -> None:
    with socket.socket() as squatter:
        squatter.bind(("127.0.0.1", 0))
        squatter.listen()
        taken = squatter.getsockname()[1]
        settings = Settings(home=tmp_path, rerun_live=f"127.0.0.1:{taken}")
        with caplog.at_level(logging.WARNING, logger="fpca.service"):
            live = open_live(settings.rerun_live)
        assert live is not None
        try:
            assert live.port != taken and live.host == "127.0.0.1"
            assert f"port {taken} is taken; the live stream is on 127.0.0.1:{live.port} instead" in caplog.text
            text = banner(settings, live)
            live_line = next(x for x in text.splitlines() if "live Rerun" in x)
            assert f"rerun+http://127.0.0.1:{live.port}/proxy" in live_line and str(taken) not in text
        finally:
            live.close()


def test_the_banner_says_what_is_off_and_that_recordings_are_urls(tmp_path: Path) -> None:
    text = banner(Settings(home=tmp_path, rerun_live="none"), None)
    assert "live Rerun   off (FPCA_RERUN_LIVE=none)" in text
    recordings = next(x for x in text.splitlines() if "recordings" in x)
    assert "a URL per build: http://127.0.0.1:8000/v1/kernel-sets/default/versions/latest/analysis.rrd" in recordings
    assert "curl -o analysis.rrd" in recordings
    unbound = banner(Settings(home=tmp_path, rerun_live="127.0.0.1:9877"), None)
    assert "off: no port could be bound for 127.0.0.1:9877" in unbound and "rerun+http" not in unbound
