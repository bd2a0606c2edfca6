"""An upload (``Datasets.add``: every file checked, each stored as a blob, then the dataset's row in one
transaction), interrupted after its first file, after its last and inside the row's transaction.

After the restart the dataset is whole or absent: never a dataset missing a file. Uploading the same files again
gives the id the files name, computed here from the files themselves."""

from __future__ import annotations

import hashlib
import json
from pathlib import Path

import pytest

from fpca.datasets.bandai import list_bandai
from tests.service.crash.conftest import restarted, write


@pytest.fixture(scope="module")
def recordings(data_root: Path) -> list[Path]:
    """Two real Bandai recordings (.bvh.gz)."""
    return [f.path for f in list_bandai(data_root, styles=["normal"])[:2]]


def expected_id(files: list[Path]) -> str:
    """``ds-`` and 16 hex of SHA-256 over the sorted [name, SHA-256 of its bytes] pairs (the documented id)."""
    pairs = sorted([f.name, hashlib.sha256(f.read_bytes()).hexdigest()] for f in files)
    return "ds-" + hashlib.sha256(json.dumps(pairs).encode()).hexdigest()[:16]


def served_datasets(home: Path) -> list[tuple[str, list[str]]]:
    """(id, file names) of every dataset the restarted service serves; each file's blob reads back."""
    with restarted(home) as service:
        out = []
        for d in service.datasets.list_all().datasets:
            for f in d.files:
                assert hashlib.sha256(service.store.get_blob(f.sha256)).hexdigest() == f.sha256
            out.append((d.id, sorted(f.name for f in d.files)))
        return out


@pytest.mark.parametrize("point", ["dataset.file_stored", "dataset.file_stored#2", "dataset.in_transaction"])
def test_an_upload_interrupted_at_any_step_leaves_no_dataset_and_uploads_again_whole(
        tmp_path: Path, recordings: list[Path], point: str) -> None:
    write("dataset", tmp_path, *recordings, crash_at=point)
    assert served_datasets(tmp_path) == []
    done = write("dataset", tmp_path, *recordings)
    assert done.stdout.split() == [expected_id(recordings)]
    assert served_datasets(tmp_path) == [(expected_id(recordings), sorted(f.name for f in recordings))]

