"""A typed client of the service on Zenoh, for robots: the same JSON as HTTP, the same models, the same errors.

    from clients import FpcaZenohClient

    with FpcaZenohClient("tcp/127.0.0.1:7447") as fpca:
        plan = fpca.plan("default", {"class": "normal", "n_frames": 90, "frame_rate": 30, "constraints": [...]})
        fpca.subscribe_versions("default", lambda ref: print("new version", ref.version, ref.digest))

Keys (``service/zenoh/node.py``): ``fpca/v1/plan/{name}/{version|latest}``, ``fpca/v1/classify/...``,
``fpca/v1/kernel-sets[/{name}[/{version|latest}]]``, ``fpca/v1/blobs/{digest}``, ``fpca/v1/ping``; publications
``fpca/v1/events/kernel-sets/{name}`` and ``fpca/v1/jobs/{id}``; liveliness tokens ``fpca/v1/nodes/{id}``.

Each query takes the first good reply (with several replicas, one may answer with an error beside a good
answer); an error reply raises :class:`FpcaApiError` with the HTTP status the body carries; no reply at all
raises ``FpcaApiError`` with status 0 and code ``unavailable``. Every query changes nothing, so a query that no
service answered (no reply within the timeout, an error made by Zenoh rather than by a service) is retried by
the client's :class:`~clients.retry.RetryPolicy`; behind a router the retry reaches a replica that is still
there. An error the service sent (404, 422, ...) is final. Subscription callbacks run on one thread of
this client (not Zenoh's), in order, so a callback may itself call :meth:`FpcaZenohClient.plan`.
"""

from __future__ import annotations

import json
import logging
import queue
import re
import threading
import time
from collections.abc import Callable, Sequence
from functools import partial
from typing import Any, TypeVar

import zenoh
from pydantic import BaseModel

from clients.errors import FpcaApiError
from clients.retry import DEFAULT_RETRY, RetryPolicy, no_answer
from clients.sampling import asking_samples
from service.schemas import (
    ClassifyResultOut,
    JobOut,
    KernelSetList,
    KernelSetRef,
    KernelSetVersionOut,
    PlanRequestIn,
    PlanResultOut,
    VersionList,
    parse_ref,
)
from service.zenoh_config import Mode, zenoh_config

log = logging.getLogger("fpca.clients.zenoh")
ROOT = "fpca/v1"
JSON = zenoh.Encoding.APPLICATION_JSON
M = TypeVar("M", bound=BaseModel)
_KEY_CHUNK = re.compile(r"^[A-Za-z0-9._-]{1,200}$")  # no wildcards, slashes or selectors in a key segment


def _chunk(value: str, what: str) -> str:
    if not _KEY_CHUNK.match(value):
        raise ValueError(f"not a {what}: {value!r}")
    return value


def _endpoints(value: str | Sequence[str]) -> list[str]:
    items = value.split(",") if isinstance(value, str) else list(value)
    return [e.strip() for e in items if e.strip()]


def _request_json(request: BaseModel | dict[str, Any]) -> bytes:
    if isinstance(request, BaseModel):
        return request.model_dump_json(by_alias=True, exclude_unset=True).encode()
    return json.dumps(request, allow_nan=False).encode()


def _nobody_answered(exc: FpcaApiError) -> bool:
    """No reply, or an error reply without the ``status`` every service error carries (Zenoh's own, e.g. a
    replica that vanished while answering)."""
    return no_answer(exc) or exc.body.status is None


class Subscription:
    """A live subscription; :meth:`close` ends it (the client's close ends them all)."""

    def __init__(self, owner: FpcaZenohClient, subscriber: zenoh.Subscriber[None], key: str) -> None:
        self._owner, self._subscriber, self.key = owner, subscriber, key

    def close(self) -> None:
        self._owner._forget(self)
        try:
            self._subscriber.undeclare()
        except Exception:  # noqa: BLE001 - the session may already be closed
            log.debug("undeclare of %s failed", self.key, exc_info=True)

    def __enter__(self) -> Subscription:
        return self

    def __exit__(self, *_exc: object) -> None:
        self.close()

    def __repr__(self) -> str:
        return f"Subscription({self.key!r})"


