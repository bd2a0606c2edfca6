"""Mirrors: copy every kernel-set version the primary creates, by digest over Zenoh, verified, numbered as there.

A mirror (``FPCA_ROLE=mirror``, with ``FPCA_REPLICATION_KEY``) subscribes to the version announcements
``fpca/v1/events/kernel-sets/*`` (``{"name", "version", "digest"}``, signed in the attachment: :mod:`.trust`).
For each version it lacks it asks the version's metadata (``fpca/v1/kernel-sets/{name}/{version}``: digest,
provenance, creation time) and takes the reply the primary signed, then asks ``fpca/v1/blobs/{digest}`` (any
replica that holds it answers), checks that the bytes read as a kernel set with exactly that digest, stores the
blob and inserts the version under the primary's number. Versions are immutable and content-addressed, so there
is nothing to reconcile: a version is either here, whole, or not here.

Whom it believes: only what the primary signed. An announcement signed by the primary names the primary's node
id, and the metadata must be signed by that same node; an announcement a mirror signed (its re-announcement of a
copy) only prompts the question to the primary; an unsigned or wrongly signed announcement or reply is ignored,
logged (at most one line a second) and counted (``fpca_replication_rejected_total``). So a Zenoh client without
the key can announce ``default@2`` and serve its own metadata and blob, and nothing happens: the primary's
``default@2`` is copied when it comes.

On start, and every ``CATCH_UP_INTERVAL_S`` after (announcements sent while the mirror was down or cut off are
not replayed by Zenoh), it asks the primary for its versions (``fpca/v1/kernel-sets`` and
``fpca/v1/kernel-sets/{name}``, signed replies) and fetches what it lacks. A mirror re-announces what it copied
(signed as a mirror), so a robot subscribed to announcements learns that this replica now answers for the
version too. Replicas never write each other's stores; only the primary numbers versions
(:meth:`service.core.kernel_sets.KernelSets.store_version`).
"""

from __future__ import annotations

import logging
import queue
import threading
import time
from collections.abc import Callable
from dataclasses import dataclass

import zenoh

from fpca.errors import FpcaError
from fpca.kernel_set import KernelSet
from service.core.kernel_sets import KernelSets
from service.faults import crash_point
from service.schemas import KernelSetList, KernelSetRef, KernelSetVersionOut, VersionList
from service.store import StoreError
from service.zenoh.trust import Signatures, Signer, Untrusted

log = logging.getLogger("fpca.replication")
ROOT = "fpca/v1"
QUERY_TIMEOUT_S = 10.0
CATCH_UP_INTERVAL_S = 30.0
RETRY_DELAY_S = 1.0
REJECT_LOG_INTERVAL_S = 1.0  # at most one warning a second about rejected messages (the rest are counted)


class ReplicationError(Exception):
    """A version could not be copied now (the primary did not describe it, or no replica sent its bytes)."""


@dataclass(frozen=True)
class Wanted:
    """A version to copy: ``digest`` and ``primary`` (the node that signed it) when the primary said so, None when
    only a mirror's announcement or a list pointed at it (the primary's metadata then decides)."""

    name: str
    version: int
    digest: str | None = None
    primary: str | None = None


