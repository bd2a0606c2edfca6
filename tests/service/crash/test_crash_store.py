"""Blobs and kernel-set versions, interrupted at every step of their write path (``KernelSets.store_version``:
the blob to ``tmp/``, fsynced, renamed to its name, then the version's transaction, then its commit).

After each crash the restart must serve exactly the versions whose transaction committed, each whole (its
blob reads back under its SHA-256 and loads with its recorded digest), nothing may be found under a blob's
name before it is complete, and the next version takes the next number, never one already given."""

from __future__ import annotations

import hashlib
from pathlib import Path

import pytest

from fpca.kernel_set import KernelSet
from tests.service.crash.conftest import blob_files, restarted, write


def served_versions(home: Path) -> list[tuple[int, str]]:
    """(version, digest) of every version of ``default`` the restarted service serves, each loaded whole."""
    with restarted(home) as service:
        rows = service.store.versions("default")
        for row in rows:
            assert service.kernel_sets.kernel_set_of(row).digest == row.digest
            assert service.kernel_sets.show("default", row.version).digest == row.digest
        return [(row.version, row.digest) for row in rows]


def digest_of(path: Path) -> str:
    return KernelSet.from_bytes(path.read_bytes(), source=str(path)).digest


def test_a_crash_before_the_rename_leaves_nothing_under_the_blobs_name(tmp_path: Path,
                                                                       kernel_files: tuple[Path, Path]) -> None:
    write("version", tmp_path, kernel_files[0], crash_at="blob.written")
    # the bytes are complete and fsynced in tmp/, but no reader may find a file under the blob's name yet:
    # a blob written in place would be there (half of it, had the crash come mid-write)
    assert blob_files(tmp_path) == []
    assert len(list((tmp_path / "tmp").iterdir())) == 1
    assert served_versions(tmp_path) == []
    assert list((tmp_path / "tmp").iterdir()) == []  # the restart removed the leftover
    write("version", tmp_path, kernel_files[0])
    assert served_versions(tmp_path) == [(1, digest_of(kernel_files[0]))]


def test_a_crash_after_the_rename_leaves_a_whole_blob_and_no_version(tmp_path: Path,
                                                                     kernel_files: tuple[Path, Path]) -> None:
    write("version", tmp_path, kernel_files[0], crash_at="blob.renamed")
    [blob] = blob_files(tmp_path)
    assert hashlib.sha256(blob.read_bytes()).hexdigest() == blob.name  # complete under its name
    assert served_versions(tmp_path) == []
    write("version", tmp_path, kernel_files[0])  # the same bytes: the blob is reused, the version recorded
    assert served_versions(tmp_path) == [(1, digest_of(kernel_files[0]))]
    assert blob_files(tmp_path) == [blob]


@pytest.mark.parametrize(("point", "committed"), [("version.in_transaction#2", False), ("version.committed#2", True)])
def test_a_crash_in_or_after_the_versions_transaction_leaves_it_whole_or_absent(
        tmp_path: Path, kernel_files: tuple[Path, Path], point: str, committed: bool) -> None:
    first, second = digest_of(kernel_files[0]), digest_of(kernel_files[1])
    write("version", tmp_path, kernel_files[0], kernel_files[1], crash_at=point)
    assert served_versions(tmp_path) == [(1, first), *([(2, second)] if committed else [])]
    write("version", tmp_path, kernel_files[1])
    # the next number after the crash: 2 again when its transaction never committed (a number is given only
    # with its version), 3 when version 2 exists; version 1 is untouched either way
    assert served_versions(tmp_path) == [(1, first), (2, second), *([(3, second)] if committed else [])]


def test_a_crash_in_a_versions_transaction_keeps_the_latest_where_it_was(tmp_path: Path,
                                                                         kernel_files: tuple[Path, Path]) -> None:
    write("version", tmp_path, kernel_files[0], crash_at="version.in_transaction")
    assert served_versions(tmp_path) == []
    with restarted(tmp_path) as service:
        assert service.store.version("default") is None
        assert service.kernel_sets.list_all().kernel_sets == []
