"""The service on Zenoh, for robots: the same handlers as HTTP, the same JSON payloads.

Queryables (payload: the same JSON as the HTTP body; reply: the same JSON as the HTTP response, or through
``reply_err`` the error body with the ``status`` it would have had over HTTP):

- ``fpca/v1/plan/{name}/{version|latest}``, ``fpca/v1/classify/{name}/{version|latest}``
- ``fpca/v1/kernel-sets`` (list), ``fpca/v1/kernel-sets/{name}`` (versions),
  ``fpca/v1/kernel-sets/{name}/{version|latest}`` (metadata)
- ``fpca/v1/blobs/{digest}``: a kernel set's file by digest (replicas fetch what they lack)
- ``fpca/v1/ping``: an empty reply (the transport's floor in benchmarks)

Publications: ``fpca/v1/events/kernel-sets/{name}`` when a version is created (``{"name", "version",
"digest"}``), ``fpca/v1/jobs/{id}`` on every job change. A liveliness token ``fpca/v1/nodes/{node id}`` per
running service. Peer mode on loopback with scouting off by default; mode and endpoints from the settings.

Plans and classifications are answered on Zenoh's callback thread (measured faster than a hand-off: a plan
takes a fraction of a millisecond); metadata and blobs go to a small pool so the callback thread never waits
on the store's disk.
"""

from __future__ import annotations

import json
import logging
from collections.abc import Callable
from concurrent.futures import ThreadPoolExecutor
from typing import Any

import zenoh

from service.handlers import Service, ServiceError, from_store_error
from service.schemas import API_PREFIX
from service.store import StoreError

log = logging.getLogger("fpca.zenoh")
ROOT = "fpca/v1"
JSON = zenoh.Encoding.APPLICATION_JSON


def zenoh_config(mode: str, listen: list[str], connect: list[str]) -> zenoh.Config:
    """An explicit configuration: the defaults listen on every interface and multicast."""
    conf: dict[str, Any] = {"mode": mode, "scouting": {"multicast": {"enabled": False}, "gossip": {"enabled": False}}}
    if listen:
        conf["listen"] = {"endpoints": listen}
    if connect:
        conf["connect"] = {"endpoints": connect}
    return zenoh.Config.from_json5(json.dumps(conf))