class Replicator:
    """The mirror's copier: one thread works through announced and discovered versions, in order."""

    def __init__(self, kernel_sets: KernelSets, session: zenoh.Session, signatures: Signatures, *,
                 rejected: Callable[[str], None] | None = None) -> None:
        self.kernel_sets = kernel_sets
        self.store = kernel_sets.store
        self.session = session
        self.signatures = signatures
        self._count_rejected = rejected
        self._todo: queue.Queue[Wanted | None] = queue.Queue()
        self._stop = threading.Event()
        self._subscriber: zenoh.Subscriber[None] | None = None
        self._thread: threading.Thread | None = None
        self._log_lock = threading.Lock()
        self._next_reject_log = 0.0
        self._unlogged = 0
        self.primary: str | None = None  # the node id of the last primary-signed message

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

    # ------------------------------------------------------------------ whom to believe
    def _reject(self, message: str, what: str) -> None:
        """Ignore a message: count it (``message``: announcement | reply) and log it, at most once a second."""
        now = time.monotonic()
        with self._log_lock:
            if now < self._next_reject_log:
                self._unlogged += 1
                say = None
            else:
                say, self._unlogged = self._unlogged, 0
                self._next_reject_log = now + REJECT_LOG_INTERVAL_S
        if self._count_rejected is not None:
            self._count_rejected(message)
        if say is not None:
            more = f" ({say} more rejected since the last warning)" if say else ""
            log.warning("replication: ignoring %s%s", what, more)

    def _primary_said(self, signer: Signer) -> None:
        if signer.node != self.primary:
            if self.primary is not None:
                log.info("replication: the primary is now node %s (was %s)", signer.node, self.primary)
            self.primary = signer.node

    # ------------------------------------------------------------------ work
    def _on_announcement(self, sample: zenoh.Sample) -> None:  # on Zenoh's thread: check, queue, return
        key = str(sample.key_expr)
        try:
            ref = KernelSetRef.model_validate_json(sample.payload.to_bytes())
        except ValueError:
            self._reject("announcement", f"a malformed version announcement on {key}")
            return
        if ref.version is None:
            self._reject("announcement", f"an announcement without a version number on {key}")
            return
        attachment = sample.attachment.to_bytes() if sample.attachment is not None else None
        try:
            signer = self.signatures.check_announcement(attachment, ref.name, ref.version, ref.digest)
        except Untrusted as exc:
            self._reject("announcement", f"the announcement of {ref.name}@{ref.version} on {key}: {exc}")
            return
        if signer.node == self.signatures.node:
            return  # this mirror's own re-announcement
        if signer.role == "primary":
            self._primary_said(signer)
            self._todo.put(Wanted(ref.name, ref.version, ref.digest, signer.node))
        else:  # a mirror copied it: ask the primary
            self._todo.put(Wanted(ref.name, ref.version))

    def _run(self) -> None:
        self._catch_up_quietly()
        while not self._stop.is_set():
            try:
                wanted = self._todo.get(timeout=CATCH_UP_INTERVAL_S)
            except queue.Empty:
                self._catch_up_quietly()
                continue
            if wanted is None:
                return
            try:
                self.copy(wanted)
            except ReplicationError as exc:
                log.warning("cannot copy %s@%s yet: %s (the next catch-up retries)", wanted.name, wanted.version,
                            exc)
                self._stop.wait(RETRY_DELAY_S)
            except Exception:  # noqa: BLE001 - the copier must outlive one bad version
                log.exception("copying %s@%s failed", wanted.name, wanted.version)

    def _catch_up_quietly(self) -> None:
        try:
            self.catch_up()
        except Exception:  # noqa: BLE001 - retried at the next interval
            log.exception("catching up failed")

    def catch_up(self) -> int:
        """Copy every version the primary lists and this mirror lacks; returns how many were copied."""
        have = {(name, version) for name, version, _ in self.store.version_refs()}
        copied = 0
        for wanted in self.remote_versions():
            if (wanted.name, wanted.version) in have or self._stop.is_set():
                continue
            try:
                copied += self.copy(wanted)
            except ReplicationError as exc:
                log.warning("catch-up: cannot copy %s@%s: %s", wanted.name, wanted.version, exc)
        if copied:
            log.info("caught up: %d version(s) copied", copied)
        return copied

    def remote_versions(self) -> list[Wanted]:
        """The versions the primary lists (signed replies; several when the primary answered twice), by name and
        number."""
        names: set[str] = set()
        for payload, _ in self._primary_replies(f"{ROOT}/kernel-sets"):
            try:
                names |= {k.name for k in KernelSetList.model_validate_json(payload).kernel_sets}
            except ValueError as exc:
                log.warning("replication: the primary's list of kernel sets does not parse: %s", exc)
        found: dict[tuple[str, int], Wanted] = {}
        for name in sorted(names):
            for payload, signer in self._primary_replies(f"{ROOT}/kernel-sets/{name}"):
                try:
                    refs = VersionList.model_validate_json(payload).versions
                except ValueError as exc:
                    log.warning("replication: the primary's versions of %s do not parse: %s", name, exc)
                    continue
                for ref in refs:
                    if ref.version is not None and ref.name == name:  # a stored version always has its number
                        found.setdefault((ref.name, ref.version), Wanted(ref.name, ref.version, ref.digest,
                                                                         signer.node))
        return [found[k] for k in sorted(found)]

    def copy(self, wanted: Wanted) -> int:
        """Copy one version (1) unless it is here already (0). ReplicationError when the primary does not describe
        it or no replica can give its bytes."""
        name, version = wanted.name, wanted.version
        row = self.store.version(name, version)
        if row is not None:
            if wanted.digest is not None and row.digest != wanted.digest:
                log.error("%s@%s: the primary announced digest %s, this mirror holds %s; keeping the held one "
                          "(versions never change)", name, version, wanted.digest[:12], row.digest[:12])
            return 0
        meta = self._metadata(wanted)
        kernel_set, data = self._fetch_kernel_set(meta.digest)
        blob = self.store.put_blob(data, "kernel-set")
        crash_point("mirror.blob_stored")
        try:
            inserted = self.store.insert_version(name, version, meta.digest, blob, meta.provenance,
                                                 kernel_set.summary(), meta.created_at)
        except StoreError as exc:
            raise ReplicationError(str(exc)) from None
        if not inserted:
            return 0
        self.kernel_sets.models.kernel_set(meta.digest, lambda: kernel_set)
        row = self.store.version(name, version)
        assert row is not None
        log.info("copied %s@%s (digest %s)", name, version, meta.digest[:12])
        self.kernel_sets.announce(row)
        return 1

    # ------------------------------------------------------------------ queries to the other replicas
    def _replies(self, key: str) -> list[zenoh.Sample]:
        """Every good reply from the other replicas (never this one's own queryables)."""
        try:
            replies = self.session.get(key, target=zenoh.QueryTarget.ALL,
                                       consolidation=zenoh.ConsolidationMode.NONE, timeout=QUERY_TIMEOUT_S,
                                       allowed_destination=zenoh.Locality.REMOTE)
            return [r.ok for r in replies if r.ok is not None]
        except zenoh.ZError as exc:
            raise ReplicationError(f"zenoh query {key} failed: {exc}") from None

    def _primary_replies(self, key: str) -> list[tuple[bytes, Signer]]:
        """The payloads of the replies to ``key`` that the primary signed; a mirror's are skipped, the others
        rejected."""
        out = []
        for sample in self._replies(key):
            payload = sample.payload.to_bytes()
            attachment = sample.attachment.to_bytes() if sample.attachment is not None else None
            try:
                signer = self.signatures.check_reply(attachment, key, payload)
            except Untrusted as exc:
                self._reject("reply", f"a reply to {key}: {exc}")
                continue
            if signer.role == "primary":
                self._primary_said(signer)
                out.append((payload, signer))
        return out

    def _fetch_kernel_set(self, digest: str) -> tuple[KernelSet, bytes]:
        """The first reply to ``fpca/v1/blobs/{digest}`` whose bytes are a kernel set of exactly that digest."""
        replies = [sample.payload.to_bytes() for sample in self._replies(f"{ROOT}/blobs/{digest}")]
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

    def _metadata(self, wanted: Wanted) -> KernelSetVersionOut:
        """The version's metadata as the primary signed it (by the announcing node, when the primary announced)."""
        key = f"{ROOT}/kernel-sets/{wanted.name}/{wanted.version}"
        for payload, signer in self._primary_replies(key):
            if wanted.primary is not None and signer.node != wanted.primary:
                log.warning("%s: described by primary node %s, announced by %s: skipped", key, signer.node,
                            wanted.primary)
                continue
            try:
                meta = KernelSetVersionOut.model_validate_json(payload)
            except ValueError as exc:
                log.warning("%s: the primary's metadata does not parse: %s", key, exc)
                continue
            if (meta.name, meta.version) != (wanted.name, wanted.version):
                log.warning("%s: the primary described %s@%s instead: skipped", key, meta.name, meta.version)
                continue
            if wanted.digest is not None and meta.digest != wanted.digest:
                log.warning("%s: the primary describes digest %s, announced %s: skipped", key, meta.digest[:12],
                            wanted.digest[:12])
                continue
            return meta
        raise ReplicationError(f"the primary did not describe {wanted.name}@{wanted.version} (no reply it signed"
                               + (f" with digest {wanted.digest[:12]})" if wanted.digest else ")"))
