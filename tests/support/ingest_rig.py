"""Helpers of the ingest tests: a hand-driven Zenoh publisher with an event listener, and a JSON POST."""

from __future__ import annotations

import json
import queue
import time
import urllib.error
import urllib.request
from typing import Any

import zenoh

from service.schemas import FRAMES_ENCODING
from service.zenoh_config import zenoh_config


class Rig:
    """A hand-driven publisher and an event listener (one Zenoh session of the test)."""

    def __init__(self, endpoint: str, dataset: str) -> None:
        self.dataset = dataset
        self.session = zenoh.open(zenoh_config(mode="client", connect=[endpoint]))
        self.events: queue.Queue[tuple[str, dict[str, Any]]] = queue.Queue()
        self.backlog: list[tuple[str, dict[str, Any]]] = []
        for kind in ("trials", "errors"):
            def put(sample: zenoh.Sample, k: str = kind) -> None:
                self.events.put((k, json.loads(sample.payload.to_bytes())))

            self.session.declare_subscriber(f"fpca/v1/events/{kind}/{dataset}/*", put)

    def send(self, trial: str, doc: dict[str, Any] | bytes, binary: bool = False) -> None:
        payload = doc if isinstance(doc, bytes) else json.dumps(doc).encode()
        encoding = zenoh.Encoding(FRAMES_ENCODING) if binary else zenoh.Encoding.APPLICATION_JSON
        self.session.put(f"fpca/v1/ingest/{self.dataset}/{trial}", payload, encoding=encoding,
                         congestion_control=zenoh.CongestionControl.BLOCK)

    def next(self, kind: str, trial: str, timeout: float = 30.0) -> dict[str, Any]:
        """The next event of ``kind`` about ``trial``; the others are kept, in order, for later calls."""
        for i, (k, event) in enumerate(self.backlog):
            if k == kind and event["trial"] == trial:
                return self.backlog.pop(i)[1]
        deadline = time.monotonic() + timeout
        while True:
            k, event = self.events.get(timeout=max(0.01, deadline - time.monotonic()))
            if k == kind and event["trial"] == trial:
                return event
            self.backlog.append((k, event))

    def close(self) -> None:
        self.session.close()


def post_json(url: str, doc: dict[str, Any]) -> tuple[int, Any]:
    request = urllib.request.Request(url, data=json.dumps(doc).encode(), method="POST",
                                     headers={"Content-Type": "application/json"})
    try:
        with urllib.request.urlopen(request, timeout=30) as response:  # noqa: S310 - loopback
            return response.status, json.loads(response.read())
    except urllib.error.HTTPError as exc:
        return exc.code, json.loads(exc.read())
