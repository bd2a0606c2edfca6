"""Datasets a build can read: uploaded recordings (content-addressed blobs) or a folder under the data root.

A build's ``dataset`` is an uploaded dataset id (``ds-...``) or a server-side dataset ``<folder>/<motion>``
(``bandai-namco-2/raise-up-right-hand``) or ``west``. Uploads are checked file by file before they are
stored: each must be a recording the readers accept (a clear 422 naming the file and line otherwise), within
the size and count limits (413), and compressed content (``.bvh.gz``, zlib-compressed MAT variables) is
inflated in bounded steps first, so a gzip bomb is a 413 after at most ``max_upload_inflated_bytes``. A
server-side dataset never leaves the data root: ``.`` and ``..`` are refused, and every file, symlinks
resolved, must lie under the root.
"""

from __future__ import annotations

import errno
import struct
import tempfile
import zlib
from collections.abc import Callable, Iterable, Sequence
from pathlib import Path, PurePosixPath
from typing import Any

from fpca.datasets.recordings import is_recording_name, label_for, load_files, read_recording
from fpca.errors import FpcaError
from fpca.io.arm import ArmSelection
from fpca.io.skeleton import ArmDetectionError
from fpca.motion import MotionSet
from service.settings import Settings

SERVER_SIDE = {"bandai-namco-2", "west", "west-cyberglove"}


class DatasetError(Exception):
    """An upload or dataset reference that cannot be used: ``status`` 404, 413 or 422, ``code`` the slug."""

    def __init__(self, status: int, code: str, message: str, field: str | None = None) -> None:
        super().__init__(message)
        self.status, self.code, self.field = status, code, field


def safe_name(name: str) -> str:
    """The file name of an upload without any directory part (``../x.bvh`` -> ``x.bvh``)."""
    base = PurePosixPath(name.replace("\\", "/")).name
    if not base or base in {".", ".."}:
        raise DatasetError(422, "invalid_request", f"not a file name: {name!r}", field="files")
    return base


def check_upload(files: Sequence[tuple[str, bytes]], settings: Settings) -> list[tuple[str, bytes]]:
    """The uploaded files, each checked to be a readable recording within the limits."""
    if not files:
        raise DatasetError(422, "invalid_request", "no files: send one or more recordings in the form field "
                                                   "'files'", field="files")
    if len(files) > settings.max_upload_files:
        raise DatasetError(413, "too_large", f"{len(files)} files; at most {settings.max_upload_files} per upload",
                           field="files")
    total = sum(len(data) for _, data in files)
    if total > settings.max_upload_bytes:
        raise DatasetError(413, "too_large", f"{total} bytes; at most {settings.max_upload_bytes} per upload",
                           field="files")
    out = []
    seen: set[str] = set()
    with tempfile.TemporaryDirectory(prefix="fpca-upload-") as tmp:
        for name, data in files:
            base = safe_name(name)
            if len(data) > settings.max_upload_file_bytes:
                raise DatasetError(413, "too_large", f"{base}: {len(data)} bytes; at most "
                                                     f"{settings.max_upload_file_bytes} per file", field="files")
            if not is_recording_name(base):
                raise DatasetError(422, "invalid_request", f"{base}: not a recording (accepted: .bvh, .bvh.gz, "
                                                           ".csv, .mat)", field="files")
            _check_inflated_size(base, data, settings.max_upload_inflated_bytes)
            if base in seen:
                raise DatasetError(422, "invalid_request", f"{base}: sent twice", field="files")
            seen.add(base)
            path = Path(tmp) / base
            try:
                path.write_bytes(data)
            except OSError as exc:  # a full disk or a file-size limit: refused, nothing kept
                if exc.errno in (errno.ENOSPC, errno.EFBIG, errno.EDQUOT):
                    raise DatasetError(507, "storage_full", f"{base}: no room to check it ({exc.strerror})",
                                       field="files") from None
                raise
            try:
                read_recording(path, label_for(path, Path(tmp)))
            except ArmDetectionError:
                pass  # a readable file whose arm the build must be told (options.arm)
            except FpcaError as exc:
                message = str(exc).replace(str(path), base)
                raise DatasetError(422, "invalid_request", f"not a readable recording: {message}",
                                   field="files") from None
            path.unlink()
            out.append((base, data))
    return out


_CHUNK = 1 << 16
_MAT_COMPRESSED = 15  # miCOMPRESSED: a zlib stream holding one variable


