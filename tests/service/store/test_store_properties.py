"""Properties of the store and of version numbering (hypothesis, bounded and seeded), on a real store in a
temporary folder, reopened now and then as a restart does.

- Primary: versions are numbered 1, 2, ... per name, a number is never given twice (also across restarts),
  ``latest`` never goes back, and every version keeps its digest and blob forever.
- Mirror: versions arrive under the primary's numbers in any order, repeated; the mirror holds each once with
  the primary's digest, its ``latest`` is the highest it holds, and its own numbering is never lower than what it
  has seen (a number it gave next would come after every version it holds).
- A dataset's id depends on its files, not on their order; a sealed ingest dataset's digest covers its complete
  trials only (computed here from the frames and start documents, as documented).
"""

from __future__ import annotations

import hashlib
import json
import shutil
import tempfile
import time
from pathlib import Path
from typing import Any

import numpy as np
import pytest
from hypothesis import HealthCheck, given, settings
from hypothesis import strategies as st
from hypothesis.stateful import RuleBasedStateMachine, invariant, precondition, rule

from service.ingest.storage import Batch, IngestStore
from service.store import Store, StoreError, now

NAMES = st.sampled_from(["default", "hand", "arm.v2"])
CONTENTS = st.binary(min_size=1, max_size=64)
BOUNDED = settings(max_examples=25, stateful_step_count=25, deadline=None, derandomize=True,
                   suppress_health_check=[HealthCheck.too_slow])


def next_number(store: Store, name: str) -> int | None:
    row = store._db().execute("SELECT next_version FROM names WHERE name = ?", (name,)).fetchone()
    return int(row[0]) if row else None


class _StoreMachine(RuleBasedStateMachine):
    """A store in a fresh folder, reopened by the ``restart`` rule."""

    def __init__(self) -> None:
        super().__init__()
        self.home = Path(tempfile.mkdtemp(prefix="fpca-store-props-"))
        self.store = Store(self.home)

    @rule()
    def restart(self) -> None:
        self.store.close()
        self.store = Store(self.home)

    def teardown(self) -> None:
        self.store.close()
        shutil.rmtree(self.home, ignore_errors=True)


class PrimaryNumbering(_StoreMachine):
    def __init__(self) -> None:
        super().__init__()
        self.made: dict[tuple[str, int], tuple[str, str]] = {}  # (name, version) -> (digest, blob)
        self.latest_seen: dict[str, int] = {}

    @rule(name=NAMES, content=CONTENTS)
    def build(self, name: str, content: bytes) -> None:
        blob = self.store.put_blob(content, "kernel-set")
        assert blob == hashlib.sha256(content).hexdigest()
        digest = hashlib.sha256(b"digest:" + content).hexdigest()
        row = self.store.create_version(name, digest, blob, {"dataset": "props"}, {})
        assert (name, row.version) not in self.made  # never a number given before
        assert row.version == 1 + max((v for n, v in self.made if n == name), default=0)
        self.made[(name, row.version)] = (digest, blob)

    @invariant()
    def versions_keep_their_digest_and_blob(self) -> None:
        for (name, version), (digest, blob) in self.made.items():
            row = self.store.version(name, version)
            assert row is not None and (row.digest, row.blob) == (digest, blob)

    @invariant()
    def latest_never_goes_back(self) -> None:
        for name in {n for n, _ in self.made}:
            row = self.store.version(name)
            assert row is not None
            assert row.version >= self.latest_seen.get(name, 0)
            assert row.version == max(v for n, v in self.made if n == name)
            self.latest_seen[name] = row.version


class MirrorNumbering(_StoreMachine):
    """The primary's versions of one name (number -> content) arrive in any order, some more than once."""

    def __init__(self) -> None:
        super().__init__()
        self.held: dict[int, str] = {}

    @staticmethod
    def digest_of(version: int) -> str:
        return hashlib.sha256(f"primary version {version}".encode()).hexdigest()

    @rule(version=st.integers(1, 40))
    def copy(self, version: int) -> None:
        blob = self.store.put_blob(f"kernels {version}".encode(), "kernel-set")
        inserted = self.store.insert_version("default", version, self.digest_of(version), blob, {}, {},
                                             "2026-12-22T00:00:00.000Z")
        assert inserted == (version not in self.held)
        self.held[version] = self.digest_of(version)

    @precondition(lambda self: bool(self.held))
    @rule(data=st.data())
    def a_changed_version_is_refused(self, data: st.DataObject) -> None:
        version = data.draw(st.sampled_from(sorted(self.held)))
        blob = self.store.put_blob(b"other", "kernel-set")
        try:
            self.store.insert_version("default", version, "0" * 64, blob, {}, {}, "2026-12-22T00:00:00.000Z")
        except StoreError:
            pass
        else:
            raise AssertionError(f"default@{version} was replaced")

    @invariant()
    def holds_each_once_with_the_primarys_digest(self) -> None:
        rows = self.store.versions("default")
        assert {r.version: r.digest for r in rows} == self.held

    @invariant()
    def latest_is_the_highest_held_and_numbering_is_past_it(self) -> None:
        latest = self.store.version("default")
        if not self.held:
            assert latest is None
            return
        assert latest is not None and latest.version == max(self.held)
        following = next_number(self.store, "default")
        assert following is not None and following > max(self.held)


