"""Finding the data, verifying it against the manifest offline, and fetching from (local file://) sources."""

from __future__ import annotations

import dataclasses
import gzip
import os
import shutil
import stat
import zipfile
from pathlib import Path

import pytest

from fpca.datasets import location
from fpca.datasets.location import (
    ChecksumError,
    DatasetRecord,
    FileRecord,
    data_root,
    fetch,
    load_registry,
    verify,
)
from fpca.errors import DataNotFoundError

SMALL_WEST = ("west-cyberglove/VAF_R2G_bySubject.mat", "west-cyberglove/V_R2G_bySubject.mat")
A_FEW_BANDAI = 5


@pytest.fixture(scope="module")
def registry() -> dict[str, DatasetRecord]:
    return load_registry()


def leftovers(root: Path) -> list[Path]:
    """Temporary files of interrupted or rejected writes (hidden, next to their targets)."""
    return [p for p in root.rglob(".*") if p.is_file()]


def bandai_records(registry: dict[str, DatasetRecord], n: int) -> list[FileRecord]:
    return [f for f in registry["bandai-namco-2"].files if f.path.endswith(".bvh.gz")][:n]


def local_registry(
    registry: dict[str, DatasetRecord], name: str, files: list[FileRecord], archive_url: str | None = None
) -> dict[str, DatasetRecord]:
    return {name: dataclasses.replace(registry[name], files=tuple(files), archive_url=archive_url)}


# --- data_root -------------------------------------------------------------------------------------


def test_explicit_path_wins_and_a_wrong_one_is_reported(data_root: Path, tmp_path: Path) -> None:
    assert location.data_root(data_root) == data_root
    with pytest.raises(DataNotFoundError) as err:
        location.data_root(tmp_path / "nowhere")
    assert str(tmp_path / "nowhere") in str(err.value) and "fetch" in str(err.value)


def test_env_then_cwd_then_project_then_cache(monkeypatch, tmp_path: Path) -> None:
    def make_root(base: Path) -> Path:
        (base / "west-cyberglove").mkdir(parents=True)
        return base

    env_root = make_root(tmp_path / "env")
    cwd = tmp_path / "work" / "here"
    cwd.mkdir(parents=True)
    cwd_root = make_root(tmp_path / "work" / "shared" / "data")
    cache_root = make_root(tmp_path / "xdg" / "fpca")
    monkeypatch.setattr(location, "project_root", lambda: tmp_path / "project" / "fpca-src")
    monkeypatch.setenv("XDG_CACHE_HOME", str(tmp_path / "xdg"))
    monkeypatch.chdir(cwd)
    monkeypatch.setenv("FPCA_DATA", str(env_root))
    assert data_root() == env_root
    monkeypatch.delenv("FPCA_DATA")
    assert data_root() == cwd_root
    shutil.rmtree(cwd_root)
    assert data_root() == cache_root
    assert data_root(dataset="west-cyberglove") == cache_root
    with pytest.raises(DataNotFoundError) as err:
        data_root(dataset="fda")
    message = str(err.value)
    assert str(cwd_root) in message and str(tmp_path / "xdg" / "fpca") in message and "fetch" in message


# --- verify ----------------------------------------------------------------------------------------


def test_local_fda_and_west_files_match_the_manifest(data_root: Path) -> None:
    assert verify(data_root, datasets=["fda", "west-cyberglove"]) == []


def test_a_few_bandai_files_match_by_decompressed_content(data_root: Path, registry) -> None:
    records = bandai_records(registry, A_FEW_BANDAI)
    assert all(r.compression == "gzip" and r.content_sha256 for r in records)
    assert verify(data_root, datasets=["bandai-namco-2"], paths=[r.path for r in records]) == []


def test_verify_reports_missing_and_altered_files(data_root: Path, tmp_path: Path, registry) -> None:
    (tmp_path / "west-cyberglove").mkdir()
    copy = tmp_path / SMALL_WEST[0]
    shutil.copyfile(data_root / SMALL_WEST[0], copy)
    blob = bytearray(copy.read_bytes())
    blob[-1] ^= 0xFF
    copy.write_bytes(bytes(blob))
    problems = {m.path: m.problem for m in verify(tmp_path, datasets=["west-cyberglove"], paths=SMALL_WEST)}
    assert problems[SMALL_WEST[1]] == "missing"
    assert problems[SMALL_WEST[0]].startswith("file sha256")


