"""Kernel sets: resolve ``name@version``, list, show, download, and store new versions (blob first, then one
transaction, then the ``version`` event)."""

from __future__ import annotations

import json
import threading
from typing import Any

from fpca.kernel_set import KernelSet
from fpca.motion_kernels import POOLED
from service.core.errors import ServiceError, from_store_error, invalid, not_found
from service.core.events import Events
from service.core.models import Models
from service.core.wire import ref_of
from service.schemas import (
    KERNEL_SET_NAME_RE,
    NAME_RE,
    ClassSummary,
    KernelSetList,
    KernelSetSummary,
    KernelSetVersionOut,
    VersionList,
)
from service.store import Store, StoreError, VersionRow

MAX_VERSION = 2**63  # beyond SQLite's integers (a Zenoh key has no length limit): no such version


def check_kernel_set_name(name: str) -> None:
    """422 naming ``name`` unless it is a name a new kernel set may have (``[a-z0-9][a-z0-9._-]{0,63}``: never
    ``.`` or ``..``). Names stored before the rule stay readable (:meth:`KernelSets.resolve` reads
    ``[A-Za-z0-9._-]{1,100}``)."""
    if not KERNEL_SET_NAME_RE.fullmatch(name):
        raise invalid(f"kernel set names are 1 to 64 characters of a-z, 0-9, '.', '_', '-', starting with a "
                      f"letter or digit; got {name[:80]!r}", field="name")


