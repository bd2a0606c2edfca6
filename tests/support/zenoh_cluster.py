"""Replicas on loopback for tests: a Zenoh router process and ``fpca serve`` replicas (one primary, mirrors)
that join it as Zenoh clients, each with its own store and HTTP port.

    router = start_router(tmp_path)
    primary = start_replica(tmp_path / "a", data_root, router, role="primary", kernel_set=True)
    mirror = start_replica(tmp_path / "b", data_root, router, role="mirror", primary=primary)
"""

from __future__ import annotations

import contextlib
import os
import signal
import socket
import subprocess
import sys
from dataclasses import dataclass
from pathlib import Path

from tests.support.paths import PROJECT_ROOT
from tests.support.service_process import ServiceProcess, free_port, start, start_with_kernel_set, wait_until


@dataclass
class Router:
    endpoint: str
    process: subprocess.Popen[bytes]
    log_path: Path

    def stop(self) -> None:
        with contextlib.suppress(ProcessLookupError):
            os.killpg(self.process.pid, signal.SIGTERM)
        try:
            self.process.wait(10)
        except subprocess.TimeoutExpired:
            with contextlib.suppress(ProcessLookupError):
                os.killpg(self.process.pid, signal.SIGKILL)
            self.process.wait(10)


def _listening(port: int) -> bool:
    with socket.socket() as s:
        s.settimeout(0.5)
        return s.connect_ex(("127.0.0.1", port)) == 0


def start_router(folder: Path) -> Router:
    """``python -m service.zenoh.router`` on a free loopback port; returns once it accepts connections."""
    folder.mkdir(parents=True, exist_ok=True)
    port = free_port()
    endpoint = f"tcp/127.0.0.1:{port}"
    log_path = folder / "router.log"
    with open(log_path, "wb") as log:
        process = subprocess.Popen([sys.executable, "-m", "service.zenoh.router", endpoint], cwd=PROJECT_ROOT,
                                   stdin=subprocess.DEVNULL, stdout=log, stderr=subprocess.STDOUT,
                                   start_new_session=True)
    router = Router(endpoint, process, log_path)
    try:
        wait_until(lambda: _listening(port), 60, message=f"the zenoh router on {endpoint}", process=process)
    except AssertionError:
        router.stop()
        raise
    return router


def start_replica(home: Path, data_root: Path, router: Router, *, role: str, primary: ServiceProcess | None = None,
                  kernel_set: bool = False) -> ServiceProcess:
    """An ``fpca serve`` replica joined to ``router`` as a Zenoh client (no default build). ``kernel_set``: its
    store starts with ``default@1`` (see :func:`tests.support.service_process.start_with_kernel_set`)."""
    env = {"FPCA_ROLE": role, "FPCA_ZENOH_MODE": "client", "FPCA_ZENOH_CONNECT": router.endpoint,
           "FPCA_ZENOH_LISTEN": "", "FPCA_BUILD_DEFAULT": "false"}
    if primary is not None:
        env["FPCA_PRIMARY"] = primary.base_url
    if kernel_set:
        return start_with_kernel_set(home, data_root, env)
    return start(home, data_root, env)
