"""``fpca serve``: uvicorn and the Zenoh node in one process, both opened and closed by the app's lifespan.

Slow clients are bounded by the connection itself (:func:`timed_protocol`): uvicorn's ``timeout_keep_alive``
covers only the idle time between two requests, and a connection that sends nothing, or its request headers a
byte at a time, would otherwise stay open for ever. Here a request's headers must be complete within
``FPCA_HEADER_TIMEOUT_S`` (default 10 s) of the connection's opening or of the request's first byte, and a body
that stops arriving for that long ends the request too: the server answers 408 and closes the connection.
Open connections are bounded as well (:func:`max_connections`): past the bound uvicorn answers 503.
"""

from __future__ import annotations

import asyncio
import json
import logging
import resource
import sys
import uuid
from typing import Any

import uvicorn
from uvicorn.protocols.http.httptools_impl import HttpToolsProtocol

from service.app import create_app
from service.live import LiveRecording
from service.settings import Settings
from service.zenoh.trust import require_key

MAX_CONNECTIONS = 1000  # open HTTP connections (and requests in progress); more are answered 503
TIMEOUT_RESPONSE = (b"HTTP/1.1 408 Request Timeout\r\ncontent-type: application/json\r\nconnection: close\r\n"
                    b"content-length: %d\r\n\r\n%s")
TIMEOUT_BODY = b'{"code":"request_timeout","message":"the request did not arrive in time (FPCA_HEADER_TIMEOUT_S)"}'


class TimedProtocol(HttpToolsProtocol):
    """uvicorn's httptools protocol with a deadline for each request's headers and an idle limit on its body.

    The header timer starts when the connection opens and again at the first byte of each following request
    (idle time between requests stays uvicorn's keep-alive timeout); it stops when the headers are complete. A
    body that started is checked every ``timeout_s``: when nothing arrived for that long while the request
    waits for it (reading not paused by flow control, no ``100 Continue`` owed), the request ends with 408.
    One timer per request and a timestamp per received chunk: nothing measurable on the plan path."""

    timeout_s = 10.0

    def __init__(self, *args: Any, **kwargs: Any) -> None:
        super().__init__(*args, **kwargs)
        self._header_timer: asyncio.TimerHandle | None = None
        self._body_timer: asyncio.TimerHandle | None = None
        self._last_data = 0.0

    def connection_made(self, transport: asyncio.Transport) -> None:  # type: ignore[override]
        super().connection_made(transport)
        self._last_data = self.loop.time()
        self._arm_header_timer()

    def connection_lost(self, exc: Exception | None) -> None:
        for timer in (self._header_timer, self._body_timer):
            if timer is not None:
                timer.cancel()
        self._header_timer = self._body_timer = None
        super().connection_lost(exc)

    def data_received(self, data: bytes) -> None:
        self._last_data = self.loop.time()
        super().data_received(data)
        cycle = self.cycle
        if (self._body_timer is None and cycle is not None and cycle.more_body and not cycle.response_complete
                and not self.transport.is_closing()):
            self._body_timer = self.loop.call_later(self.timeout_s, self._check_body)

    def on_message_begin(self) -> None:
        super().on_message_begin()
        self._arm_header_timer()

    def send_400_response(self, msg: str) -> None:
        """A request the parser refused (e.g. a request line past 64 KB) gets the wire's JSON error body, not
        uvicorn's plain text (the documented content type of every error)."""
        body = json.dumps({"code": "malformed_request", "message": f"the request could not be parsed: {msg}"}).encode()
        self.transport.write(b"HTTP/1.1 400 Bad Request\r\ncontent-type: application/json\r\nconnection: close\r\n"
                             b"content-length: %d\r\n\r\n%s" % (len(body), body))
        self.transport.close()

    def on_headers_complete(self) -> None:
        if self._header_timer is not None:
            self._header_timer.cancel()
            self._header_timer = None
        super().on_headers_complete()

    def _arm_header_timer(self) -> None:
        if self._header_timer is None:
            self._header_timer = self.loop.call_later(self.timeout_s, self._headers_late)

    def _headers_late(self) -> None:
        self._header_timer = None
        if self.transport.is_closing():
            return
        if self.cycle is not None and not self.cycle.response_complete:  # a pipelined request waits its turn
            self._arm_header_timer()
            return
        self._time_out()

    def _check_body(self) -> None:
        self._body_timer = None
        cycle = self.cycle
        if self.transport.is_closing() or cycle is None or not cycle.more_body or cycle.response_complete:
            return
        now = self.loop.time()
        if self.flow.read_paused or cycle.waiting_for_100_continue:  # the application is not reading yet
            self._last_data = now
        idle = now - self._last_data
        if idle < self.timeout_s:
            self._body_timer = self.loop.call_later(self.timeout_s - idle, self._check_body)
            return
        respond = not cycle.response_started
        cycle.disconnected = True  # what the application sends from now on goes nowhere
        cycle.message_event.set()  # and a receive() waiting for the body returns http.disconnect
        self._time_out(respond)

    def _time_out(self, respond: bool = True) -> None:
        if respond:
            self.transport.write(TIMEOUT_RESPONSE % (len(TIMEOUT_BODY), TIMEOUT_BODY))
        self.transport.close()