def _inflated_size(stream: bytes, limit: int, wbits: int) -> int:
    """Bytes ``stream`` inflates to, counted in bounded steps; stops just past ``limit`` (a bomb is never
    inflated whole). Unreadable streams count as 0: the reader reports them."""
    inflater = zlib.decompressobj(wbits)
    total = 0
    pending = stream
    try:
        while pending and total <= limit:
            total += len(inflater.decompress(pending, _CHUNK))
            pending = inflater.unconsumed_tail
            if inflater.eof and inflater.unused_data and wbits == 47:  # another gzip member follows
                pending, inflater = inflater.unused_data, zlib.decompressobj(wbits)
    except zlib.error:
        return total
    return total


def _mat_inflated_size(data: bytes, limit: int) -> int:
    """The inflated size of a MAT v5 file's compressed variables (walking the element tags after the
    128-byte header)."""
    if len(data) < 128 or data[126:128] not in (b"IM", b"MI"):
        return 0  # not MAT v5 (v4, v7.3/HDF5 or not a MAT file): the reader decides
    order = "<" if data[126:128] == b"IM" else ">"
    total, pos = 0, 128
    while pos + 8 <= len(data) and total <= limit:
        kind, size = struct.unpack(f"{order}II", data[pos:pos + 8])
        if kind == _MAT_COMPRESSED:
            total += _inflated_size(data[pos + 8:pos + 8 + size], limit - total, 15)
        pos += 8 + size + (-size % 8 if kind != _MAT_COMPRESSED else 0)
    return total


def _check_inflated_size(name: str, data: bytes, limit: int) -> None:
    lower = name.lower()
    if lower.endswith(".gz") or data[:2] == b"\x1f\x8b":
        inflated = _inflated_size(data, limit, 47)
    elif lower.endswith(".mat"):
        inflated = _mat_inflated_size(data, limit)
    else:
        return
    if inflated > limit:
        raise DatasetError(413, "too_large", f"{name}: inflates to more than {limit} bytes (at most "
                                             f"{limit} decompressed per file)", field="files")


def check_server_side(spec: str) -> None:
    """A server-side dataset reference names folders inside the data root: no ``.`` or ``..`` segment."""
    if any(part in {".", ".."} for part in spec.split("/")):
        raise DatasetError(422, "invalid_request", f"dataset {spec!r}: '.' and '..' are not dataset names",
                           field="dataset")


def _inside(path: Path, root: Path) -> Path:
    """``path`` with symlinks resolved, refused when it lies outside ``root``."""
    resolved = path.resolve()
    if not resolved.is_relative_to(root.resolve()):
        raise DatasetError(422, "invalid_request", f"{path.name}: resolves outside the data root ({root})",
                           field="dataset")
    return resolved


def is_server_side(spec: str) -> bool:
    return spec.split("/", 1)[0] in SERVER_SIDE


def load_server_side(spec: str, settings: Settings, styles: Sequence[str] | None, motion: str,
                     progress: Callable[[Iterable[Any]], Iterable[Any]] | None = None,
                     arm: ArmSelection | None = None) -> MotionSet:
    """A server-side dataset from the data root: ``bandai-namco-2[/<motion>]`` or ``west``."""
    from fpca.datasets.bandai import list_bandai
    from fpca.datasets.location import data_root
    from fpca.datasets.west import load_west

    check_server_side(spec)
    folder, _, sub = spec.partition("/")
    if folder in {"west", "west-cyberglove"}:
        west = data_root(settings.data, dataset="west-cyberglove")
        _inside(west / "west-cyberglove", west)
        ms = load_west(west)
        return ms if not styles else MotionSet(t for t in ms if t.label in set(styles))
    root = data_root(settings.data, dataset="bandai-namco-2")
    files = [_inside(f.path, root) for f in list_bandai(root, sub or motion, styles)]
    if not files:
        raise DatasetError(404, "not_found", f"no recordings of {spec!r} under {root}", field="dataset")
    return load_files(files, root, progress, arm)


def load_uploaded(files: list[dict[str, Any]], blob_path: Callable[[str], Path], styles: Sequence[str] | None,
                  progress: Callable[[Iterable[Any]], Iterable[Any]] | None = None,
                  arm: ArmSelection | None = None) -> MotionSet:
    """An uploaded dataset: its blobs under their original names (links in a temporary folder)."""
    with tempfile.TemporaryDirectory(prefix="fpca-build-") as tmp:
        links = []
        for f in files:
            link = Path(tmp) / f["name"]
            link.symlink_to(blob_path(f["sha256"]))
            links.append(link)
        ms = load_files(links, Path(tmp), progress, arm)
    if styles:
        chosen = MotionSet(t for t in ms if t.label in set(styles))
        return chosen
    return ms
