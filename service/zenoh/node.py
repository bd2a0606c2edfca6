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

Keys a queryable does not answer (the choice for every queryable, so no query can raise in one): a key with a
wildcard (``*``, ``**``, ``$*``: ``get("fpca/v1/**")``, ``get("fpca/v1/plan/**")``) gets an error reply
``{"status": 400, "code": "invalid_request", "field": "key", ...}`` from each queryable it reaches, and nothing
else (never an answer to a pattern: a plan is for one kernel set, a blob for one digest); a concrete key of the
wrong shape (``fpca/v1/kernel-sets/a/b/c``) is a 404 ``not_found``, as an unknown path is over HTTP. Every reply
is final at once (the query is dropped after it), so a client never waits for its timeout, and an unexpected
failure is a 500 error reply (logged with its traceback, as a bug), never an exception on Zenoh's thread.

Zenoh queries carry no bearer token, so a plan with ``"record": true`` (it stores a recording) is refused with a
401 when ``FPCA_TOKEN`` is set, as over HTTP without the header; nothing is stored.

Replication (:mod:`.trust`): with ``FPCA_REPLICATION_KEY`` every announcement and every reply on
``fpca/v1/kernel-sets[/...]`` carries this replica's signature in its Zenoh attachment (the payloads are the
HTTP bodies unchanged); a mirror refuses to start without the key.

