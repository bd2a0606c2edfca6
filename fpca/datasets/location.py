"""Where the real data lives, and how to fetch it from its public sources into a user cache.

The data root holds one folder per dataset (``bandai-namco-2/``, ``west-cyberglove/``, ``fda/``), laid out
as the workspace's ``shared/data``. :func:`data_root` finds it; :func:`fetch` downloads a dataset into the
cache, checking every file against the SHA-256 recorded in ``manifest.json`` (computed from copies known
to match upstream); :func:`verify` checks a data root against the manifest without the network.

Manifest entries of gzip-compressed files (the Bandai ``*.bvh.gz``) carry the size and SHA-256 of the
*decompressed* content too: upstream publishes plain ``.bvh``, which :func:`fetch` verifies and then
gzips, so the ``.gz`` bytes differ from any other copy while the content checksum holds everywhere.
"""

from __future__ import annotations

import gzip
import hashlib
import http.client
import json
import os
import shutil
import sys
import tempfile
import urllib.error
import urllib.request
import zipfile
from collections.abc import Callable, Iterable, Mapping, Sequence
from dataclasses import dataclass
from functools import lru_cache
from pathlib import Path
from typing import IO, Protocol

from fpca.errors import DataNotFoundError, FpcaError, InputError
from fpca.io.atomic import atomic_writer

MANIFEST_PATH = Path(__file__).with_name("manifest.json")
DATASETS = ("bandai-namco-2", "west-cyberglove", "fda")
DOWNLOAD_TIMEOUT_S = 60.0
_CHUNK = 1 << 16


class _Readable(Protocol):
    def read(self, size: int = ..., /) -> bytes: ...


class _Writable(Protocol):
    def write(self, data: bytes, /) -> int: ...


class ChecksumError(FpcaError):
    """A downloaded file does not match the checksum recorded for it (nothing was written)."""


# --------------------------------------------------------------------------------------------------
# Locating the data


def cache_dir() -> Path:
    """The user cache of downloaded data: ``$XDG_CACHE_HOME/fpca``, else ``~/.cache/fpca``."""
    base = os.environ.get("XDG_CACHE_HOME")
    return (Path(base) if base else Path.home() / ".cache") / "fpca"


def project_root() -> Path:
    """The folder holding the ``fpca`` package directory."""
    return Path(__file__).resolve().parents[2]


def data_root(path: str | Path | None = None, *, dataset: str | None = None) -> Path:
    """The folder holding the datasets.

    Looked for in this order: ``path`` if given (then nothing else), ``$FPCA_DATA``, ``../shared/data``
    from the current directory, ``../shared/data`` from the project root (the parent of the ``fpca``
    package folder), the user cache (:func:`cache_dir`). A candidate counts if it is a folder holding
    at least one known dataset folder (or ``dataset``, when given).

    Raises
    ------
    DataNotFoundError
        Listing every place looked at and how to fetch the data.
    """
    wanted = (dataset,) if dataset else DATASETS
    if path is not None:
        candidates = [Path(path)]
    else:
        env = os.environ.get("FPCA_DATA")
        candidates = [Path(env)] if env else []
        candidates += [
            Path.cwd().parent / "shared" / "data",
            project_root().parent / "shared" / "data",
            cache_dir(),
        ]
        candidates = list(dict.fromkeys(c.resolve() for c in candidates))
    for candidate in candidates:
        if any((candidate / name).is_dir() for name in wanted):
            return candidate
    what = f"dataset {dataset!r}" if dataset else "the data (" + ", ".join(DATASETS) + ")"
    fetch_cmd = f"fpca data fetch {dataset or '<dataset>'}"
    if path is not None:  # the caller named the folder (--data): say what is wrong with it, not what else to set
        raise DataNotFoundError(f"{path} holds no {' or '.join(wanted)} folder: name the folder that holds the "
                                f"dataset folders, or download into it with `{fetch_cmd} --data {path}`")
    looked = "\n  ".join(str(c) for c in candidates)
    raise DataNotFoundError(
        f"could not find {what}; looked in:\n  {looked}\n"
        "Set FPCA_DATA (or pass --data) to the folder holding the dataset folders, or download into the cache "
        f"with `{fetch_cmd}`, which writes to {cache_dir()}."
    )


