"""Zenoh listening off loopback needs ``FPCA_TOKEN``, as HTTP does (``service.settings.Settings``): the plans, the
classifications and the ingest keys would otherwise be open to the network. A client (which only connects) and
``none`` need no token; ``fpca serve`` stops with one line naming the token, not a traceback."""

from __future__ import annotations

import os
import subprocess
import sys
from pathlib import Path

import pytest
from pydantic import ValidationError

from service.settings import Settings
from tests.support.paths import PROJECT_ROOT

OFF_LOOPBACK = ["tcp/0.0.0.0:7447", "tcp/[::]:7447", "udp/0.0.0.0:7447", "tcp/192.168.1.20:7447",
                "tcp/robot-net.example:7447", "tcp/127.0.0.1:7447,tcp/0.0.0.0:7448"]
ON_LOOPBACK = ["tcp/127.0.0.1:7447", "tcp/[::1]:7447", "tcp/localhost:7447", "none", ""]


@pytest.fixture
def clean_env(monkeypatch: pytest.MonkeyPatch) -> None:
    for key in list(os.environ):
        if key.startswith("FPCA_") and key != "FPCA_DATA":
            monkeypatch.delenv(key)


@pytest.mark.parametrize("endpoint", OFF_LOOPBACK)
def test_listening_off_loopback_without_a_token_is_refused_naming_it(clean_env: None, endpoint: str) -> None:
    with pytest.raises(ValidationError, match="FPCA_TOKEN") as refused:
        Settings(zenoh_listen=endpoint)
    assert "not loopback" in str(refused.value)
    with pytest.raises(ValidationError, match="FPCA_TOKEN"):
        Settings(zenoh_listen=endpoint, token="")  # an empty token is no token
    assert Settings(zenoh_listen=endpoint, token="s3cret").zenoh_listen == endpoint


@pytest.mark.parametrize("endpoint", ON_LOOPBACK)
def test_listening_on_loopback_or_not_at_all_needs_no_token(clean_env: None, endpoint: str) -> None:
    assert Settings(zenoh_listen=endpoint).token is None


def test_a_client_connecting_off_loopback_needs_no_token(clean_env: None) -> None:
    settings = Settings(zenoh_mode="client", zenoh_listen="", zenoh_connect="tcp/192.168.1.20:7447")
    assert settings.endpoints("connect") == ["tcp/192.168.1.20:7447"] and settings.endpoints("listen") == []


def test_fpca_serve_listening_off_loopback_without_a_token_exits_with_one_line(tmp_path: Path) -> None:
    env = {k: v for k, v in os.environ.items() if not k.startswith("FPCA_")}
    env.update({"FPCA_HOME": str(tmp_path / "home"), "FPCA_RERUN_LIVE": "none"})
    done = subprocess.run([sys.executable, "-m", "service.cli", "serve", "--zenoh-listen", "tcp/0.0.0.0:7447"],
                          cwd=PROJECT_ROOT, capture_output=True, text=True, timeout=120, env=env)
    assert done.returncode != 0, done.stderr
    lines = done.stderr.strip().splitlines()
    assert len(lines) == 1 and lines[0].startswith("error: ") and "FPCA_TOKEN" in lines[0], done.stderr
    assert "tcp/0.0.0.0:7447" in lines[0] and "Traceback" not in done.stderr
    assert not (tmp_path / "home").exists()  # refused before anything was opened
