"""A real ``fpca serve`` process on loopback, for the tests and the benchmarks: free ports, its own store, its
own process group.

    from tests.support.service_process import start

    svc = start(tmp_path / "home", data_root)          # returns when /v1/ready answers 200
    try:
        ...  # svc.base_url, svc.zenoh_endpoint, svc.live_url, svc.process, svc.log()
    finally:
        svc.stop()                                      # SIGTERM, then SIGKILL of the whole group

``start_live`` returns as soon as it answers ``/v1/health`` (before it is ready); ``start_with_kernel_set`` starts
it over a store that already holds ``default@1``; ``store_check`` runs the
store's integrity check on a home in another process. The module-scoped fixtures ``served_default`` and
``served_kernel_set`` (``tests/conftest.py``) wrap these. No pytest here: ``bench/`` starts its services with it.
"""

from __future__ import annotations

import contextlib
import json
import os
import signal
import socket
import subprocess
import sys
import time
import urllib.error
import urllib.request
from collections.abc import Callable, Mapping
from dataclasses import dataclass, field
from pathlib import Path
from typing import TYPE_CHECKING, Any, TypeVar

from tests.support.paths import PROJECT_ROOT

if TYPE_CHECKING:
    from fpca.kernel_set import KernelSet

T = TypeVar("T")
# Settings a developer's shell may carry that would change what the child does (the tests set their own).
_CLEARED_ENV = ("FPCA_TOKEN", "FPCA_HOST", "FPCA_PORT", "FPCA_ZENOH_MODE", "FPCA_ZENOH_LISTEN", "FPCA_ZENOH_CONNECT",
                "FPCA_ROLE", "FPCA_NODE_ID", "FPCA_BUILD_DEFAULT", "FPCA_DEFAULT_KERNEL_SET", "FPCA_DEFAULT_DATASET")


def free_port() -> int:
    """A TCP port free on 127.0.0.1 right now (the kernel's choice)."""
    with socket.socket(socket.AF_INET, socket.SOCK_STREAM) as s:
        s.bind(("127.0.0.1", 0))
        return int(s.getsockname()[1])


def wait_until(predicate: Callable[[], T | None], timeout: float, interval: float = 0.1, message: str = "",
               process: subprocess.Popen[bytes] | None = None) -> T:
    """The first truthy value of ``predicate()`` within ``timeout`` s (never None; exceptions count as not yet); else
    AssertionError with ``message`` and the last exception. Stops early when ``process`` has exited."""
    deadline = time.monotonic() + timeout
    last: BaseException | None = None
    while True:
        try:
            value = predicate()
            if value:
                return value
        except Exception as exc:  # noqa: BLE001 - "not yet"
            last = exc
        if process is not None and process.poll() is not None:
            raise AssertionError(f"{message or 'waiting'}: the process exited with {process.returncode}")
        if time.monotonic() >= deadline:
            detail = f" (last error: {type(last).__name__}: {last})" if last is not None else ""
            raise AssertionError(f"{message or 'condition not met'} within {timeout} s{detail}")
        time.sleep(interval)


def http_json(url: str, timeout: float = 5.0) -> tuple[int, Any]:
    """(status, parsed body) of a GET, with the stdlib (no client under test involved)."""
    try:
        with urllib.request.urlopen(url, timeout=timeout) as response:  # noqa: S310 - loopback URLs only
            return response.status, json.loads(response.read() or b"null")
    except urllib.error.HTTPError as exc:
        body = exc.read()
        try:
            return exc.code, json.loads(body)
        except ValueError:
            return exc.code, body.decode("utf-8", "replace")


@dataclass
class ServiceProcess:
    """A running ``fpca serve``: where it answers and how to stop it."""

    base_url: str
    zenoh_endpoint: str
    live_url: str  # the live Rerun stream (rerun+http://127.0.0.1:PORT/proxy)
    process: subprocess.Popen[bytes]
    home: Path
    log_path: Path
    env: dict[str, str] = field(repr=False, default_factory=dict)
    started_at: float = 0.0  # time.perf_counter() when the process was started (before it was ready)

    @property
    def port(self) -> int:
        return int(self.base_url.rsplit(":", 1)[1])

    def log(self) -> str:
        """What the service wrote to stdout and stderr so far."""
        return self.log_path.read_text(errors="replace") if self.log_path.exists() else ""

    def log_tail(self, lines: int = 30) -> str:
        """The last ``lines`` lines of :meth:`log`."""
        return "\n".join(self.log().splitlines()[-lines:])

    def alive(self) -> bool:
        return self.process.poll() is None

    def _signal_group(self, sig: int) -> None:
        with contextlib.suppress(ProcessLookupError, PermissionError):
            os.killpg(self.process.pid, sig)

    def stop(self, timeout: float = 20.0) -> int:
        """SIGTERM to the server (uvicorn's graceful shutdown closes the Zenoh session and stops the build
        worker), then SIGKILL of the whole group, whatever is left of it. Returns the exit status."""
        if self.alive():
            with contextlib.suppress(ProcessLookupError):
                self.process.send_signal(signal.SIGTERM)
            with contextlib.suppress(subprocess.TimeoutExpired):
                self.process.wait(timeout)
        self.kill()
        return self.process.returncode

    def kill(self) -> None:
        """SIGKILL to the process group (the build worker included), and reap."""
        self._signal_group(signal.SIGKILL)
        with contextlib.suppress(subprocess.TimeoutExpired):
            self.process.wait(10)

    def __enter__(self) -> ServiceProcess:
        return self

    def __exit__(self, *_exc: object) -> None:
        self.stop()


