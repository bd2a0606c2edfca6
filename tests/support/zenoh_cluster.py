"""Replicas on loopback for tests: a Zenoh router process and ``fpca serve`` replicas (one primary, mirrors)
that join it as Zenoh clients, each with its own store and HTTP port.

    with running_replicas(tmp_path, data_root, mirrors=2) as (router, (primary, *mirrors)):
        ...

Every replica has the deployment's replication key (mirrors refuse to start without one).
"""

from __future__ import annotations

import contextlib
import os
import signal
import socket
import subprocess
import sys
from collections.abc import Iterator
from dataclasses import dataclass
from pathlib import Path
from typing import Any

from tests.support.paths import PROJECT_ROOT
from tests.support.service_process import ServiceProcess, free_port, http_json, start_keyed_replica, wait_until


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


@contextlib.contextmanager
def running_replicas(root: Path, data_root: Path, *, mirrors: int) -> Iterator[tuple[Router, list[ServiceProcess]]]:
    """A router and ``fpca serve`` replicas joined to it: a primary whose store starts with ``default@1``, then
    ``mirrors`` mirrors naming it (folders ``a``, ``b``, ...). Everything is stopped at the end."""
    router = start_router(root)
    started: list[ServiceProcess] = []
    try:
        started.append(start_keyed_replica(root / "a", data_root, router.endpoint, role="primary", kernel_set=True))
        for i in range(mirrors):
            started.append(start_keyed_replica(root / chr(ord("b") + i), data_root, router.endpoint, role="mirror",
                                               primary=started[0]))
        yield router, started
    finally:
        for svc in reversed(started):
            svc.stop()
        router.stop()


def versions(svc: ServiceProcess, name: str = "default") -> list[dict[str, Any]]:
    """The versions ``svc`` lists of ``name`` (none while it does not answer)."""
    status, body = http_json(f"{svc.base_url}/v1/kernel-sets/{name}/versions")
    return body["versions"] if status == 200 else []
