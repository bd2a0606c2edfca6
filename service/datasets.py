"""Datasets a build can read: uploaded recordings (content-addressed blobs) or a folder under the data root.

A build's ``dataset`` is an uploaded dataset id (``ds-...``) or a server-side dataset ``<folder>/<motion>``
(``bandai-namco-2/raise-up-right-hand``) or ``west``. Uploads are checked file by file before they are
stored: each must be a recording the readers accept (a clear 422 naming the file and line otherwise), within
the size and count limits (413).
"""

from __future__ import annotations

import errno
import tempfile
from collections.abc import Callable, Iterable, Sequence
from pathlib import Path, PurePosixPath
from typing import Any

from fpca.datasets.recordings import is_recording_name, label_for, load_files, read_recording
from fpca.errors import FpcaError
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
            except FpcaError as exc:
                message = str(exc).replace(str(path), base)
                raise DatasetError(422, "invalid_request", f"not a readable recording: {message}",
                                   field="files") from None
            path.unlink()
            out.append((base, data))
    return out


def is_server_side(spec: str) -> bool:
    return spec.split("/", 1)[0] in SERVER_SIDE


def load_server_side(spec: str, settings: Settings, styles: Sequence[str] | None, motion: str,
                     progress: Callable[[Iterable[Any]], Iterable[Any]] | None = None) -> MotionSet:
    """A server-side dataset from the data root: ``bandai-namco-2[/<motion>]`` or ``west``."""
    from fpca.datasets.bandai import list_bandai
    from fpca.datasets.location import data_root
    from fpca.datasets.west import load_west

    folder, _, sub = spec.partition("/")
    if folder in {"west", "west-cyberglove"}:
        ms = load_west(data_root(settings.data, dataset="west-cyberglove"))
        return ms if not styles else MotionSet(t for t in ms if t.label in set(styles))
    root = data_root(settings.data, dataset="bandai-namco-2")
    files = [f.path for f in list_bandai(root, sub or motion, styles)]
    if not files:
        raise DatasetError(404, "not_found", f"no recordings of {spec!r} under {root}", field="dataset")
    return load_files(files, root, progress)


def load_uploaded(files: list[dict[str, Any]], blob_path: Callable[[str], Path], styles: Sequence[str] | None,
                  progress: Callable[[Iterable[Any]], Iterable[Any]] | None = None) -> MotionSet:
    """An uploaded dataset: its blobs under their original names (links in a temporary folder)."""
    with tempfile.TemporaryDirectory(prefix="fpca-build-") as tmp:
        links = []
        for f in files:
            link = Path(tmp) / f["name"]
            link.symlink_to(blob_path(f["sha256"]))
            links.append(link)
        ms = load_files(links, Path(tmp), progress)
    if styles:
        chosen = MotionSet(t for t in ms if t.label in set(styles))
        return chosen
    return ms
