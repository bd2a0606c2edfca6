"""The ingest subscriber of a service's Zenoh session: ``fpca/v1/ingest/{dataset}/{trial}`` and the publishers'
liveliness tokens on the same keys.

Zenoh runs subscriber callbacks on its own threads: they only queue the message (a size check, no parsing, no
SQLite). One worker thread handles the queue in order, writes buffered frames every ``FLUSH_INTERVAL_S`` (one
transaction for every trial), and stops trials that time out or whose publisher's token went away.
``FPCA_INGEST_TIMEOUT_S`` (default 10) is how long a trial may stay silent.

A message or token on a key that names no one trial (a wildcard: a put on ``fpca/v1/ingest/**`` or
``fpca/v1/ingest/ds/*``) is dropped with a warning in the log (at most one a second): there is no trial to
answer on, and an error event on a wildcard key would reach every trial's subscribers.
"""

from __future__ import annotations

import logging
import queue
import threading
import time
from collections.abc import Callable
from typing import Any

import zenoh

from service.core.ingest import RESTART_REASON, Recorder
from service.settings import Settings
from service.zenoh.streams import TrialStreams

log = logging.getLogger("fpca.ingest")
ROOT = "fpca/v1"
KEYS = f"{ROOT}/ingest/*/*"
FLUSH_INTERVAL_S = 0.05
EXPIRE_INTERVAL_S = 0.25
MAX_DRAIN = 2000  # messages handled between two clock checks
_STOP = object()


class IngestNode:
    """Subscribes, queues, and runs the worker; :meth:`close` ends open trials as incomplete."""

    def __init__(self, recorder: Recorder, settings: Settings, session: zenoh.Session) -> None:
        self.recorder = recorder
        self.streams = TrialStreams(recorder, timeout_s=settings.ingest_timeout_s,
                                    max_message_bytes=settings.max_body_bytes)
        self._queue: queue.SimpleQueue[Any] = queue.SimpleQueue()
        self._session = session
        self._next_warning = 0.0  # of the log's warning about keys that name no trial
        self._remove_sink = self.recorder.add_sink(self._publish)
        self._worker = threading.Thread(target=self._run, name="fpca-ingest", daemon=True)
        self._worker.start()
        self._declared = [session.declare_subscriber(KEYS, self._on_sample),
                          session.liveliness().declare_subscriber(KEYS, self._on_token)]

    def _publish(self, key: str, payload: bytes) -> None:
        self._session.put(key, payload, encoding=zenoh.Encoding.APPLICATION_JSON,
                          congestion_control=zenoh.CongestionControl.BLOCK)

    # ------------------------------------------------------------------ Zenoh threads: queue only
    def _trial_key(self, key: str, what: str) -> list[str] | None:
        """The key's parts when it names one trial (``fpca/v1/ingest/{dataset}/{trial}``), else None (logged)."""
        parts = key.split("/")
        if len(parts) == 5 and "*" not in key:
            return parts
        now = time.monotonic()
        if now >= self._next_warning:
            self._next_warning = now + 1.0
            log.warning("ingest: ignoring a %s on %s: not one trial's key (no wildcards: %s/ingest/{dataset}/"
                        "{trial})", what, key, ROOT)
        return None

    def _on_sample(self, sample: zenoh.Sample) -> None:
        now = time.monotonic()
        parts = self._trial_key(str(sample.key_expr), "message")
        if parts is None:
            return
        size = len(sample.payload)
        payload: bytes | int = size if size > self.streams.max_message_bytes else sample.payload.to_bytes()
        binary = str(sample.encoding).startswith("application/octet-stream")
        self._queue.put(("message", parts[3], parts[4], payload, binary, now))

    def _on_token(self, sample: zenoh.Sample) -> None:
        if sample.kind == zenoh.SampleKind.DELETE:
            parts = self._trial_key(str(sample.key_expr), "liveliness token")
            if parts is not None:
                self._queue.put(("gone", parts[3], parts[4], time.monotonic()))

    # ------------------------------------------------------------------ the worker
    def _run(self) -> None:
        next_flush = next_expire = time.monotonic()
        stopping = False
        while not stopping:
            wait = idle_wait(next_flush, next_expire, time.monotonic())
            try:
                item = self._queue.get(timeout=wait)
            except queue.Empty:
                item = None
            handled = 0
            while item is not None:
                if item is _STOP:
                    stopping = True
                    break
                self._handle(item)
                handled += 1
                if handled >= MAX_DRAIN:
                    break
                try:
                    item = self._queue.get_nowait()
                except queue.Empty:
                    item = None
            now = time.monotonic()
            if now >= next_flush or stopping:
                self._guarded(self.streams.flush)
                next_flush = now + FLUSH_INTERVAL_S
            if now >= next_expire:
                self._guarded(self.streams.expire, now)
                next_expire = now + EXPIRE_INTERVAL_S
        self._guarded(self.streams.close, RESTART_REASON)

    def _handle(self, item: tuple[Any, ...]) -> None:
        if item[0] == "message":
            _, dataset, trial, payload, binary, received = item
            self._guarded(self.streams.message, dataset, trial, payload, binary, received)
        else:
            _, dataset, trial, at = item
            self.streams.publisher_gone(dataset, trial, at)

    @staticmethod
    def _guarded(fn: Callable[..., object], *args: Any) -> None:
        try:
            fn(*args)
        except Exception:  # noqa: BLE001 - the worker must keep ingesting the other streams
            log.exception("ingest worker: %s failed", getattr(fn, "__name__", fn))

    def close(self) -> None:
        """Stop subscribing, write what is buffered, end open trials as incomplete."""
        for item in self._declared:
            try:
                item.undeclare()
            except Exception:  # noqa: BLE001 - closing
                log.debug("undeclare failed", exc_info=True)
        self._queue.put(_STOP)
        self._worker.join(timeout=30)
        self._remove_sink()


def idle_wait(next_flush: float, next_expire: float, now: float) -> float:
    """Seconds the idle worker may wait for a message: until the earlier of the next flush and the next expiry
    check (monotonic seconds), 0 when one is due already."""
    return max(0.0, min(next_flush, next_expire) - now)
