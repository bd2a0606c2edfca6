"""The embedded store: SQLite (WAL) metadata plus content-addressed blob files, in one data directory.

Layout of ``home``::

    store.sqlite3           kernel-set versions, artifacts, datasets, jobs (WAL mode)
    blobs/<aa>/<sha256>     content-addressed files: kernel sets, uploaded recordings, recordings (.rrd)
    tmp/                    blobs being written (removed at start: a crash leaves nothing half-visible)

Versions are immutable: a kernel-set version (name, number) is created once, in one transaction, after its
blob is written, fsynced and renamed into place; numbers per name count up and are never reused. A blob is
named by the SHA-256 of its bytes and verified when read; a kernel set's *digest* (of its canonical
content, see :class:`fpca.kernel_set.KernelSet`) is recorded beside its blob's file hash.
"""

from __future__ import annotations

import errno
import hashlib
import json
import os
import sqlite3
import threading
import time
import uuid
from collections.abc import Iterable, Iterator
from contextlib import contextmanager
from dataclasses import dataclass
from pathlib import Path
from typing import Any

from service.faults import crash_point

SCHEMA = """
CREATE TABLE IF NOT EXISTS blobs (
    sha256 TEXT PRIMARY KEY, size INTEGER NOT NULL, kind TEXT NOT NULL, created_at TEXT NOT NULL);
CREATE TABLE IF NOT EXISTS names (name TEXT PRIMARY KEY, next_version INTEGER NOT NULL);
CREATE TABLE IF NOT EXISTS versions (
    name TEXT NOT NULL, version INTEGER NOT NULL, digest TEXT NOT NULL, blob TEXT NOT NULL REFERENCES blobs(sha256),
    created_at TEXT NOT NULL, provenance TEXT NOT NULL, summary TEXT NOT NULL,
    PRIMARY KEY (name, version));
CREATE INDEX IF NOT EXISTS versions_digest ON versions(digest);
CREATE TABLE IF NOT EXISTS artifacts (
    name TEXT NOT NULL, version INTEGER NOT NULL, kind TEXT NOT NULL, blob TEXT REFERENCES blobs(sha256),
    content TEXT, created_at TEXT NOT NULL, PRIMARY KEY (name, version, kind));
CREATE TABLE IF NOT EXISTS datasets (
    id TEXT PRIMARY KEY, created_at TEXT NOT NULL, files TEXT NOT NULL, digest TEXT NOT NULL);
CREATE TABLE IF NOT EXISTS jobs (
    id TEXT PRIMARY KEY, kind TEXT NOT NULL, name TEXT, state TEXT NOT NULL, stage TEXT NOT NULL,
    progress REAL NOT NULL, request TEXT NOT NULL, result TEXT, error TEXT, stages TEXT NOT NULL,
    created_at TEXT NOT NULL, updated_at TEXT NOT NULL);
"""
ACTIVE_STATES = ("queued", "running")


class StoreError(Exception):
    """The store cannot do what was asked (a missing blob, a digest that does not verify)."""


class StoreFull(StoreError):
    """No room to write: the disk is full or a file-size limit is reached (nothing half-written stays)."""


_FULL_ERRNOS = {errno.ENOSPC, errno.EFBIG, errno.EDQUOT}


def now() -> str:
    """UTC time as ISO 8601 with milliseconds."""
    t = time.time()
    return time.strftime("%Y-%m-%dT%H:%M:%S", time.gmtime(t)) + f".{int(t % 1 * 1000):03d}Z"


def sha256_hex(data: bytes) -> str:
    return hashlib.sha256(data).hexdigest()


def files_digest(files: Iterable[tuple[str, str]]) -> str:
    """A dataset's digest: SHA-256 over its files' (name, SHA-256) pairs, in name order."""
    return sha256_hex(json.dumps(sorted([name, sha] for name, sha in files)).encode())


@dataclass(frozen=True)
class JobLink:
    """The build job a new version comes from: its row takes ``fields`` in the version's transaction, only while
    its state is ``expect``."""

    job_id: str
    expect: str
    fields: dict[str, Any]


_JOB_FIELDS = frozenset({"state", "stage", "progress", "result", "error", "stages"})


