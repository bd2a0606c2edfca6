"""A mirror's copy of the primary's version (``Replicator.copy``: the blob stored, then the version inserted
under the primary's number in one transaction), interrupted after the blob and inside the transaction.

After the restart the version is absent or whole under the primary's number and digest, never under another
number; the copy, tried again, brings it whole (copying a version held is a no-op:
``tests/service/store/test_store_properties.py::TestMirrorNumbering``); and the mirror's own numbering never
goes below what it has seen (a version made there next would come after the primary's)."""

from __future__ import annotations

from pathlib import Path

import pytest

from fpca.kernel_set import KernelSet
from tests.service.crash.conftest import restarted, write

PRIMARY_VERSION = 5  # the primary's number: the mirror never saw 1-4


def held(home: Path) -> tuple[list[tuple[int, str]], int | None]:
    """(version, digest) of every version of ``default`` the restarted mirror serves (each loaded whole), and
    the number its store would give next."""
    with restarted(home) as service:
        rows = service.store.versions("default")
        for row in rows:
            assert service.kernel_sets.kernel_set_of(row).digest == row.digest
        found = service.store._db().execute("SELECT next_version FROM names WHERE name = 'default'").fetchone()
        return [(r.version, r.digest) for r in rows], (int(found[0]) if found else None)


@pytest.mark.parametrize("point", ["blob.written", "blob.renamed", "mirror.blob_stored", "mirror.in_transaction"])
def test_a_copy_interrupted_at_any_step_is_absent_then_copied_whole_under_the_primarys_number(
        tmp_path: Path, kernel_files: tuple[Path, Path], point: str) -> None:
    digest = KernelSet.from_bytes(kernel_files[0].read_bytes()).digest
    write("mirror", tmp_path, kernel_files[0], PRIMARY_VERSION, crash_at=point)
    assert held(tmp_path)[0] == []
    assert write("mirror", tmp_path, kernel_files[0], PRIMARY_VERSION).stdout.split() == ["1"]
    versions, next_version = held(tmp_path)
    assert versions == [(PRIMARY_VERSION, digest)]
    assert next_version is not None and next_version > PRIMARY_VERSION
