"""Ingest datasets and their trials in the store's SQLite database (tables of their own, the store's connection
and write transaction).

    ingest_datasets  name, created_at, sealed_at, id (ds-...), digest
    ingest_trials    (dataset, trial): state receiving | complete | incomplete, the start document, n_frames,
                     started_at, ended_at, reason, classification
    ingest_frames    (dataset, trial, first_seq): n frames as little-endian float64, frame after frame

Frames arrive in batches (one row per batch, written with others in one transaction); a trial becomes part of
its dataset at ``end``: its last frames and its ``complete`` state in one transaction. A trial whose stream
stops keeps what arrived and reads ``incomplete``. Sealing freezes a dataset (no new trials) and names it by
the SHA-256 of its complete trials, like an upload.
"""

from __future__ import annotations

import hashlib
import json
import sqlite3
from collections.abc import Iterable
from dataclasses import dataclass
from typing import Any

import numpy as np

from service.faults import crash_point
from service.store import Store, files_digest, now

SCHEMA = """
CREATE TABLE IF NOT EXISTS ingest_datasets (
    name TEXT PRIMARY KEY, created_at TEXT NOT NULL, sealed_at TEXT, id TEXT UNIQUE, digest TEXT);
CREATE TABLE IF NOT EXISTS ingest_trials (
    dataset TEXT NOT NULL REFERENCES ingest_datasets(name), trial TEXT NOT NULL, state TEXT NOT NULL,
    start TEXT NOT NULL, n_frames INTEGER NOT NULL, started_at TEXT NOT NULL, ended_at TEXT, reason TEXT,
    classification TEXT, PRIMARY KEY (dataset, trial));
CREATE TABLE IF NOT EXISTS ingest_frames (
    dataset TEXT NOT NULL, trial TEXT NOT NULL, first_seq INTEGER NOT NULL, n INTEGER NOT NULL,
    data BLOB NOT NULL, PRIMARY KEY (dataset, trial, first_seq));
"""


class TrialConflict(Exception):
    """A start on a trial key already used, or on a sealed dataset."""


class SealConflict(Exception):
    """A seal that cannot be made: the same complete trials (hence the same id) as another sealed dataset."""


@dataclass(frozen=True)
class Batch:
    """Frames of one trial to append: ``frames`` (n, n_dof) float64, the first at ``first_seq``."""

    dataset: str
    trial: str
    first_seq: int
    frames: np.ndarray


@dataclass(frozen=True)
class TrialRow:
    dataset: str
    trial: str
    state: str
    start: dict[str, Any]
    n_frames: int
    started_at: str
    ended_at: str | None
    reason: str | None
    classification: dict[str, Any] | None