def test_recompressed_bandai_file_still_verifies(data_root: Path, tmp_path: Path, registry) -> None:
    record = bandai_records(registry, 1)[0]
    target = tmp_path / record.path
    target.parent.mkdir(parents=True)
    with gzip.open(data_root / record.path, "rb") as f:
        target.write_bytes(gzip.compress(f.read(), compresslevel=1, mtime=0))
    assert target.read_bytes() != (data_root / record.path).read_bytes()
    assert verify(tmp_path, datasets=["bandai-namco-2"], paths=[record.path]) == []


# --- fetch (file:// sources, no network) -------------------------------------------------------------


def test_fetch_downloads_verifies_and_skips_what_is_there(data_root: Path, tmp_path: Path, registry) -> None:
    files = [
        dataclasses.replace(f, url=(data_root / f.path).as_uri())
        for f in registry["west-cyberglove"].files
        if f.path in SMALL_WEST
    ]
    reg = local_registry(registry, "west-cyberglove", files)
    said: list[str] = []
    umask = os.umask(0o022)
    try:
        root = fetch("west-cyberglove", cache=tmp_path / "cache", registry=reg, log=said.append)
    finally:
        os.umask(umask)
    assert root == tmp_path / "cache"
    assert all(stat.S_IMODE((root / f.path).stat().st_mode) == 0o644 for f in files)  # others may read the data
    assert verify(root, datasets=["west-cyberglove"], paths=SMALL_WEST, registry=reg) == []
    assert any("2 of 2 files" in line for line in said) and any(files[0].url in line for line in said)
    said.clear()
    fetch("west-cyberglove", cache=root, registry=reg, log=said.append)
    assert any("0 of 2 files" in line for line in said)
    assert not leftovers(root)


def test_fetch_gzips_plain_bvh_and_checks_the_content(data_root: Path, tmp_path: Path, registry) -> None:
    record = bandai_records(registry, 1)[0]
    plain = tmp_path / "upstream" / Path(record.path).name.removesuffix(".gz")
    plain.parent.mkdir()
    with gzip.open(data_root / record.path, "rb") as f:
        plain.write_bytes(f.read())
    reg = local_registry(registry, "bandai-namco-2", [dataclasses.replace(record, url=plain.as_uri())])
    root = fetch("bandai-namco-2", cache=tmp_path / "cache", registry=reg, progress=False)
    assert verify(root, datasets=["bandai-namco-2"], registry=reg) == []
    assert (root / record.path).read_bytes()[:2] == b"\x1f\x8b"


def test_fetch_rejects_a_corrupted_download_and_writes_nothing(
    data_root: Path, tmp_path: Path, registry
) -> None:
    record = next(f for f in registry["west-cyberglove"].files if f.path == SMALL_WEST[0])
    wrong = dataclasses.replace(record, url=(data_root / SMALL_WEST[1]).as_uri())
    reg = local_registry(registry, "west-cyberglove", [wrong])
    with pytest.raises(ChecksumError, match="expected"):
        fetch("west-cyberglove", cache=tmp_path, registry=reg, progress=False)
    assert not (tmp_path / record.path).exists() and not leftovers(tmp_path)


def test_fetch_offline_says_so(tmp_path: Path, registry) -> None:
    record = registry["west-cyberglove"].files[0]
    gone = dataclasses.replace(record, url=(tmp_path / "absent.mat").as_uri())
    with pytest.raises(DataNotFoundError, match="offline"):
        fetch(
            "west-cyberglove",
            cache=tmp_path,
            registry=local_registry(registry, "west-cyberglove", [gone]),
            progress=False,
        )


def test_fetch_falls_back_to_the_archive(data_root: Path, tmp_path: Path, registry) -> None:
    records = bandai_records(registry, 3)
    archive = tmp_path / "data.zip"
    with zipfile.ZipFile(archive, "w") as zf:
        for r in records:
            with gzip.open(data_root / r.path, "rb") as f:
                zf.writestr(r.archive_member or "", f.read())
    unreachable = [dataclasses.replace(r, url=(tmp_path / "no" / "file.bvh").as_uri()) for r in records]
    reg = local_registry(registry, "bandai-namco-2", unreachable, archive_url=archive.as_uri())
    root = fetch("bandai-namco-2", cache=tmp_path / "cache", registry=reg, progress=False)
    assert verify(root, datasets=["bandai-namco-2"], registry=reg) == []


def test_fda_csvs_are_not_fetchable_and_say_how_to_get_them(registry) -> None:
    with pytest.raises(DataNotFoundError, match="R package fda"):
        fetch("fda", registry=registry, progress=False)