def start(home: Path | str, data_root: Path | str | None, extra_env: Mapping[str, str] | None = None, *,
          ready_timeout: float = 120.0, attempts: int = 3,
          preexec: Callable[[], None] | None = None) -> ServiceProcess:
    """Start ``fpca serve`` bound to 127.0.0.1 on free ports (HTTP and Zenoh) with store ``home`` and data
    root ``data_root``; returns once ``/v1/ready`` answers 200. ``extra_env`` adds or overrides ``FPCA_*``
    settings (``FPCA_TOKEN``, ``FPCA_BUILD_DEFAULT=false``, ...). Retries on other ports when one was taken
    between choosing it and binding it. ``preexec`` runs in the child before ``fpca serve`` (e.g. a file-size
    limit: a full disk)."""
    return _start(home, data_root, extra_env, "/v1/ready", ready_timeout=ready_timeout, attempts=attempts,
                  preexec=preexec)


def start_live(home: Path | str, data_root: Path | str | None, extra_env: Mapping[str, str] | None = None, *,
               timeout: float = 120.0) -> ServiceProcess:
    """As :func:`start`, but returns once ``/v1/health`` answers 200 (the process serves; it may not be ready:
    its ``default`` kernel set may still be building)."""
    return _start(home, data_root, extra_env, "/v1/health", ready_timeout=timeout)


def _start(home: Path | str, data_root: Path | str | None, extra_env: Mapping[str, str] | None, answers: str, *,
           ready_timeout: float = 120.0, attempts: int = 3,
           preexec: Callable[[], None] | None = None) -> ServiceProcess:
    home = Path(home)
    home.mkdir(parents=True, exist_ok=True)
    failure = ""
    for attempt in range(attempts):
        http_port, zenoh_port, live_port = free_port(), free_port(), free_port()
        while len({http_port, zenoh_port, live_port}) < 3:
            zenoh_port, live_port = free_port(), free_port()
        endpoint = f"tcp/127.0.0.1:{zenoh_port}"
        env = {k: v for k, v in os.environ.items() if k not in _CLEARED_ENV}
        env.update({"FPCA_HOME": str(home), "FPCA_HOST": "127.0.0.1", "FPCA_PORT": str(http_port),
                    "FPCA_ZENOH_LISTEN": endpoint, "FPCA_RERUN_LIVE": f"127.0.0.1:{live_port}",
                    "PYTHONUNBUFFERED": "1"})
        if data_root is not None:
            env["FPCA_DATA"] = str(data_root)
        env.update(extra_env or {})
        log_path = home / f"serve-{attempt}.log"
        with open(log_path, "wb") as log:
            started_at = time.perf_counter()
            process = subprocess.Popen([sys.executable, "-m", "service.cli", "serve"], cwd=PROJECT_ROOT, env=env,
                                       stdin=subprocess.DEVNULL, stdout=log, stderr=subprocess.STDOUT,
                                       start_new_session=True, preexec_fn=preexec)
        svc = ServiceProcess(base_url=f"http://127.0.0.1:{http_port}", zenoh_endpoint=endpoint,
                             live_url=f"rerun+http://127.0.0.1:{live_port}/proxy", process=process,
                             home=home, log_path=log_path, env=env, started_at=started_at)
        try:
            ready_url = f"{svc.base_url}{answers}"

            def is_ready(url: str = ready_url) -> bool:
                return http_json(url, timeout=2.0)[0] == 200

            wait_until(is_ready, ready_timeout, interval=0.1, message=f"fpca serve answering {answers} on "
                                                                        f"{svc.base_url}", process=process)
            return svc
        except AssertionError as exc:
            text = svc.log()
            svc.kill()
            failure = f"{exc}\n--- service log ---\n{text[-4000:]}"
            if "in use" not in text.lower():
                break
    raise RuntimeError(f"fpca serve did not start: {failure}")


def wait_for_version(svc: ServiceProcess, name: str = "default", timeout: float = 900.0) -> dict[str, Any]:
    """The latest version of ``name`` once it is plannable (its kernels stored), as the JSON metadata."""

    def found() -> dict[str, Any]:
        status, body = http_json(f"{svc.base_url}/v1/kernel-sets/{name}/versions/latest")
        return body if status == 200 and isinstance(body, dict) else {}

    return wait_until(found, timeout, interval=0.25, message=f"a plannable version of {name!r}",
                      process=svc.process)