class IngestStore:
    """The ingest tables over one :class:`~service.store.Store`."""

    def __init__(self, store: Store) -> None:
        self.store = store
        with store.transaction() as db:
            for statement in SCHEMA.split(";"):
                if statement.strip():
                    db.execute(statement)

    def _db(self) -> sqlite3.Connection:
        return self.store._db()  # the store's per-thread connection (reads need no transaction in WAL mode)

    # ------------------------------------------------------------------ writes
    def begin_trial(self, dataset: str, trial: str, start: dict[str, Any]) -> None:
        """Record a new trial as ``receiving`` (its dataset created on first use); TrialConflict when the key
        was used before or the dataset is sealed."""
        created = now()
        with self.store.transaction() as db:
            row = db.execute("SELECT sealed_at FROM ingest_datasets WHERE name = ?", (dataset,)).fetchone()
            if row is None:
                db.execute("INSERT INTO ingest_datasets(name, created_at) VALUES (?, ?)", (dataset, created))
            elif row["sealed_at"] is not None:
                raise TrialConflict(f"dataset {dataset!r} is sealed: it takes no new trials")
            old = db.execute("SELECT state FROM ingest_trials WHERE dataset = ? AND trial = ?",
                             (dataset, trial)).fetchone()
            if old is not None:
                raise TrialConflict(f"trial key {dataset}/{trial} was used before (that trial is {old['state']}): "
                                    "name each trial once")
            db.execute("INSERT INTO ingest_trials(dataset, trial, state, start, n_frames, started_at) "
                       "VALUES (?, ?, 'receiving', ?, 0, ?)", (dataset, trial, json.dumps(start), created))

    def append(self, batches: Iterable[Batch]) -> None:
        """Append frame batches (of any trials) in one transaction."""
        batches = list(batches)
        if not batches:
            return
        with self.store.transaction() as db:
            self._append(db, batches)
            crash_point("ingest.batch")

    @staticmethod
    def _append(db: sqlite3.Connection, batches: list[Batch]) -> None:
        db.executemany("INSERT INTO ingest_frames(dataset, trial, first_seq, n, data) VALUES (?, ?, ?, ?, ?)",
                       [(b.dataset, b.trial, b.first_seq, len(b.frames),
                         np.ascontiguousarray(b.frames, dtype="<f8").tobytes()) for b in batches])
        counts: dict[tuple[str, str], int] = {}
        for b in batches:
            counts[(b.dataset, b.trial)] = counts.get((b.dataset, b.trial), 0) + len(b.frames)
        db.executemany("UPDATE ingest_trials SET n_frames = n_frames + ? WHERE dataset = ? AND trial = ?",
                       [(n, d, t) for (d, t), n in counts.items()])

    def end_trial(self, dataset: str, trial: str, state: str, reason: str | None = None,
                  last: Iterable[Batch] = ()) -> None:
        """The trial's last frames and its final state (``complete`` or ``incomplete``) in one transaction."""
        with self.store.transaction() as db:
            self._append(db, list(last))
            db.execute("UPDATE ingest_trials SET state = ?, reason = ?, ended_at = ? WHERE dataset = ? AND trial = ? "
                       "AND state = 'receiving'", (state, reason, now(), dataset, trial))
            crash_point("ingest.end")

    def set_classification(self, dataset: str, trial: str, classification: dict[str, Any]) -> None:
        with self.store.transaction() as db:
            db.execute("UPDATE ingest_trials SET classification = ? WHERE dataset = ? AND trial = ?",
                       (json.dumps(classification), dataset, trial))

    def interrupt_receiving(self, reason: str) -> list[tuple[str, str]]:
        """At start (or stop): trials still ``receiving`` can never end now; they become ``incomplete``."""
        with self.store.transaction() as db:
            rows = db.execute("SELECT dataset, trial FROM ingest_trials WHERE state = 'receiving'").fetchall()
            db.execute("UPDATE ingest_trials SET state = 'incomplete', reason = ?, ended_at = ? "
                       "WHERE state = 'receiving'", (reason, now()))
        return [(r["dataset"], r["trial"]) for r in rows]

    def seal(self, dataset: str) -> dict[str, Any]:
        """Freeze ``dataset``: its id and digest from its complete trials (a no-op when already sealed)."""
        with self.store.transaction() as db:
            row = db.execute("SELECT * FROM ingest_datasets WHERE name = ?", (dataset,)).fetchone()
            if row is None:
                raise KeyError(dataset)
            if row["sealed_at"] is None:
                digest = self._digest(db, dataset)
                twin = db.execute("SELECT name FROM ingest_datasets WHERE id = ? AND name != ?",
                                  (f"ds-{digest[:16]}", dataset)).fetchone()
                if twin is not None:
                    raise SealConflict(f"ingest dataset {dataset!r} has the same complete trials as the sealed "
                                       f"dataset {twin['name']!r} (id ds-{digest[:16]}): build that one")
                db.execute("UPDATE ingest_datasets SET sealed_at = ?, id = ?, digest = ? WHERE name = ?",
                           (now(), f"ds-{digest[:16]}", digest, dataset))
                crash_point("ingest.seal")
        found = self.dataset(dataset)
        assert found is not None
        return found

    def digest(self, dataset: str) -> str:
        """The digest the dataset would be sealed with now (see :meth:`_digest`)."""
        return self._digest(self._db(), dataset)

    def _digest(self, db: sqlite3.Connection, dataset: str) -> str:
        """SHA-256 over (trial, SHA-256 of its start document and frames) of the complete trials, in name order."""
        names = [r["trial"] for r in db.execute("SELECT trial FROM ingest_trials WHERE dataset = ? AND "
                                                "state = 'complete' ORDER BY trial", (dataset,))]
        pairs = []
        for name in names:
            h = hashlib.sha256(json.dumps(self.trial(dataset, name, db).start, sort_keys=True).encode())  # type: ignore[union-attr]
            for r in db.execute("SELECT data FROM ingest_frames WHERE dataset = ? AND trial = ? ORDER BY first_seq",
                                (dataset, name)):
                h.update(r["data"])
            pairs.append((name, h.hexdigest()))
        return files_digest(pairs)

    # ------------------------------------------------------------------ reads
    def dataset(self, name: str) -> dict[str, Any] | None:
        row = self._db().execute("SELECT * FROM ingest_datasets WHERE name = ?", (name,)).fetchone()
        return dict(row) if row is not None else None

    def dataset_by_id(self, dataset_id: str) -> dict[str, Any] | None:
        row = self._db().execute("SELECT * FROM ingest_datasets WHERE id = ?", (dataset_id,)).fetchone()
        return dict(row) if row is not None else None

    def trial(self, dataset: str, trial: str, db: sqlite3.Connection | None = None) -> TrialRow | None:
        row = (db or self._db()).execute("SELECT * FROM ingest_trials WHERE dataset = ? AND trial = ?",
                                         (dataset, trial)).fetchone()
        return _trial_row(row) if row is not None else None

    def trials(self, dataset: str) -> list[TrialRow]:
        rows = self._db().execute("SELECT * FROM ingest_trials WHERE dataset = ? ORDER BY started_at, trial",
                                  (dataset,)).fetchall()
        return [_trial_row(r) for r in rows]

    def frames(self, dataset: str, trial: str, n_dof: int) -> np.ndarray:
        """The trial's frames in seq order, (n_frames, n_dof) float64."""
        rows = self._db().execute("SELECT data FROM ingest_frames WHERE dataset = ? AND trial = ? ORDER BY first_seq",
                                  (dataset, trial)).fetchall()
        data = b"".join(r["data"] for r in rows)
        return np.frombuffer(data, dtype="<f8").reshape(-1, n_dof).astype(np.float64)


def _trial_row(row: sqlite3.Row) -> TrialRow:
    return TrialRow(row["dataset"], row["trial"], row["state"], json.loads(row["start"]), int(row["n_frames"]),
                    row["started_at"], row["ended_at"], row["reason"],
                    json.loads(row["classification"]) if row["classification"] else None)