A cheap plan is answered on Zenoh's callback thread when the compute lane is free (no hand-off:
:meth:`service.core.plans.Plans.answer`); other plans queue on the lane beside the HTTP ones (costly ones on the
plan worker), classifications on their own lane; metadata and blobs go to a small pool so the callback thread
never waits on the store's disk.
"""

from __future__ import annotations

import json
import logging
from collections.abc import Callable
from concurrent.futures import Future, ThreadPoolExecutor
from typing import Any

import zenoh

from service.core.errors import ServiceError, from_store_error, not_found
from service.core.service import Service
from service.metrics import Metrics
from service.schemas import API_PREFIX
from service.store import StoreError
from service.zenoh.ingest import IngestNode
from service.zenoh.replication import Replicator
from service.zenoh.trust import Signatures, require_key
from service.zenoh_config import zenoh_config

log = logging.getLogger("fpca.zenoh")
Handler = Callable[[list[str], bytes], bytes | Future[bytes]]  # (key parts after fpca/v1, payload) -> reply
Submit = Callable[..., Future[None]]  # runs a call on a thread: the compute lane or the lookup pool
ROOT = "fpca/v1"
JSON = zenoh.Encoding.APPLICATION_JSON


class ZenohNode:
    """Queryables, publications and the liveliness token of one service process."""

    def __init__(self, service: Service, metrics: Metrics | None = None) -> None:
        self.service = service
        self.metrics = metrics
        self.session: zenoh.Session | None = None
        self._declared: list[Any] = []  # queryables and the liveliness token (zenoh has no common type)
        self._pool = ThreadPoolExecutor(max_workers=2, thread_name_prefix="fpca-zenoh")
        self._unsubscribe: Callable[[], None] | None = None
        self._ingest: IngestNode | None = None  # live ingest, on the primary
        self._replicator: Replicator | None = None  # a mirror's copier of the primary's versions
        self._signatures: Signatures | None = None  # this replica's key (FPCA_REPLICATION_KEY), if it has one

    def open(self) -> None:
        s = self.service.settings
        require_key(s)  # a mirror without the key could not tell the primary's versions from anyone's
        self._signatures = Signatures.of(s)
        if self._signatures is None:
            log.info("no FPCA_REPLICATION_KEY: version announcements go unsigned (a mirror copies nothing from "
                     "this replica)")
        session = self.session = zenoh.open(zenoh_config(mode=s.zenoh_mode, listen=s.endpoints("listen"),
                                                         connect=s.endpoints("connect")))
        declare = session.declare_queryable
        classify_lane = self.service.classify_lane.submit
        self._declared += [
            # a cheap plan is answered on Zenoh's thread when the lane is free (Plans.answer), others on the lane
            declare(f"{ROOT}/plan/*/*", self._inline(self._plan, "plan")),
            declare(f"{ROOT}/classify/*/*", self._submitted(classify_lane, self._classify, "classify")),
            # kernel-sets/** also matches fpca/v1/kernel-sets itself (** is zero or more chunks): one queryable
            declare(f"{ROOT}/kernel-sets/**", self._submitted(self._pool.submit, self._kernel_sets, "kernel-sets",
                                                              signed=True)),
            declare(f"{ROOT}/blobs/*", self._submitted(self._pool.submit, self._blob, "blobs")),
            declare(f"{ROOT}/ping", self._inline(lambda _parts, _payload: b"{}", "ping")),
            session.liveliness().declare_token(f"{ROOT}/nodes/{s.node_id}"),
        ]
        self._unsubscribe = self.service.events.subscribe(self._on_event)
        if s.role == "primary":  # trials are stored where builds run; a mirror would keep a second copy
            self._ingest = IngestNode(self.service.ingest, s, session)
        self.service.status.zenoh_up = True
        if s.role == "mirror":  # copy the primary's versions
            assert self._signatures is not None  # require_key
            rejected = self.metrics.replication_rejected if self.metrics is not None else None
            self._replicator = Replicator(self.service.kernel_sets, session, self._signatures,
                                          rejected=(lambda what: rejected.labels(what).inc()) if rejected else None)
            self._replicator.start()
        log.info("zenoh %s node %s listening on %s", s.zenoh_mode, s.node_id, ", ".join(s.endpoints("listen")))

    def close(self) -> None:
        self.service.status.zenoh_up = False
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
        attachment = None
        if kind == "version":
            key = f"{ROOT}/events/kernel-sets/{payload['name']}"
            if self._signatures is not None:
                attachment = self._signatures.sign_announcement(payload["name"], payload["version"], payload["digest"])
        elif kind == "job":
            key = f"{ROOT}/jobs/{payload['id']}"
        else:
            return
        self.session.put(key, json.dumps(payload).encode(), encoding=JSON, attachment=attachment)

    # ------------------------------------------------------------------ dispatch
    def _inline(self, handler: Handler, name: str) -> Callable[[zenoh.Query], None]:
        def callback(query: zenoh.Query) -> None:
            self._answer(query, handler, name)

        return callback

    def _submitted(self, submit: Submit, handler: Handler, name: str, *,
                   signed: bool = False) -> Callable[[zenoh.Query], None]:
        """A callback that answers on ``submit``'s thread: the service's compute lane (plans, classifications,
        beside the HTTP ones) or this node's pool (lookups and blobs). ``signed``: good replies carry this
        replica's signature (:mod:`.trust`)."""

        def callback(query: zenoh.Query) -> None:
            try:
                submit(self._answer, query, handler, name, signed)
            except Exception as exc:  # noqa: BLE001 - e.g. the pool is shut down: the node is closing
                self._reply(query, name, error=ServiceError(503, "unavailable", f"this replica is stopping ({exc})"))

        return callback

    def _answer(self, query: zenoh.Query, handler: Handler, name: str, signed: bool = False) -> None:
        """Call ``handler`` with the query's key parts and payload and reply with what it returns (now, or when its
        future is done); every failure is an error reply with its status."""
        key = str(query.key_expr)
        parts = key.split("/")[2:]  # after fpca/v1
        payload = query.payload.to_bytes() if query.payload is not None else b""
        try:
            if "*" in key:  # *, ** or $*: a pattern, not one kernel set, version or digest
                raise ServiceError(400, "invalid_request", f"{key}: ask one concrete key, without * ** or $* "
                                                           f"(e.g. {ROOT}/plan/default/latest)", field="key")
            limit = self.service.settings.max_body_bytes
            if len(payload) > limit:  # as over HTTP: a payload this big is refused before it is parsed
                raise ServiceError(413, "too_large", f"payload of {len(payload)} bytes; at most {limit}")
            outcome = handler(parts, payload)
        except Exception as exc:  # noqa: BLE001 - replied below
            self._reply(query, name, error=exc)
            return
        if isinstance(outcome, Future):
            outcome.add_done_callback(lambda done: self._reply_done(query, name, done, signed))
        else:
            self._reply(query, name, outcome, signed=signed)

    def _reply_done(self, query: zenoh.Query, name: str, done: Future[bytes], signed: bool) -> None:
        error = done.exception()
        self._reply(query, name, done.result() if error is None else None, error=error, signed=signed)

    def _reply(self, query: zenoh.Query, name: str, payload: bytes | None = None, *,
               error: BaseException | None = None, signed: bool = False) -> None:
        outcome = "ok"
        try:
            if error is None and payload is not None:
                attachment = None
                if signed and self._signatures is not None:
                    attachment = self._signatures.sign_reply(str(query.key_expr), payload)
                query.reply(query.key_expr, payload, encoding=JSON, attachment=attachment)
            else:
                failure = self._service_error(query, error).without_paths(self.service.settings)
                query.reply_err(failure.json_bytes(with_status=True), encoding=JSON)
                outcome = str(failure.status)
        except Exception as exc:  # noqa: BLE001 - e.g. the session is closing: nobody left to tell
            log.warning("zenoh %s: the reply could not be sent: %s", query.key_expr, exc)
            outcome = "unsent"
        finally:
            query.drop()  # finalise the reply now (the client waits for it), not when the object is collected
        if self.metrics is not None:
            self.metrics.zenoh_queries.labels(name, outcome).inc()

    @staticmethod
    def _service_error(query: zenoh.Query, error: BaseException | None) -> ServiceError:
        if isinstance(error, ServiceError):
            return error
        if isinstance(error, StoreError):  # a full disk, a corrupt blob: refused with its reason
            return from_store_error(error)
        log.error("zenoh %s failed", query.key_expr, exc_info=error)  # a client must always get a reply
        return ServiceError(500, "internal", f"unexpected {type(error).__name__}; see the service log")

    # ------------------------------------------------------------------ handlers
    def _plan(self, parts: list[str], payload: bytes) -> bytes | Future[bytes]:
        _, name, version = _shape(parts, 3, "plan/{name}/{version|latest}")
        if not payload:
            raise ServiceError(400, "malformed_json", "the query has no payload: send the plan request JSON")
        # A query carries no bearer token: with FPCA_TOKEN set, record: true (a write) is refused (401)
        return self.service.plans.answer(name, version, payload, may_write=self.service.settings.token is None)

    def _classify(self, parts: list[str], payload: bytes) -> bytes:
        _, name, version = _shape(parts, 3, "classify/{name}/{version|latest}")
        if not payload:
            raise ServiceError(400, "malformed_json", "the query has no payload: send the trial's frames as JSON")
        return self.service.classifications.classify(name, version, payload).model_dump_json(by_alias=True).encode()

    def _kernel_sets(self, parts: list[str], _payload: bytes) -> bytes:
        rest = parts[1:]
        if not rest:
            return self.service.kernel_sets.list_all().model_dump_json().encode()
        if len(rest) == 1:
            return self.service.kernel_sets.versions(rest[0]).model_dump_json().encode()
        if len(rest) == 2:
            return self.service.kernel_sets.show(rest[0], rest[1]).model_dump_json().encode()
        raise not_found(f"no such key under {ROOT}/kernel-sets (see {API_PREFIX} docs)", field="key")

    def _blob(self, parts: list[str], _payload: bytes) -> bytes:
        _, digest = _shape(parts, 2, "blobs/{digest}")
        row = self.service.store.version_by_digest(digest)
        if row is None:
            raise not_found(f"no kernel set with digest {digest[:12]}", field="digest")
        return self.service.store.get_blob(row.blob)


def _shape(parts: list[str], n: int, shape: str) -> list[str]:
    """The key's parts after ``fpca/v1`` when there are ``n`` of them; else a 404 naming the key's shape."""
    if len(parts) != n:
        raise not_found(f"no such key {ROOT}/{'/'.join(parts)}: expected {ROOT}/{shape}", field="key")
    return parts