class FpcaZenohClient:
    """The service on Zenoh. ``connect``: the endpoint(s) of the service or of a router (a string, comma
    separated, or a list); ``mode``: ``client`` (through that endpoint only) or ``peer``; ``timeout``: seconds a
    query waits for its replies (each attempt); ``retry``: how queries nobody answered are retried. Opening in
    client mode fails at once (``unavailable``) when nothing listens."""

    def __init__(self, connect: str | Sequence[str] = "tcp/127.0.0.1:7447", mode: Mode = "client",
                 timeout: float = 5.0, *, listen: str | Sequence[str] = (), retry: RetryPolicy = DEFAULT_RETRY) -> None:
        self.endpoints = _endpoints(connect)
        self.mode = mode
        self.timeout = timeout
        self.retry = retry
        self.retried = 0  # attempts beyond the first, over the client's life (benchmarks and tests read it)
        try:
            self.session: zenoh.Session = zenoh.open(zenoh_config(mode=mode, connect=self.endpoints,
                                                                  listen=_endpoints(listen)))
        except zenoh.ZError as exc:
            raise FpcaApiError.unavailable(f"cannot open a zenoh {mode} session to {', '.join(self.endpoints)}: "
                                           f"{exc}") from None
        self._lock = threading.Lock()
        self._queriers: dict[str, zenoh.Querier] = {}
        self._subscriptions: list[Subscription] = []
        self._events: queue.Queue[Callable[[], None] | None] = queue.Queue()  # callbacks bound to their value
        self._dispatcher: threading.Thread | None = None
        self._closed = False

    # ------------------------------------------------------------------ lifecycle
    def close(self) -> None:
        """Undeclare everything and close the session (a process that exits with an open session can hang)."""
        with self._lock:
            if self._closed:
                return
            self._closed = True
            queriers, self._queriers = list(self._queriers.values()), {}
        for sub in list(self._subscriptions):
            sub.close()
        for q in queriers:
            try:
                q.undeclare()
            except Exception:  # noqa: BLE001 - closing: nothing left to tell
                log.debug("undeclare failed", exc_info=True)
        if self._dispatcher is not None:
            self._events.put(None)
            if self._dispatcher is not threading.current_thread():
                self._dispatcher.join(timeout=5.0)
        self.session.close()

    def __enter__(self) -> FpcaZenohClient:
        return self

    def __exit__(self, *_exc: object) -> None:
        self.close()

    def __repr__(self) -> str:
        return f"FpcaZenohClient({self.endpoints!r}, mode={self.mode!r})"

    # ------------------------------------------------------------------ queries
    def _querier(self, key: str) -> zenoh.Querier:
        """One declared querier per key (repeated plans skip the per-get declaration: measured faster)."""
        found = self._queriers.get(key)
        if found is not None:
            return found
        with self._lock:
            if self._closed:
                raise FpcaApiError.unavailable("this FpcaZenohClient is closed")
            found = self._queriers.get(key)
            if found is None:
                found = self.session.declare_querier(key, consolidation=zenoh.ConsolidationMode.NONE,
                                                     timeout=self.timeout)
                self._queriers[key] = found
            return found

    def _query(self, key: str, payload: bytes | None = None, *, reuse: bool = False) -> bytes:
        """The payload of the first good reply to ``key``; FpcaApiError for a service's error reply, or for none
        after the retries."""
        def attempt(k: int) -> bytes:
            self.retried += k > 0
            return self._query_once(key, payload, reuse=reuse)

        return self.retry.call(attempt, _nobody_answered)

    def _query_once(self, key: str, payload: bytes | None, *, reuse: bool) -> bytes:
        try:
            if reuse:
                replies = self._querier(key).get(payload=payload, encoding=JSON if payload is not None else None)
            else:
                replies = self.session.get(key, payload=payload, encoding=JSON if payload is not None else None,
                                           consolidation=zenoh.ConsolidationMode.NONE, timeout=self.timeout)
        except zenoh.ZError as exc:
            raise FpcaApiError.unavailable(f"zenoh query {key} failed: {exc}") from None
        error: bytes | None = None
        for reply in replies:
            if reply.ok is not None:
                return reply.ok.payload.to_bytes()
            if error is None and reply.err is not None:
                error = reply.err.payload.to_bytes()
        if error is not None:
            raise FpcaApiError.from_payload(None, error)
        raise FpcaApiError.unavailable(f"no fpca service answered {key} within {self.timeout} s over zenoh "
                                       f"({self.mode} to {', '.join(self.endpoints)})")

    def _get(self, model: type[M], key: str, payload: bytes | None = None, *, reuse: bool = False) -> M:
        return model.model_validate_json(self._query(key, payload, reuse=reuse))

    @staticmethod
    def _version_key(kind: str, ref: str) -> str:
        name, version = parse_ref(ref)
        return f"{ROOT}/{kind}/{name}/{'latest' if version is None else version}"

    def plan(self, ref: str, request: PlanRequestIn | dict[str, Any], *, samples: int | None = None,
             seed: int = 0) -> PlanResultOut:
        """Plan against ``ref`` (``name`` or ``name@version``); the same request and result as HTTP (``samples``,
        ``seed``: sampled plans beside the plan, as :meth:`clients.http.FpcaClient.plan`)."""
        body = _request_json(asking_samples(request, samples, seed))
        return self._get(PlanResultOut, self._version_key("plan", ref), body, reuse=True)

    def classify(self, ref: str, frames: Any, units: str = "rad") -> ClassifyResultOut:
        """The class of one trial (frames: n_frames x n_dof, nested lists or an array)."""
        rows = frames.tolist() if hasattr(frames, "tolist") else [list(f) for f in frames]
        body = json.dumps({"frames": rows, "units": units}, allow_nan=False).encode()
        return self._get(ClassifyResultOut, self._version_key("classify", ref), body, reuse=True)

    def kernel_sets(self) -> KernelSetList:
        return self._get(KernelSetList, f"{ROOT}/kernel-sets")

    def versions(self, name: str) -> VersionList:
        name, _ = parse_ref(name)
        return self._get(VersionList, f"{ROOT}/kernel-sets/{name}")

    def version(self, ref: str) -> KernelSetVersionOut:
        return self._get(KernelSetVersionOut, self._version_key("kernel-sets", ref))

    def blob(self, digest: str) -> bytes:
        """A kernel set's file by its digest (the bytes HTTP's kernel-set.npz download gives)."""
        return self._query(f"{ROOT}/blobs/{_chunk(digest, 'digest')}")

    def ping(self) -> float:
        """The round trip to the service in seconds (an empty query and reply)."""
        start = time.perf_counter()
        self._query(f"{ROOT}/ping", reuse=True)
        return time.perf_counter() - start

    def nodes(self) -> list[str]:
        """The ids of the live service nodes (their liveliness tokens), sorted."""
        prefix = f"{ROOT}/nodes/"
        try:
            replies = self.session.liveliness().get(f"{prefix}*", timeout=self.timeout)
        except zenoh.ZError as exc:
            raise FpcaApiError.unavailable(f"zenoh liveliness query failed: {exc}") from None
        found = {str(r.ok.key_expr).removeprefix(prefix) for r in replies if r.ok is not None}
        return sorted(found)

    # ------------------------------------------------------------------ subscriptions
    def subscribe_versions(self, name: str, callback: Callable[[KernelSetRef], None]) -> Subscription:
        """``callback(ref)`` for every new version of kernel set ``name`` (``"*"``: of every kernel set)."""
        key = f"{ROOT}/events/kernel-sets/{'*' if name == '*' else _chunk(parse_ref(name)[0], 'kernel set name')}"
        return self._subscribe(key, KernelSetRef, callback)

    def subscribe_job(self, job_id: str, callback: Callable[[JobOut], None]) -> Subscription:
        """``callback(job)`` on every change of the job (stage, progress, state) while subscribed."""
        return self._subscribe(f"{ROOT}/jobs/{_chunk(job_id, 'job id')}", JobOut, callback)

    def _subscribe(self, key: str, model: type[M], callback: Callable[[M], None]) -> Subscription:
        def on_sample(sample: zenoh.Sample) -> None:  # on zenoh's thread: parse and hand over, never block
            try:
                value = model.model_validate_json(sample.payload.to_bytes())
            except Exception:  # noqa: BLE001 - a malformed publication must not kill the subscription
                log.warning("ignoring a malformed publication on %s", sample.key_expr, exc_info=True)
                return
            self._events.put(partial(callback, value))

        with self._lock:
            if self._closed:
                raise FpcaApiError.unavailable("this FpcaZenohClient is closed")
            if self._dispatcher is None:
                self._dispatcher = threading.Thread(target=self._dispatch, name="fpca-zenoh-callbacks", daemon=True)
                self._dispatcher.start()
            sub = Subscription(self, self.session.declare_subscriber(key, on_sample), key)
            self._subscriptions.append(sub)
        return sub

    def _forget(self, sub: Subscription) -> None:
        if sub in self._subscriptions:
            self._subscriptions.remove(sub)

    def _dispatch(self) -> None:
        while True:
            deliver = self._events.get()
            if deliver is None:
                return
            try:
                deliver()
            except Exception:  # noqa: BLE001 - one failing callback must not stop the others
                log.exception("a subscription callback raised")