class ZenohNode:
    """Queryables, publications and the liveliness token of one service process."""

    def __init__(self, service: Service, metrics: Any = None) -> None:
        self.service = service
        self.metrics = metrics
        self.session: Any = None
        self._declared: list[Any] = []
        self._pool = ThreadPoolExecutor(max_workers=2, thread_name_prefix="fpca-zenoh")
        self._unsubscribe: Callable[[], None] | None = None
        self._ingest: Any = None  # live ingest (service/ingest)
        self._replicator: Any = None  # a mirror's copier of the primary's versions (service/replication.py)

    def open(self) -> None:
        s = self.service.settings
        self.session = zenoh.open(zenoh_config(s.zenoh_mode, s.endpoints("listen"), s.endpoints("connect")))
        declare = self.session.declare_queryable
        self._declared += [
            declare(f"{ROOT}/plan/*/*", self._submitted(self.service.on_lane, self._plan, "plan")),
            declare(f"{ROOT}/classify/*/*", self._submitted(self.service.on_lane, self._classify, "classify")),
            declare(f"{ROOT}/kernel-sets", self._submitted(self._pool.submit, self._kernel_sets, "kernel-sets")),
            declare(f"{ROOT}/kernel-sets/**", self._submitted(self._pool.submit, self._kernel_sets, "kernel-sets")),
            declare(f"{ROOT}/blobs/*", self._submitted(self._pool.submit, self._blob, "blobs")),
            declare(f"{ROOT}/ping", self._inline(lambda _parts, _payload: b"{}", "ping")),
            self.session.liveliness().declare_token(f"{ROOT}/nodes/{s.node_id}"),
        ]
        self._unsubscribe = self.service.subscribe(self._on_event)
        if s.role == "primary":  # trials are stored where builds run; a mirror would keep a second copy
            from service.ingest.node import IngestNode

            self._ingest = IngestNode(self.service, self.session)
        self.service.zenoh_up = True
        if s.role == "mirror":  # copy the primary's versions (service/replication.py)
            from service.replication import Replicator

            self._replicator = Replicator(self.service, self.session)
            self._replicator.start()
        log.info("zenoh %s node %s listening on %s", s.zenoh_mode, s.node_id, ", ".join(s.endpoints("listen")))

    def close(self) -> None:
        self.service.zenoh_up = False
        if self._replicator is not None:
            self._replicator.close()
            self._replicator = None
        if self._unsubscribe is not None:
            self._unsubscribe()
        if self._ingest is not None:
            self._ingest.close()
            self._ingest = None
        self._pool.shutdown(wait=True, cancel_futures=True)
        for item in reversed(self._declared):
            try:
                item.undeclare()
            except Exception:  # noqa: BLE001 - closing: nothing left to tell
                log.debug("undeclare failed", exc_info=True)
        self._declared.clear()
        if self.session is not None:
            self.session.close()
            self.session = None

    # ------------------------------------------------------------------ events -> publications
    def _on_event(self, kind: str, payload: dict[str, Any]) -> None:
        if self.session is None:
            return
        if kind == "version":
            key = f"{ROOT}/events/kernel-sets/{payload['name']}"
        elif kind == "job":
            key = f"{ROOT}/jobs/{payload['id']}"
        else:
            return
        self.session.put(key, json.dumps(payload).encode(), encoding=JSON)

    # ------------------------------------------------------------------ dispatch
    def _inline(self, handler: Callable[[list[str], bytes], bytes], name: str) -> Callable[[Any], None]:
        def callback(query: Any) -> None:
            self._answer(query, handler, name)

        return callback

    def _submitted(self, submit: Callable[..., Any], handler: Callable[[list[str], bytes], bytes],
                   name: str) -> Callable[[Any], None]:
        """A callback that answers on ``submit``'s thread: the service's compute lane (plans, classifications,
        beside the HTTP ones) or this node's pool (lookups and blobs)."""

        def callback(query: Any) -> None:
            submit(self._answer, query, handler, name)

        return callback

    def _answer(self, query: Any, handler: Callable[[list[str], bytes], bytes], name: str) -> None:
        key = str(query.key_expr)
        parts = key.split("/")[2:]  # after fpca/v1
        payload = query.payload.to_bytes() if query.payload is not None else b""
        outcome = "500"
        try:
            limit = self.service.settings.max_body_bytes
            if len(payload) > limit:  # as over HTTP: a payload this big is refused before it is parsed
                raise ServiceError(413, "too_large", f"payload of {len(payload)} bytes; at most {limit}")
            reply = handler(parts, payload)
            query.reply(query.key_expr, reply, encoding=JSON)
            outcome = "ok"
        except ServiceError as exc:
            query.reply_err(exc.json_bytes(with_status=True), encoding=JSON)
            outcome = str(exc.status)
        except StoreError as exc:  # a full disk, a corrupt blob: refused with its reason
            error = from_store_error(exc)
            query.reply_err(error.json_bytes(with_status=True), encoding=JSON)
            outcome = str(error.status)
        except Exception as exc:  # noqa: BLE001 - a client must always get a reply
            log.exception("zenoh %s failed", key)
            error = ServiceError(500, "internal", f"unexpected {type(exc).__name__}; see the service log")
            query.reply_err(error.json_bytes(with_status=True), encoding=JSON)
            outcome = "500"
        finally:
            query.drop()  # finalise the reply now (the client waits for it), not when the object is collected
        if self.metrics is not None:
            self.metrics.zenoh_queries.labels(name, outcome).inc()

    # ------------------------------------------------------------------ handlers
    def _plan(self, parts: list[str], payload: bytes) -> bytes:
        _, name, version = parts
        if not payload:
            raise ServiceError(400, "malformed_json", "the query has no payload: send the plan request JSON")
        return self.service.plan(name, version, payload)

    def _classify(self, parts: list[str], payload: bytes) -> bytes:
        _, name, version = parts
        if not payload:
            raise ServiceError(400, "malformed_json", "the query has no payload: send the trial's frames as JSON")
        return self.service.classify(name, version, payload).model_dump_json(by_alias=True).encode()

    def _kernel_sets(self, parts: list[str], _payload: bytes) -> bytes:
        rest = parts[1:]
        if not rest:
            return self.service.list_kernel_sets().model_dump_json().encode()
        if len(rest) == 1:
            return self.service.versions(rest[0]).model_dump_json().encode()
        if len(rest) == 2:
            return self.service.show(rest[0], rest[1]).model_dump_json().encode()
        raise ServiceError(404, "not_found", f"no such key under {ROOT}/kernel-sets (see {API_PREFIX} docs)")

    def _blob(self, parts: list[str], _payload: bytes) -> bytes:
        digest = parts[1]
        row = self.service.store.version_by_digest(digest)
        if row is None:
            raise ServiceError(404, "not_found", f"no kernel set with digest {digest[:12]}", field="digest")
        return self.service.store.get_blob(row.blob)