# --------------------------------------------------------------------------------------------------
# The registry: public sources and per-file checksums


@dataclass(frozen=True)
class FileRecord:
    """One file of a dataset as recorded in the manifest.

    ``path`` is relative to the data root (POSIX). ``size``/``sha256`` are those of the file as stored
    locally; for gzip files ``content_size``/``content_sha256`` are those of the decompressed bytes,
    which is what upstream publishes. ``url`` is where that content can be downloaded (None: not
    downloadable file by file); ``archive_member`` names it inside the dataset's archive.
    """

    path: str
    size: int
    sha256: str
    url: str | None = None
    compression: str | None = None
    content_size: int | None = None
    content_sha256: str | None = None
    archive_member: str | None = None

    @property
    def upstream_sha256(self) -> str:
        """Checksum of what the download delivers (the decompressed content for gzip files)."""
        return self.content_sha256 if self.compression == "gzip" and self.content_sha256 else self.sha256


@dataclass(frozen=True)
class DatasetRecord:
    """A dataset: its public origin and its files."""

    name: str
    description: str
    homepage: str
    license: str
    citation: str
    files: tuple[FileRecord, ...]
    fetchable: bool = True
    archive_url: str | None = None
    how_to_get: str = ""

    @property
    def download_size(self) -> int:
        return sum(f.content_size or f.size for f in self.files if f.url or f.archive_member)


def load_registry(manifest: str | Path = MANIFEST_PATH) -> dict[str, DatasetRecord]:
    """The datasets of a manifest file (default: the one shipped with the package)."""
    return dict(_load_registry_cached(str(manifest)))


@lru_cache(maxsize=4)
def _load_registry_cached(manifest: str) -> tuple[tuple[str, DatasetRecord], ...]:
    try:
        raw = json.loads(Path(manifest).read_text(encoding="utf-8"))
        records = []
        for name, d in raw["datasets"].items():
            base = d.get("url_base", "")
            files = tuple(
                FileRecord(**{**f, "url": _join_url(base, f["url"]) if f.get("url") else None})
                for f in d["files"]
            )
            fields = {
                k: d.get(k, "") for k in ("description", "homepage", "license", "citation", "how_to_get")
            }
            records.append(
                (
                    name,
                    DatasetRecord(
                        name=name,
                        files=files,
                        fetchable=d.get("fetchable", True),
                        archive_url=d.get("archive_url"),
                        **fields,
                    ),
                )
            )
    except FileNotFoundError:
        raise DataNotFoundError("dataset manifest file not found", source=manifest) from None
    except (OSError, ValueError, KeyError, TypeError) as exc:
        raise InputError(f"unreadable dataset manifest ({exc})", source=manifest) from exc
    return tuple(records)


def _join_url(base: str, url: str) -> str:
    """A file URL of the manifest: absolute, or relative to the dataset's ``url_base``."""
    return url if "://" in url or not base else f"{base.rstrip('/')}/{url}"


# --------------------------------------------------------------------------------------------------
# Verifying a data root offline


@dataclass(frozen=True)
class Mismatch:
    """A file of a data root that is missing or differs from the manifest."""

    path: str
    problem: str


def verify(
    root: str | Path | None = None,
    *,
    datasets: Iterable[str] | None = None,
    paths: Iterable[str] | None = None,
    registry: Mapping[str, DatasetRecord] | None = None,
) -> list[Mismatch]:
    """Check files of a data root against the manifest (no network).

    Gzip files are checked by their decompressed content (see the module docstring). ``datasets``
    and ``paths`` (relative, as in the manifest) restrict the check; by default every file of every
    dataset present under the root is checked.

    Returns
    -------
    list of Mismatch
        Empty when everything matches.
    """
    base = data_root(root)
    reg = load_registry() if registry is None else registry
    names = [d for d in reg if (base / d).is_dir()] if datasets is None else list(datasets)
    chosen = None if paths is None else set(paths)
    problems: list[Mismatch] = []
    for name in names:
        if name not in reg:
            raise InputError(f"unknown dataset {name!r}; known: {sorted(reg)}", field="datasets")
        for record in reg[name].files:
            if chosen is None or record.path in chosen:
                problem = _file_problem(base / record.path, record)
                if problem:
                    problems.append(Mismatch(record.path, problem))
    return problems