def _update_job(db: sqlite3.Connection, job_id: str, expect: str | None, fields: dict[str, Any]) -> bool:
    """One job row's fields, within the caller's transaction; False when ``expect`` is given and not its state."""
    columns, values = [], []
    for key, value in fields.items():
        if key not in _JOB_FIELDS:
            raise KeyError(key)
        columns.append(f"{key} = ?")
        values.append(json.dumps(value) if key in {"result", "error", "stages"} else value)
    where, args = ("id = ?", [job_id]) if expect is None else ("id = ? AND state = ?", [job_id, expect])
    cur = db.execute(f"UPDATE jobs SET {', '.join([*columns, 'updated_at = ?'])} WHERE {where}",  # noqa: S608
                     (*values, now(), *args))
    return cur.rowcount == 1


@dataclass(frozen=True)
class VersionRow:
    name: str
    version: int
    digest: str
    blob: str
    created_at: str
    provenance: dict[str, Any]
    summary: dict[str, Any]


def _fsync_dir(path: Path) -> None:
    fd = os.open(path, os.O_RDONLY)
    try:
        os.fsync(fd)
    finally:
        os.close(fd)


class Store:
    """Metadata in SQLite, bytes in blob files. Safe to share between threads (one connection per thread)."""

    def __init__(self, home: str | Path) -> None:
        self.home = Path(home)
        self.blob_dir = self.home / "blobs"
        self.tmp_dir = self.home / "tmp"
        for d in (self.home, self.blob_dir, self.tmp_dir):
            d.mkdir(parents=True, exist_ok=True)
        self.db_path = self.home / "store.sqlite3"
        self._local = threading.local()
        self._write_lock = threading.Lock()
        self._rows: dict[tuple[str, int], VersionRow] = {}  # immutable versions, parsed once
        db = self._db()
        db.execute("PRAGMA journal_mode=WAL")
        db.executescript(SCHEMA)
        self.clean_tmp()

    # ------------------------------------------------------------------ connections
    def _db(self) -> sqlite3.Connection:
        db = getattr(self._local, "db", None)
        if db is None:
            db = sqlite3.connect(self.db_path, timeout=30.0, isolation_level=None, check_same_thread=True)
            db.execute("PRAGMA synchronous=FULL")
            db.execute("PRAGMA foreign_keys=ON")
            db.row_factory = sqlite3.Row
            self._local.db = db
        return db

    @contextmanager
    def transaction(self) -> Iterator[sqlite3.Connection]:
        """One write transaction (serialised within the process; SQLite serialises across processes)."""
        with self._write_lock:
            db = self._db()
            try:
                db.execute("BEGIN IMMEDIATE")
                try:
                    yield db
                except BaseException:
                    if db.in_transaction:  # SQLite may have rolled back itself (SQLITE_FULL)
                        db.execute("ROLLBACK")
                    raise
                db.execute("COMMIT")
            except sqlite3.OperationalError as exc:
                # a full disk shows as SQLITE_FULL, or as SQLITE_IOERR when the WAL cannot grow (EFBIG, ENOSPC)
                if "full" in str(exc) or "disk I/O error" in str(exc):
                    if db.in_transaction:
                        db.execute("ROLLBACK")
                    raise StoreFull(f"the store in {self.home} cannot be written: it is full or its disk failed "
                                    f"({exc}); nothing was recorded") from None
                raise

    def close(self) -> None:
        db = getattr(self._local, "db", None)
        if db is not None:
            db.close()
            self._local.db = None

    def clean_tmp(self) -> int:
        """Remove blobs a crash left half-written; returns how many."""
        removed = 0
        for f in self.tmp_dir.iterdir():
            f.unlink(missing_ok=True)
            removed += 1
        return removed

    # ------------------------------------------------------------------ blobs
    def blob_path(self, sha: str) -> Path:
        return self.blob_dir / sha[:2] / sha

    def put_blob(self, data: bytes, kind: str) -> str:
        """Store bytes under their SHA-256 (written, fsynced, renamed; once per content) -> the hash."""
        sha = sha256_hex(data)
        path = self.blob_path(sha)
        if not path.exists():
            path.parent.mkdir(exist_ok=True)
            tmp = self.tmp_dir / f"{sha}.{uuid.uuid4().hex}"
            try:
                with open(tmp, "wb") as f:
                    f.write(data)
                    f.flush()
                    os.fsync(f.fileno())
                crash_point("blob.written")
                os.chmod(tmp, 0o644)
                os.replace(tmp, path)
                crash_point("blob.renamed")
            except OSError as exc:
                tmp.unlink(missing_ok=True)
                if exc.errno in _FULL_ERRNOS:
                    raise StoreFull(f"no room for a blob of {len(data)} bytes in {self.blob_dir} ({exc.strerror}); "
                                    "nothing was written") from None
                raise
            _fsync_dir(path.parent)
        with self.transaction() as db:
            db.execute("INSERT OR IGNORE INTO blobs(sha256, size, kind, created_at) VALUES (?, ?, ?, ?)",
                       (sha, len(data), kind, now()))
        return sha

    def get_blob(self, sha: str) -> bytes:
        """The bytes of a blob, verified against its name."""
        path = self.blob_path(sha)
        try:
            data = path.read_bytes()
        except FileNotFoundError:
            raise StoreError(f"blob {sha[:12]} is missing from {self.blob_dir}") from None
        if sha256_hex(data) != sha:
            raise StoreError(f"blob {sha[:12]} is corrupt (its SHA-256 does not match its name)")
        return data

    # ------------------------------------------------------------------ kernel-set versions
    def create_version(self, name: str, digest: str, blob: str, provenance: dict[str, Any],
                       summary: dict[str, Any], job: JobLink | None = None) -> VersionRow:
        """The next version of ``name`` (1, 2, ... never reused), visible from this transaction's commit.

        ``job``: the build job that made it. Its id is recorded in the version's provenance (``"job"``) and the
        job's row takes ``job.fields`` and ``result`` (this version) in the same transaction, only if the job is
        still in ``job.expect``; otherwise nothing is written and :class:`StoreError` is raised. So a version and
        its job's ``succeeded`` are committed together or not at all."""
        created = now()
        if job is not None:
            provenance = {**provenance, "job": job.job_id}
        with self.transaction() as db:
            row = db.execute("SELECT next_version FROM names WHERE name = ?", (name,)).fetchone()
            version = int(row["next_version"]) if row else 1
            db.execute("INSERT INTO names(name, next_version) VALUES (?, ?) ON CONFLICT(name) DO UPDATE SET "
                       "next_version = excluded.next_version", (name, version + 1))
            db.execute("INSERT INTO versions(name, version, digest, blob, created_at, provenance, summary) "
                       "VALUES (?, ?, ?, ?, ?, ?, ?)",
                       (name, version, digest, blob, created, json.dumps(provenance), json.dumps(summary)))
            if job is not None:
                result = {"name": name, "version": version, "digest": digest}
                if not _update_job(db, job.job_id, job.expect, {**job.fields, "result": result}):
                    raise StoreError(f"job {job.job_id} is no longer {job.expect}: its version was not stored")
            crash_point("version.in_transaction")
        crash_point("version.committed")
        return VersionRow(name, version, digest, blob, created, provenance, summary)

    def version(self, name: str, version: int | None = None) -> VersionRow | None:
        """A version, or the latest (``version=None``); None when there is none.

        Versions never change, so a row is parsed once and kept (every plan resolves its version: the JSON of
        its summary cost ~0.6 ms a request); "latest" is one indexed lookup of the highest number."""
        db = self._db()
        if version is None:
            found = db.execute("SELECT MAX(version) FROM versions WHERE name = ?", (name,)).fetchone()[0]
            if found is None:
                return None
            version = int(found)
        cached = self._rows.get((name, version))
        if cached is not None:
            return cached
        row = db.execute("SELECT * FROM versions WHERE name = ? AND version = ?", (name, version)).fetchone()
        if row is None:
            return None
        parsed = self._rows.setdefault((name, version), _version_row(row))
        return parsed

    def versions(self, name: str) -> list[VersionRow]:
        db = self._db()
        rows = db.execute("SELECT * FROM versions WHERE name = ? ORDER BY version", (name,)).fetchall()
        return [_version_row(r) for r in rows]

    def names(self) -> list[str]:
        db = self._db()
        return [r["name"] for r in db.execute("SELECT DISTINCT name FROM versions ORDER BY name")]

    def version_by_digest(self, digest: str) -> VersionRow | None:
        db = self._db()
        row = db.execute("SELECT * FROM versions WHERE digest = ? ORDER BY name, version LIMIT 1",
                         (digest,)).fetchone()
        return _version_row(row) if row else None

    # ------------------------------------------------------------------ artifacts (attach after creation)
    def attach(self, name: str, version: int, kind: str, *, blob: str | None = None,
               content: dict[str, Any] | None = None) -> bool:
        """Attach an immutable artifact (a report, a recording) to a version; False if it already has one."""
        with self.transaction() as db:
            cur = db.execute("INSERT OR IGNORE INTO artifacts(name, version, kind, blob, content, created_at) "
                             "VALUES (?, ?, ?, ?, ?, ?)",
                             (name, version, kind, blob, None if content is None else json.dumps(content), now()))
        return cur.rowcount == 1

    def artifacts(self, name: str, version: int) -> dict[str, sqlite3.Row]:
        db = self._db()
        rows = db.execute("SELECT * FROM artifacts WHERE name = ? AND version = ?", (name, version)).fetchall()
        return {r["kind"]: r for r in rows}

    # ------------------------------------------------------------------ datasets
    def create_dataset(self, files: list[dict[str, Any]]) -> dict[str, Any]:
        digest = files_digest((f["name"], f["sha256"]) for f in files)
        dataset_id = f"ds-{digest[:16]}"
        created = now()
        with self.transaction() as db:
            db.execute("INSERT OR IGNORE INTO datasets(id, created_at, files, digest) VALUES (?, ?, ?, ?)",
                       (dataset_id, created, json.dumps(files), digest))
            crash_point("dataset.in_transaction")
        found = self.dataset(dataset_id)
        assert found is not None
        return found

    def dataset(self, dataset_id: str) -> dict[str, Any] | None:
        db = self._db()
        row = db.execute("SELECT * FROM datasets WHERE id = ?", (dataset_id,)).fetchone()
        if row is None:
            return None
        return {"id": row["id"], "created_at": row["created_at"], "files": json.loads(row["files"]),
                "digest": row["digest"]}

    def datasets(self) -> list[dict[str, Any]]:
        db = self._db()
        ids = [r["id"] for r in db.execute("SELECT id FROM datasets ORDER BY created_at, id")]
        return [d for d in (self.dataset(i) for i in ids) if d is not None]

    # ------------------------------------------------------------------ jobs
    def create_job(self, kind: str, name: str | None, request: dict[str, Any]) -> dict[str, Any]:
        job_id = uuid.uuid4().hex[:16]
        created = now()
        with self.transaction() as db:
            db.execute("INSERT INTO jobs(id, kind, name, state, stage, progress, request, stages, created_at, "
                       "updated_at) VALUES (?, ?, ?, 'queued', 'queued', 0, ?, '{}', ?, ?)",
                       (job_id, kind, name, json.dumps(request), created, created))
        job = self.job(job_id)
        assert job is not None
        return job

    def update_job(self, job_id: str, expect: str | None = None, **fields: Any) -> dict[str, Any] | None:
        """Set job fields (state, stage, progress, result, error, stages); JSON fields are serialised. With
        ``expect``, only while the job's state is ``expect`` (None when it is not: nothing written)."""
        with self.transaction() as db:
            if not _update_job(db, job_id, expect, fields):
                return None
        return self.job(job_id)

    def job(self, job_id: str) -> dict[str, Any] | None:
        db = self._db()
        row = db.execute("SELECT * FROM jobs WHERE id = ?", (job_id,)).fetchone()
        return _job_row(row) if row else None

    def job_counts(self) -> dict[str, int]:
        """How many jobs are in each state."""
        rows = self._db().execute("SELECT state, COUNT(*) FROM jobs GROUP BY state").fetchall()
        return {r[0]: int(r[1]) for r in rows}

    def jobs(self, limit: int = 100) -> list[dict[str, Any]]:
        db = self._db()
        rows = db.execute("SELECT * FROM jobs ORDER BY created_at DESC LIMIT ?", (limit,)).fetchall()
        return [_job_row(r) for r in rows]

    def active_jobs(self) -> list[dict[str, Any]]:
        """Jobs in a state that is not final (queued, running), oldest first."""
        rows = self._db().execute("SELECT * FROM jobs WHERE state IN ('queued', 'running') ORDER BY created_at, id")
        return [_job_row(r) for r in rows.fetchall()]

    def job_versions(self) -> dict[str, dict[str, Any]]:
        """``{job id: {"name", "version", "digest"}}`` of every version a build job made (its provenance's
        ``job``, written in the version's own transaction)."""
        rows = self._db().execute("SELECT name, version, digest, json_extract(provenance, '$.job') AS job "
                                  "FROM versions WHERE json_extract(provenance, '$.job') IS NOT NULL").fetchall()
        return {r["job"]: {"name": r["name"], "version": int(r["version"]), "digest": r["digest"]} for r in rows}

    # ------------------------------------------------------------------ integrity
    def check(self) -> list[str]:
        """Problems found (empty: the store is whole): SQLite's integrity check, every referenced blob present
        and matching its hash, every kernel-set version readable with the digest recorded for it."""
        from fpca.kernel_set import KernelSet

        problems: list[str] = []
        db = self._db()
        result = db.execute("PRAGMA integrity_check").fetchone()[0]
        if result != "ok":
            problems.append(f"sqlite integrity_check: {result}")
        blobs = [r["sha256"] for r in db.execute("SELECT sha256 FROM blobs")]
        versions = db.execute("SELECT name, version, digest, blob FROM versions").fetchall()
        referenced = [r["blob"] for r in db.execute("SELECT blob FROM artifacts WHERE blob IS NOT NULL")]
        for sha in set(blobs) | {v["blob"] for v in versions} | set(referenced):
            try:
                self.get_blob(sha)
            except StoreError as exc:
                problems.append(str(exc))
        for v in versions:
            try:
                digest = KernelSet.from_bytes(self.get_blob(v["blob"]), source=f"{v['name']}@{v['version']}").digest
            except Exception as exc:  # noqa: BLE001 - every failure is a finding here
                problems.append(f"{v['name']}@{v['version']}: cannot be read ({exc})")
                continue
            if digest != v["digest"]:
                problems.append(f"{v['name']}@{v['version']}: digest {digest[:12]} != recorded {v['digest'][:12]}")
        leftovers = list(self.tmp_dir.iterdir())
        if leftovers:
            problems.append(f"{len(leftovers)} half-written blob(s) in {self.tmp_dir}")
        return problems

    # ------------------------------------------------------------------ replication (mirrors)
    def insert_version(self, name: str, version: int, digest: str, blob: str, provenance: dict[str, Any],
                       summary: dict[str, Any], created_at: str) -> bool:
        """A version the primary numbered, copied as it is (a mirror's store); False if it was already here.

        Raises StoreError when ``name@version`` is here with another digest (versions never change: that would be
        two primaries, or a store copied between them) or when the blob is not stored yet."""
        with self.transaction() as db:
            found = db.execute("SELECT digest FROM versions WHERE name = ? AND version = ?", (name, version)).fetchone()
            if found is not None:
                if found["digest"] != digest:
                    raise StoreError(f"{name}@{version} is here with digest {found['digest'][:12]}, the primary "
                                     f"announced {digest[:12]}: versions never change")
                return False
            if db.execute("SELECT 1 FROM blobs WHERE sha256 = ?", (blob,)).fetchone() is None:
                raise StoreError(f"blob {blob[:12]} of {name}@{version} is not stored")
            db.execute("INSERT INTO names(name, next_version) VALUES (?, ?) ON CONFLICT(name) DO UPDATE SET "
                       "next_version = MAX(next_version, excluded.next_version)", (name, version + 1))
            db.execute("INSERT INTO versions(name, version, digest, blob, created_at, provenance, summary) "
                       "VALUES (?, ?, ?, ?, ?, ?, ?)",
                       (name, version, digest, blob, created_at, json.dumps(provenance), json.dumps(summary)))
            crash_point("mirror.in_transaction")
        return True

    def version_refs(self) -> list[tuple[str, int, str]]:
        """Every (name, version, digest) held, in name and version order."""
        rows = self._db().execute("SELECT name, version, digest FROM versions ORDER BY name, version").fetchall()
        return [(r["name"], int(r["version"]), r["digest"]) for r in rows]


def check_store(home: str | Path) -> list[str]:
    """``fpca store check``: the problems of the store in ``home`` (see :meth:`Store.check`)."""
    store = Store(home)
    try:
        return store.check()
    finally:
        store.close()


def _version_row(row: sqlite3.Row) -> VersionRow:
    return VersionRow(row["name"], int(row["version"]), row["digest"], row["blob"], row["created_at"],
                      json.loads(row["provenance"]), json.loads(row["summary"]))


def _job_row(row: sqlite3.Row) -> dict[str, Any]:
    return {"id": row["id"], "kind": row["kind"], "name": row["name"], "state": row["state"], "stage": row["stage"],
            "progress": float(row["progress"]), "request": json.loads(row["request"]),
            "result": json.loads(row["result"]) if row["result"] else None,
            "error": json.loads(row["error"]) if row["error"] else None, "stages": json.loads(row["stages"]),
            "created_at": row["created_at"], "updated_at": row["updated_at"]}