def start_with_kernel_set(home: Path, data_root: Path, extra_env: Mapping[str, str] | None = None, *,
                          name: str = "default", styles: tuple[str, ...] = ("normal", "elderly"),
                          ready_timeout: float = 120.0) -> ServiceProcess:
    """``fpca serve`` over a store that already holds ``name@1``: kernels of real Bandai raises of ``styles``,
    built in this process (seconds) instead of by the service's default build. No default build runs."""
    from fpca.datasets.bandai import load_bandai
    from fpca.kernel_build import build_kernel_set
    kernel_set = build_kernel_set(load_bandai(data_root, styles=list(styles)))
    store_kernel_set(home, name, kernel_set, {"dataset": f"test: {', '.join(styles)}"})
    return start(home, data_root, {"FPCA_BUILD_DEFAULT": "false", **(extra_env or {})}, ready_timeout=ready_timeout)


def store_kernel_set(home: Path, name: str, kernel_set: KernelSet, provenance: dict[str, Any]) -> None:
    """Store ``kernel_set`` as the next version of ``name`` in the store at ``home`` (no service running)."""
    from service.core.events import Events
    from service.core.kernel_sets import KernelSets
    from service.core.models import Models
    from service.store import Store

    store = Store(home)
    try:
        KernelSets(store, Models(), Events()).create(name, kernel_set, provenance)
    finally:
        store.close()


def store_check(home: Path) -> subprocess.CompletedProcess[str]:
    """``service.store.check_store`` on ``home`` in another process (as after a restart): exit 0 when the store
    is whole, else 1 with one problem a line on stdout."""
    return subprocess.run([sys.executable, "-c", "import sys; from service.store import check_store; "
                           "problems = check_store(sys.argv[1]); print('\\n'.join(problems)); "
                           "sys.exit(1 if problems else 0)", str(home)],
                          capture_output=True, text=True, timeout=300, cwd=PROJECT_ROOT)


def memory_kib(process: subprocess.Popen[bytes], field: str = "VmRSS") -> int:
    """A memory figure of a running process (``VmRSS``, ``VmHWM`` its peak since the last
    :func:`reset_peak_memory`, ...), in KiB, from ``/proc/<pid>/status`` (Linux)."""
    for line in Path(f"/proc/{process.pid}/status").read_text().splitlines():
        if line.startswith(f"{field}:"):
            return int(line.split()[1])
    raise KeyError(f"{field} not in /proc/{process.pid}/status")


def reset_peak_memory(process: subprocess.Popen[bytes]) -> int:
    """Reset the process's peak resident size (``VmHWM``) to its current one (``/proc/<pid>/clear_refs``, Linux
    4.0+); returns that size in KiB."""
    Path(f"/proc/{process.pid}/clear_refs").write_text("5")
    return memory_kib(process, "VmRSS")


# ------------------------------------------------------------------ replicas with the deployment's key
#: The FPCA_REPLICATION_KEY of the replicas the tests start (mirrors refuse to start without one).
TEST_REPLICATION_KEY = "fpca-tests-replication-key"


def start_keyed_replica(home: Path, data_root: Path, connect: str, *, role: str, primary: ServiceProcess | None = None,
                        kernel_set: bool = False, key: str = TEST_REPLICATION_KEY,
                        extra_env: Mapping[str, str] | None = None) -> ServiceProcess:
    """An ``fpca serve`` replica that joins the Zenoh router at ``connect`` as a client (no default build), with the
    deployment's replication key ``key`` (``FPCA_REPLICATION_KEY``). ``kernel_set``: its store starts with
    ``default@1`` (:func:`start_with_kernel_set`)."""
    env = {"FPCA_ROLE": role, "FPCA_ZENOH_MODE": "client", "FPCA_ZENOH_CONNECT": connect, "FPCA_ZENOH_LISTEN": "",
           "FPCA_BUILD_DEFAULT": "false", "FPCA_REPLICATION_KEY": key, **(extra_env or {})}
    if primary is not None:
        env["FPCA_PRIMARY"] = primary.base_url
    if kernel_set:
        return start_with_kernel_set(home, data_root, env)
    return start(home, data_root, env)


def metric_value(svc: ServiceProcess, name: str, labels: Mapping[str, str] | None = None) -> float | None:
    """The value of one sample of ``svc``'s ``/metrics`` (``name`` with exactly ``labels``), None when absent."""
    with urllib.request.urlopen(f"{svc.base_url}/metrics", timeout=5) as response:  # noqa: S310 - loopback
        text = response.read().decode()
    want = "{" + ",".join(f'{k}="{v}"' for k, v in sorted((labels or {}).items())) + "}" if labels else ""
    for line in text.splitlines():
        sample, _, value = line.rpartition(" ")
        if sample == f"{name}{want}":
            return float(value)
    return None