def _file_problem(path: Path, record: FileRecord) -> str | None:
    if not path.is_file():
        return "missing"
    if record.compression == "gzip" and record.content_sha256:
        try:
            with gzip.open(path, "rb") as f:
                size, digest = _hash_stream(f)
        except (OSError, EOFError) as exc:
            return f"not a readable gzip file ({exc})"
        expected_size, expected = record.content_size, record.content_sha256
        what = "decompressed content"
    else:
        with path.open("rb") as f:
            size, digest = _hash_stream(f)
        expected_size, expected, what = record.size, record.sha256, "file"
    if expected_size is not None and size != expected_size:
        return f"{what} size {size} bytes, expected {expected_size}"
    if digest != expected:
        return f"{what} sha256 {digest}, expected {expected}"
    return None


def _hash_stream(stream: _Readable, sink: _Writable | None = None) -> tuple[int, str]:
    digest, size = hashlib.sha256(), 0
    while chunk := stream.read(_CHUNK):
        digest.update(chunk)
        size += len(chunk)
        if sink is not None:
            sink.write(chunk)
    return size, digest.hexdigest()


# --------------------------------------------------------------------------------------------------
# Fetching into the cache


def fetch(
    dataset: str,
    cache: str | Path | None = None,
    progress: bool = True,
    *,
    registry: Mapping[str, DatasetRecord] | None = None,
    log: Callable[[str], None] | None = None,
) -> Path:
    """Download a dataset from its public source into the cache, verifying every file's SHA-256.

    Files already present and correct are skipped. Each file is downloaded to a temporary file next
    to its target, checked, then renamed into place, so an interrupted or corrupted download never
    leaves a partial file. When a dataset's files cannot be downloaded one by one and the dataset has
    an archive (Bandai's ``data.zip``), the archive is downloaded once and the files are taken from it,
    each verified the same way.

    Parameters
    ----------
    dataset : one of :data:`DATASETS`
    cache : data root to write into (default :func:`cache_dir`)
    progress : say what is downloaded, and from where, on stderr (or to ``log``)
    registry : the datasets to use (default: :func:`load_registry`)

    Returns
    -------
    Path
        The data root the dataset was written under (pass it to the loaders or set ``FPCA_DATA``).

    Raises
    ------
    DataNotFoundError
        The source cannot be reached (offline?) or the dataset cannot be downloaded automatically.
    ChecksumError
        A download does not match its recorded checksum.
    """
    reg = load_registry() if registry is None else registry
    if dataset not in reg:
        raise InputError(f"unknown dataset {dataset!r}; known: {sorted(reg)}", field="dataset")
    record = reg[dataset]
    if not record.fetchable:
        raise DataNotFoundError(f"{dataset} cannot be downloaded automatically: {record.how_to_get}")
    root = Path(cache) if cache is not None else cache_dir()

    def say(message: str) -> None:
        if progress:
            (log or (lambda m: print(m, file=sys.stderr)))(message)

    todo = [f for f in record.files if (f.url or f.archive_member) and _file_problem(root / f.path, f)]
    say(f"{dataset}: {record.description} ({record.license}; {record.homepage})")
    say(
        f"{dataset}: {len(todo)} of {len(record.files)} files to download "
        f"({sum(f.content_size or f.size for f in todo) / 1e6:.1f} MB) into {root / dataset}"
    )
    remaining = _fetch_files(todo, root, say, has_archive=record.archive_url is not None)
    if remaining and record.archive_url is not None:
        _fetch_from_archive(record.archive_url, remaining, root, say)
    say(f"{dataset}: done, {len(todo)} files verified")
    return root


def _fetch_files(
    todo: Sequence[FileRecord], root: Path, say: Callable[[str], None], has_archive: bool
) -> list[FileRecord]:
    """Download files one by one; return those left for the archive.

    After the first archive member that cannot be downloaded on its own, the remaining archive members
    are left for the archive (one download instead of many failing ones).
    """
    for_archive: list[FileRecord] = []
    for record in todo:
        in_archive = has_archive and record.archive_member is not None
        if in_archive and (for_archive or record.url is None):
            for_archive.append(record)
            continue
        if record.url is None:
            continue
        try:
            _download_verified(record, root, say)
        except DataNotFoundError:
            if not in_archive:
                raise
            say(f"  {record.url} is not available file by file; using the dataset's archive")
            for_archive.append(record)
    return for_archive


