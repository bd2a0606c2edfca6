"""Mirrors: copy every kernel-set version the primary creates, by digest over Zenoh, verified, numbered as there.

A mirror (``FPCA_ROLE=mirror``) subscribes to the version announcements ``fpca/v1/events/kernel-sets/*``
(``{"name", "version", "digest"}``); for each version it lacks it asks ``fpca/v1/blobs/{digest}`` (any replica
that holds it answers), checks that the bytes read as a kernel set with exactly that digest, asks the version's
metadata (``fpca/v1/kernel-sets/{name}/{version}``: provenance, creation time), stores the blob and inserts the
version under the primary's number. Versions are immutable and content-addressed, so there is nothing to
reconcile: a version is either here, whole, or not here.

On start, and every ``CATCH_UP_INTERVAL_S`` after (announcements sent while the mirror was down or cut off are
not replayed by Zenoh), it asks every other replica for its versions (``fpca/v1/kernel-sets`` and
``fpca/v1/kernel-sets/{name}``) and fetches what it lacks. A mirror re-announces what it copied, so a robot
subscribed to announcements learns that this replica now answers for the version too. Replicas never write
each other's stores; only the primary numbers versions (:meth:`service.core.kernel_sets.KernelSets.store_version`).
"""

from __future__ import annotations

import logging
import queue
import threading

import zenoh

from fpca.errors import FpcaError
from fpca.kernel_set import KernelSet
from service.core.kernel_sets import KernelSets
from service.schemas import KernelSetList, KernelSetRef, KernelSetVersionOut, VersionList
from service.store import StoreError

log = logging.getLogger("fpca.replication")
ROOT = "fpca/v1"
QUERY_TIMEOUT_S = 10.0
CATCH_UP_INTERVAL_S = 30.0
RETRY_DELAY_S = 1.0


class ReplicationError(Exception):
    """A version could not be copied now (no replica answered, or none with bytes of that digest)."""