TestPrimaryNumbering = PrimaryNumbering.TestCase
TestPrimaryNumbering.settings = BOUNDED
TestMirrorNumbering = MirrorNumbering.TestCase
TestMirrorNumbering.settings = BOUNDED


# ---------------------------------------------------------------- datasets and seals
FILES = st.lists(st.tuples(st.from_regex(r"[a-z]{1,8}\.bvh", fullmatch=True), CONTENTS), min_size=1, max_size=6,
                 unique_by=lambda f: f[0])


@BOUNDED
@given(files=FILES, data=st.data())
def test_a_datasets_id_does_not_depend_on_the_order_of_its_files(files: list[tuple[str, bytes]],
                                                                 data: st.DataObject) -> None:
    shuffled = data.draw(st.permutations(files))
    home = Path(tempfile.mkdtemp(prefix="fpca-ds-props-"))
    try:
        store = Store(home)
        ids = []
        for order in (files, shuffled):
            entries = [{"name": n, "size": len(c), "sha256": store.put_blob(c, "recording")} for n, c in order]
            ids.append(store.create_dataset(entries)["id"])
        store.close()
    finally:
        shutil.rmtree(home, ignore_errors=True)
    pairs = sorted([n, hashlib.sha256(c).hexdigest()] for n, c in files)
    assert ids[0] == ids[1] == "ds-" + hashlib.sha256(json.dumps(pairs).encode()).hexdigest()[:16]


TRIALS = st.lists(st.tuples(st.from_regex(r"t[0-9]{1,3}", fullmatch=True),
                            st.sampled_from(["complete", "incomplete"]),
                            st.lists(st.integers(1, 5), min_size=0, max_size=3)),  # the sizes of its batches
                  min_size=1, max_size=6, unique_by=lambda t: t[0])


def start_of(trial: str) -> dict[str, Any]:
    return {"dof_names": ["a", "b"], "units": ["rad", "rad"], "frame_rate": 30.0, "label": trial[:2]}


@BOUNDED
@given(trials=TRIALS, seed=st.integers(0, 2**16))
def test_a_seals_digest_covers_its_complete_trials_only(trials: list[tuple[str, str, list[int]]], seed: int) -> None:
    rng = np.random.default_rng(seed)
    home = Path(tempfile.mkdtemp(prefix="fpca-seal-props-"))
    expected = []
    try:
        store = Store(home)
        storage = IngestStore(store)
        for name, state, batches in trials:
            storage.begin_trial("lab", name, start_of(name))
            h = hashlib.sha256(json.dumps(start_of(name), sort_keys=True).encode())
            first = 0
            for n in batches:
                frames = rng.normal(size=(n, 2))
                storage.append([Batch("lab", name, first, frames)])
                h.update(frames.astype("<f8").tobytes())
                first += n
            storage.end_trial("lab", name, state)
            if state == "complete":
                expected.append([name, h.hexdigest()])
        sealed = storage.seal("lab")
        again = storage.seal("lab")  # sealing twice changes nothing
        store.close()
    finally:
        shutil.rmtree(home, ignore_errors=True)
    digest = hashlib.sha256(json.dumps(sorted(expected)).encode()).hexdigest()
    assert sealed["digest"] == again["digest"] == digest
    assert sealed["id"] == f"ds-{digest[:16]}"


@pytest.mark.parametrize(("t", "expected"), [(1766361600.9995, "2025-12-22T00:00:00.999Z"),
                                             (1766361600.0, "2025-12-22T00:00:00.000Z"),
                                             (1766448000.25, "2025-12-23T00:00:00.250Z")])
def test_store_times_are_utc_iso_8601_with_milliseconds(monkeypatch: pytest.MonkeyPatch, t: float,
                                                        expected: str) -> None:
    monkeypatch.setattr(time, "time", lambda: t)
    assert now() == expected