def _open_url(url: str) -> IO[bytes]:
    try:
        response: IO[bytes] = urllib.request.urlopen(url, timeout=DOWNLOAD_TIMEOUT_S)  # noqa: S310
    except (urllib.error.URLError, OSError, ValueError) as exc:
        reason = getattr(exc, "reason", exc)
        raise DataNotFoundError(
            f"could not download {url} ({reason}); are you offline? Download the files by hand from the "
            "source named in the manifest and set FPCA_DATA to their folder"
        ) from exc
    return response


def _download_verified(record: FileRecord, root: Path, say: Callable[[str], None]) -> None:
    assert record.url is not None
    say(f"  {record.url}")
    try:
        with _open_url(record.url) as response:
            _store_verified(response, record, root, origin=record.url)
    except DataNotFoundError:  # unreachable (it is an OSError too)
        raise
    except (OSError, http.client.HTTPException) as exc:  # the connection broke mid-download
        raise DataNotFoundError(f"download of {record.url} was interrupted ({exc}); run fetch again") from exc


def _store_verified(stream: _Readable, record: FileRecord, root: Path, origin: str) -> None:
    """Copy ``stream`` to ``root / record.path`` if its checksum matches; atomic (temp file + rename)."""
    target = root / record.path
    with atomic_writer(target) as raw_out:
        if record.compression == "gzip":
            with gzip.GzipFile(fileobj=raw_out, mode="wb", mtime=0) as packed:
                size, digest = _hash_stream(stream, sink=packed)
        else:
            size, digest = _hash_stream(stream, sink=raw_out)
        if digest != record.upstream_sha256:  # raising inside the block leaves the target untouched
            raise ChecksumError(
                f"{origin}: sha256 {digest} ({size} bytes), expected {record.upstream_sha256}; "
                f"not written to {target}"
            )


def _fetch_from_archive(url: str, todo: Sequence[FileRecord], root: Path, say: Callable[[str], None]) -> None:
    """Download the archive to a temporary file once, then store each wanted member, verified."""
    root.mkdir(parents=True, exist_ok=True)
    say(f"  {url} (archive)")
    with tempfile.TemporaryDirectory(dir=root, prefix=".fetch-") as tmp_dir:
        archive = Path(tmp_dir) / "archive.zip"
        with _open_url(url) as response, archive.open("wb") as out:
            shutil.copyfileobj(response, out, _CHUNK)
        try:
            with zipfile.ZipFile(archive) as zf:
                members = set(zf.namelist())
                by_name = {Path(n).name: n for n in members}
                for record in todo:
                    member = record.archive_member or Path(record.path).name
                    # match by base name too: the folder prefix inside the archive is not documented
                    name = member if member in members else by_name.get(Path(member).name)
                    if name is None:
                        raise DataNotFoundError(f"the archive has no member {member!r}", source=url)
                    with zf.open(name) as stream:
                        _store_verified(stream, record, root, origin=f"{url}!{name}")
        except zipfile.BadZipFile as exc:
            raise DataNotFoundError(f"not a zip archive ({exc})", source=url) from exc


# --------------------------------------------------------------------------------------------------
# Maintaining the manifest


def describe_file(
    root: Path, relative: str, url: str | None = None, archive_member: str | None = None
) -> FileRecord:
    """The manifest record of one local file (checksums of the file and, if gzip, of its content)."""
    path = root / relative
    if not path.is_file():
        raise DataNotFoundError("file not found", source=path)
    with path.open("rb") as f:
        size, digest = _hash_stream(f)
    if not relative.endswith(".gz"):
        return FileRecord(relative, size, digest, url=url, archive_member=archive_member)
    with gzip.open(path, "rb") as g:
        content_size, content_digest = _hash_stream(g)
    return FileRecord(
        relative,
        size,
        digest,
        url=url,
        compression="gzip",
        content_size=content_size,
        content_sha256=content_digest,
        archive_member=archive_member,
    )