class Replicator:
    """The mirror's copier: one thread works through announced and discovered versions, in order."""

    def __init__(self, kernel_sets: KernelSets, session: zenoh.Session) -> None:
        self.kernel_sets = kernel_sets
        self.store = kernel_sets.store
        self.session = session
        self._todo: queue.Queue[KernelSetRef | None] = queue.Queue()
        self._stop = threading.Event()
        self._subscriber: zenoh.Subscriber[None] | None = None
        self._thread: threading.Thread | None = None
        self.copied = 0

    def start(self) -> None:
        self._subscriber = self.session.declare_subscriber(f"{ROOT}/events/kernel-sets/*", self._on_announcement)
        self._thread = threading.Thread(target=self._run, name="fpca-replication", daemon=True)
        self._thread.start()

    def close(self) -> None:
        self._stop.set()
        self._todo.put(None)
        if self._subscriber is not None:
            try:
                self._subscriber.undeclare()
            except Exception:  # noqa: BLE001 - closing: the session may be gone
                log.debug("undeclare failed", exc_info=True)
        if self._thread is not None:
            self._thread.join(timeout=QUERY_TIMEOUT_S + 5)

    # ------------------------------------------------------------------ work
    def _on_announcement(self, sample: zenoh.Sample) -> None:  # on Zenoh's thread: parse, queue, return
        try:
            self._todo.put(KernelSetRef.model_validate_json(sample.payload.to_bytes()))
        except ValueError:
            log.warning("ignoring a malformed version announcement on %s", sample.key_expr)

    def _run(self) -> None:
        self._catch_up_quietly()
        while not self._stop.is_set():
            try:
                ref = self._todo.get(timeout=CATCH_UP_INTERVAL_S)
            except queue.Empty:
                self._catch_up_quietly()
                continue
            if ref is None:
                return
            try:
                self.copy(ref)
            except ReplicationError as exc:
                log.warning("cannot copy %s@%s yet: %s (the next catch-up retries)", ref.name, ref.version, exc)
                self._stop.wait(RETRY_DELAY_S)
            except Exception:  # noqa: BLE001 - the copier must outlive one bad version
                log.exception("copying %s@%s failed", ref.name, ref.version)

    def _catch_up_quietly(self) -> None:
        try:
            self.catch_up()
        except Exception:  # noqa: BLE001 - retried at the next interval
            log.exception("catching up failed")

    def catch_up(self) -> int:
        """Copy every version another replica holds and this one lacks; returns how many were copied."""
        have = {(name, version) for name, version, _ in self.store.version_refs()}
        copied = 0
        for ref in self.remote_versions():
            if (ref.name, ref.version) in have or self._stop.is_set():
                continue
            try:
                copied += self.copy(ref)
            except ReplicationError as exc:
                log.warning("catch-up: cannot copy %s@%s: %s", ref.name, ref.version, exc)
        if copied:
            log.info("caught up: %d version(s) copied", copied)
        return copied

    def remote_versions(self) -> list[KernelSetRef]:
        """The union of the versions the other replicas list, by name and number."""
        names: set[str] = set()
        for payload in self._replies(f"{ROOT}/kernel-sets"):
            names |= {k.name for k in KernelSetList.model_validate_json(payload).kernel_sets}
        found: dict[tuple[str, int], KernelSetRef] = {}
        for name in sorted(names):
            for payload in self._replies(f"{ROOT}/kernel-sets/{name}"):
                for ref in VersionList.model_validate_json(payload).versions:
                    if ref.version is not None:  # a stored version always has its number
                        found.setdefault((ref.name, ref.version), ref)
        return [found[k] for k in sorted(found)]

    def copy(self, ref: KernelSetRef) -> int:
        """Copy one version (1) unless it is here already (0). ReplicationError when no replica can give it."""
        if ref.version is None:
            raise ReplicationError(f"{ref.name}: an announcement without a version number")
        row = self.store.version(ref.name, ref.version)
        if row is not None:
            if row.digest != ref.digest:
                log.error("%s@%s: announced with digest %s, held with %s; keeping the held one (versions never "
                          "change)", ref.name, ref.version, ref.digest[:12], row.digest[:12])
            return 0
        kernel_set, data = self._fetch_kernel_set(ref.digest)
        meta = self._metadata(ref)
        blob = self.store.put_blob(data, "kernel-set")
        try:
            inserted = self.store.insert_version(ref.name, ref.version, ref.digest, blob, meta.provenance,
                                                 kernel_set.summary(), meta.created_at)
        except StoreError as exc:
            raise ReplicationError(str(exc)) from None
        if not inserted:
            return 0
        self.kernel_sets.models.kernel_set(ref.digest, lambda: kernel_set)
        row = self.store.version(ref.name, ref.version)
        assert row is not None
        self.copied += 1
        log.info("copied %s@%s (digest %s)", ref.name, ref.version, ref.digest[:12])
        self.kernel_sets.announce(row)
        return 1

    # ------------------------------------------------------------------ queries to the other replicas
    def _replies(self, key: str, target: zenoh.QueryTarget | None = None) -> list[bytes]:
        """The payloads of every good reply from the other replicas (never this one's own queryables)."""
        try:
            replies = self.session.get(key, target=target or zenoh.QueryTarget.ALL,
                                       consolidation=zenoh.ConsolidationMode.NONE, timeout=QUERY_TIMEOUT_S,
                                       allowed_destination=zenoh.Locality.REMOTE)
            return [r.ok.payload.to_bytes() for r in replies if r.ok is not None]
        except zenoh.ZError as exc:
            raise ReplicationError(f"zenoh query {key} failed: {exc}") from None

    def _fetch_kernel_set(self, digest: str) -> tuple[KernelSet, bytes]:
        """The first reply to ``fpca/v1/blobs/{digest}`` whose bytes are a kernel set of exactly that digest."""
        replies = self._replies(f"{ROOT}/blobs/{digest}")
        for data in replies:
            try:
                kernel_set = KernelSet.from_bytes(data, source=f"blob {digest[:12]} from a replica")
            except FpcaError as exc:
                log.warning("a replica sent bytes for %s that are not a kernel set: %s", digest[:12], exc)
                continue
            if kernel_set.digest == digest:
                return kernel_set, data
            log.warning("a replica sent a kernel set of digest %s for %s: refused", kernel_set.digest[:12],
                        digest[:12])
        raise ReplicationError(f"no replica sent a kernel set of digest {digest[:12]} ({len(replies)} replies)")

    def _metadata(self, ref: KernelSetRef) -> KernelSetVersionOut:
        for payload in self._replies(f"{ROOT}/kernel-sets/{ref.name}/{ref.version}"):
            meta = KernelSetVersionOut.model_validate_json(payload)
            if meta.digest == ref.digest:
                return meta
        raise ReplicationError(f"no replica described {ref.name}@{ref.version} with digest {ref.digest[:12]}")

