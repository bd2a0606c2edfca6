"""The service's live Rerun stream: one recording, served over gRPC on loopback, that a viewer connects to
(``rerun rerun+http://127.0.0.1:9877/proxy``) to watch what the service does as it happens: plans asked to be
recorded (``"record": true``) and ingested motion.

One stream per service process, shared by every request thread: writers go through :meth:`LiveRecording.log`,
which holds a lock so two requests cannot interleave their ``set_time`` / ``log`` calls. The gRPC server keeps
the newest data up to a memory limit (older chunks are dropped first), so a long-running service does not grow.
"""

from __future__ import annotations

import logging
import socket
import threading
from collections.abc import Callable

import rerun as rr

log = logging.getLogger("fpca.service")

APPLICATION_ID = "fpca-service"


class LiveRecording:
    """A Rerun recording stream with a gRPC server sink bound to ``host:port`` (loopback only)."""

    def __init__(self, host: str, port: int, *, memory_limit: str = "512MiB",
                 application_id: str = APPLICATION_ID) -> None:
        self.host = host
        self.port = port
        self.stream = rr.RecordingStream(application_id, recording_id=f"{application_id}-{port}")
        self.stream.set_sinks(rr.GrpcServerSink(host, port, server_memory_limit=memory_limit))
        self._lock = threading.Lock()

    @property
    def url(self) -> str:
        """What a viewer opens: ``rerun+http://HOST:PORT/proxy``."""
        return f"rerun+http://{self.host}:{self.port}/proxy"

    def log(self, write: Callable[[rr.RecordingStream], object]) -> None:
        """Run ``write(stream)`` under the stream's lock. A failure to log never fails the caller's request."""
        with self._lock:
            try:
                write(self.stream)
            except Exception:  # noqa: BLE001 - the live view is best effort; the request's answer is not
                log.exception("logging to the live recording failed")

    def close(self) -> None:
        with self._lock:
            self.stream.flush()
            self.stream.disconnect()


def open_live(address: str) -> LiveRecording | None:
    """The live recording for ``FPCA_RERUN_LIVE`` (``HOST:PORT``; ``none`` disables it), or None when disabled.

    When the port is taken (another service's live stream, say) the stream goes to a free port of the same host
    instead, logged with both ports: the start banner then shows the port really in use (``LiveRecording.url``),
    never one whose stream belongs to someone else. None, with the reason logged, only when no port can be bound.
    """
    if address.strip().lower() == "none":
        return None
    host, _, port = address.rpartition(":")
    try:
        return LiveRecording(host, int(port))
    except RuntimeError as exc:
        taken = exc
    try:
        live = LiveRecording(host, free_port(host))
    except (RuntimeError, OSError) as exc:
        log.warning("no live Rerun recording: %s is taken (%s) and no free port was found (%s)", address, taken, exc)
        return None
    log.warning("live Rerun port %s is taken; the live stream is on %s:%d instead", port, host, live.port)
    return live


def free_port(host: str) -> int:
    """A TCP port of ``host`` that nothing listens on now (the OS's choice)."""
    with socket.socket(socket.AF_INET6 if ":" in host else socket.AF_INET) as probe:
        probe.bind((host, 0))
        return int(probe.getsockname()[1])