def timed_protocol(timeout_s: float) -> type[TimedProtocol]:
    """:class:`TimedProtocol` with ``timeout_s`` (``FPCA_HEADER_TIMEOUT_S``)."""
    return type("TimedProtocol", (TimedProtocol,), {"timeout_s": float(timeout_s)})


def max_connections() -> int:
    """:data:`MAX_CONNECTIONS`, or fewer when the open-file limit is lower (the store, Zenoh and the workers need
    descriptors too)."""
    soft, _ = resource.getrlimit(resource.RLIMIT_NOFILE)
    return MAX_CONNECTIONS if soft == resource.RLIM_INFINITY else max(16, min(MAX_CONNECTIONS, soft - 128))


def banner(settings: Settings, live: LiveRecording | None) -> str:
    """Where everything is, printed once the service is up: ``live`` is the live Rerun stream really opened (on
    another port when the configured one was taken; None when off or none could be bound)."""
    base = f"http://{settings.host}:{settings.port}"
    recording = f"{base}/v1/kernel-sets/{settings.default_kernel_set}/versions/latest/analysis.rrd"
    if live is not None:
        live_line = f"{live.url} (watch with `rerun {live.url}` or `fpca view {live.url}`)"
    elif settings.rerun_live.strip().lower() == "none":
        live_line = "off (FPCA_RERUN_LIVE=none)"
    else:
        live_line = f"off: no port could be bound for {settings.rerun_live} (the log says why)"
    lines = [f"fpca service (role {settings.role}, node {settings.node_id})",
             f"  store        {settings.home}",
             f"  HTTP API     {base}/v1   docs {base}/docs   metrics {base}/metrics",
             f"  Zenoh        {settings.zenoh_mode}, listening {settings.zenoh_listen or '-'}"
             + (f", connecting {settings.zenoh_connect}" if settings.zenoh_connect else ""),
             f"  recordings   a URL per build: {recording} (`curl -o analysis.rrd URL`, then `rerun analysis.rrd`)",
             f"  live Rerun   {live_line}",
             "  stop with Ctrl-C"]
    return "\n".join(lines)


def serve(settings: Settings) -> int:
    logging.basicConfig(level=logging.INFO, format="%(asctime)s %(name)s %(levelname)s %(message)s")
    require_key(settings)  # a mirror without FPCA_REPLICATION_KEY: one line (InputError), before anything starts
    if not settings.node_id:
        settings = settings.model_copy(update={"node_id": uuid.uuid4().hex[:12]})
    app = create_app(settings, on_started=lambda svc: print(banner(settings, svc.live), file=sys.stderr, flush=True))
    config = uvicorn.Config(app, host=settings.host, port=settings.port, log_level="warning", access_log=False,
                            loop="uvloop", http=timed_protocol(settings.header_timeout_s), lifespan="on",
                            limit_concurrency=max_connections())
    server = uvicorn.Server(config)
    server.run()
    return 0