class KernelSets:
    """The versions of one store, with their loaded kernels in ``models``.

    Rows of numbered versions are immutable and kept once read; the latest row of a name is kept until this
    process stores or copies a new version of it (:meth:`added`), so a plan of ``latest`` reads no SQL."""

    def __init__(self, store: Store, models: Models, events: Events) -> None:
        self.store = store
        self.models = models
        self.events = events
        self._lock = threading.Lock()
        self._rows: dict[tuple[str, int | None], VersionRow] = {}

    # ------------------------------------------------------------------ lookups
    def resolve(self, name: str, version: str | int | None = None) -> VersionRow:
        """The version row of ``name`` at ``version`` (a number, ``"latest"`` or None for the latest)."""
        number = self._number(name, version)
        found = self._rows.get((name, number))
        if found is not None:
            return found
        row = self.store.version(name, number)
        if row is None:
            if number is not None and self.store.version(name) is not None:
                raise not_found(f"kernel set {name!r} has no version {number}", field="version")
            known = ", ".join(self.store.names()) or "none yet"
            raise not_found(f"no kernel set named {name!r} (known: {known})", field="name")
        with self._lock:
            self._rows[(name, number)] = row
        return row

    @staticmethod
    def _number(name: str, version: str | int | None) -> int | None:
        if not NAME_RE.match(name):
            raise invalid(f"kernel set names match [A-Za-z0-9._-]+, got {name!r}", field="name")
        if version is None or version == "latest":
            return None
        if isinstance(version, int) or (version.isascii() and version.isdigit()):
            number = int(version)
            if number >= MAX_VERSION:
                raise not_found(f"kernel set {name!r} has no version {str(version)[:20]}...", field="version")
            return number
        raise invalid(f"version must be a number or 'latest', got {version!r}", field="version")

    def added(self, row: VersionRow) -> None:
        """A version of ``row.name`` was stored or copied here: ``latest`` is read again."""
        with self._lock:
            self._rows.pop((row.name, None), None)

    def kernel_set_of(self, row: VersionRow) -> KernelSet:
        """The kernels of a version, loaded from the store once (its digest checked)."""
        def load() -> KernelSet:
            try:
                data = self.store.get_blob(row.blob)
            except StoreError as exc:  # refused, never served: the other versions keep working
                raise ServiceError(500, "corrupt", f"{row.name}@{row.version} cannot be served from this replica's "
                                                   f"store: {exc}; `fpca store check` lists the damage",
                                   field="version") from None
            ks = KernelSet.from_bytes(data, source=f"{row.name}@{row.version}")
            if ks.digest != row.digest:
                raise ServiceError(500, "corrupt", f"{row.name}@{row.version}: stored kernels do not match their "
                                                    f"digest {row.digest[:12]}")
            return ks

        return self.models.kernel_set(row.digest, load)

    def list_all(self) -> KernelSetList:
        out = []
        for name in self.store.names():
            versions = self.store.versions(name)
            out.append(KernelSetSummary(name=name, latest=ref_of(versions[-1]), n_versions=len(versions),
                                        created_at=versions[0].created_at))
        return KernelSetList(kernel_sets=out)

    def versions(self, name: str) -> VersionList:
        self.resolve(name)
        return VersionList(name=name, versions=[ref_of(v) for v in self.store.versions(name)])

    def show(self, name: str, version: str | int | None = None) -> KernelSetVersionOut:
        row = self.resolve(name, version)
        artifacts = self.store.artifacts(row.name, row.version)
        report = artifacts.get("report")
        summary = row.summary
        classes = [ClassSummary(label=label, n_trials=c["n_trials"], n_postures=c["n_postures"],
                                n_harmonics=c["n_harmonics"], duration_s=c["duration_s"])
                   for label, c in summary["classes"].items() if label != POOLED]  # the plannable classes
        return KernelSetVersionOut(name=row.name, version=row.version, digest=row.digest, created_at=row.created_at,
                                   classes=classes, dof_names=summary["dof_names"], units=summary["units"],
                                   provenance=row.provenance,
                                   report=json.loads(report["content"]) if report is not None else None,
                                   artifacts=sorted(k for k in artifacts if k != "report"))

    def blob(self, name: str, version: str | int | None = None) -> tuple[VersionRow, bytes]:
        """(row, the kernel-set file) of a version; a corrupt blob is refused, never sent."""
        row = self.resolve(name, version)
        try:
            return row, self.store.get_blob(row.blob)
        except StoreError as exc:
            raise from_store_error(exc) from None

    def artifact(self, name: str, version: str | int | None, kind: str) -> bytes:
        """An attached artifact of a version (``analysis.rrd``); 404 until it is attached."""
        row = self.resolve(name, version)
        found = self.store.artifacts(row.name, row.version).get(kind)
        if found is None or found["blob"] is None:
            options = row.provenance.get("options") if isinstance(row.provenance, dict) else None
            if isinstance(options, dict) and options.get("report") is False:  # never coming: say why
                raise not_found(f"{row.name}@{row.version} has no {kind}: it was built with \"report\": false "
                                "(build again without it for the analysis report and its recording)",
                                field="artifact")
            raise not_found(f"{row.name}@{row.version} has no {kind} yet: the analysis report and its recording "
                            "attach after the version (GET /v1/jobs shows the report job)", field="artifact")
        return self.store.get_blob(found["blob"])

    # ------------------------------------------------------------------ new versions
    def create(self, name: str, kernel_set: KernelSet, provenance: dict[str, Any]) -> VersionRow:
        """Store ``kernel_set`` as a new version of ``name`` and announce it."""
        row = self.store_version(name, kernel_set.to_bytes(), kernel_set.digest, kernel_set.summary(), provenance)
        self.models.kernel_set(row.digest, lambda: kernel_set)
        return row

    def store_version(self, name: str, data: bytes, digest: str, summary: dict[str, Any],
                      provenance: dict[str, Any]) -> VersionRow:
        """Store a serialised kernel set (``KernelSet.to_bytes``) as a new version and announce it, without
        parsing it here: a build worker sends it ready, and the digest is checked when the version is first
        loaded (:meth:`kernel_set_of`), so a build's end holds the GIL for a file write, not for a 1.6 MB parse."""
        check_kernel_set_name(name)
        blob = self.store.put_blob(data, "kernel-set")
        row = self.store.create_version(name, digest, blob, provenance, summary)
        self.announce(row)
        return row

    def announce(self, row: VersionRow) -> None:
        """A version is here (stored, or copied from the primary): forget the cached latest, tell subscribers."""
        self.added(row)
        self.events.publish("version", ref_of(row).model_dump())
