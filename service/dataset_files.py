"""Datasets a build can read: uploaded recordings (content-addressed blobs) or a folder under the data root.

A build's ``dataset`` is an uploaded dataset id (``ds-...``) or a server-side dataset ``<folder>/<motion>``
(``bandai-namco-2/raise-up-right-hand``) or ``west``. Uploads are checked file by file before they are
stored: each must be a recording the readers accept (a clear 422 naming the file and line otherwise), within
the size, count and frame limits (413), and compressed content (``.bvh.gz``, zlib-compressed MAT variables) is
inflated in bounded steps first, so a gzip bomb is a 413 after at most ``max_upload_inflated_bytes``. A
server-side dataset never leaves the data root: ``.`` and ``..`` are refused, and every file, symlinks
resolved, must lie under the root. No message names a path on the server: errors name the file as the client
sent it (:func:`scrub_paths`).

Where an upload is checked (:func:`check_isolated`): names, count and sizes while its files are written to a
temporary folder (:class:`UploadFolder`); then decompression, frame counts and parsing in a child process, one
upload at a time, with a deadline (``FPCA_UPLOAD_TIMEOUT_S``) and an address-space limit
(:data:`CHECK_MEMORY_BYTES`): past either, the child is killed and the upload is a 413 naming the file being
checked. Parsing is CPU-bound Python holding the GIL, and a recording within every size limit can be costly to
parse (a 326 KB ``.bvh.gz`` of 940,000 frames took 10-18 s and 1.2 GB): in the server's process it froze
``/v1/health`` for that long, and a thread would only bound it by the frame limit, neither stopping it nor
bounding its memory. The child is forked from a forkserver that has the readers imported (started at the first
upload, about a second; each check then starts in milliseconds), not from the server (whose threads and sockets
a fork would copy).
"""

from __future__ import annotations

import errno
import logging
import math
import multiprocessing as mp
import os
import re
import resource
import shutil
import signal
import struct
import tempfile
import threading
import time
import zlib
from collections.abc import Callable, Iterable, Sequence
from multiprocessing.connection import Connection
from pathlib import Path, PurePosixPath
from types import TracebackType
from typing import IO, Any

from fpca.datasets.recordings import is_recording_name, label_for, load_files, read_recording
from fpca.errors import FpcaError
from fpca.io.arm import ArmSelection
from fpca.io.skeleton import ArmDetectionError
from fpca.motion import MotionSet
from service.settings import Settings

SERVER_SIDE = {"bandai-namco-2", "west", "west-cyberglove"}
MAX_NAME_BYTES = 200  # an uploaded file's name (UTF-8); file systems allow 255
# Frames of one uploaded recording: 55 min at 30 fps, 14 min at 120 fps (the Bandai raises have 35-159). A file
# within the byte limits can hold more (940,000 frames of a small skeleton in 326 KB of gzip); each frame costs
# the check and every later build memory and time, so this is the bound that matters for parsing.
MAX_UPLOAD_FRAMES = 100_000
# Address space a check may add to its process: the largest recording within the other limits (100 MB of BVH
# text, 76,000 frames of the Bandai skeleton) took 0.85 GB to parse.
CHECK_MEMORY_BYTES = 2 << 30
log = logging.getLogger("fpca.service")


class DatasetError(Exception):
    """An upload or dataset reference that cannot be used: ``status`` 404, 413 or 422, ``code`` the slug."""

    def __init__(self, status: int, code: str, message: str, field: str | None = None) -> None:
        super().__init__(message)
        self.status, self.code, self.field = status, code, field


def _refused(message: str, status: int = 422) -> DatasetError:
    return DatasetError(status, "too_large" if status == 413 else "invalid_request", message, field="files")


# ------------------------------------------------------------------------------------------ names and paths


def safe_name(name: str) -> str:
    """The file name of an upload without any directory part (``../x.bvh`` -> ``x.bvh``); 422 naming
    ``files`` for a name no file can have (empty, ``.``, ``..``, control characters, over 200 bytes)."""
    base = PurePosixPath(name.replace("\\", "/")).name
    if not base or base in {".", ".."}:
        raise _refused(f"not a file name: {name[:80]!r}")
    if any(ord(c) < 32 or ord(c) == 127 for c in base):
        raise _refused(f"file name {base[:80]!r} holds control characters")
    if len(base.encode("utf-8", "surrogatepass")) > MAX_NAME_BYTES:
        raise _refused(f"file name {base[:40]!r}... is {len(base)} characters long; at most {MAX_NAME_BYTES} "
                       "bytes (UTF-8)")
    return base


_ABSOLUTE = re.compile(r"(?<![\w.~-])/(?!v1/)(?:[^\s'\"/:,;()\[\]]+/){2,}([^\s'\"/:,;()\[\]]*)")


def scrub_paths(message: str, known: Iterable[tuple[str | Path | None, str]] = ()) -> str:
    """``message`` without a path of the server: each known ``(prefix, as the client knows it)`` replaced, then
    any other absolute path of three or more segments cut to its last (the file's name)."""
    for prefix, shown in known:
        if prefix:
            text = str(prefix).rstrip("/")
            message = message.replace(text + "/", shown + "/" if shown else "").replace(text, shown or ".")
    return _ABSOLUTE.sub(lambda m: m.group(1), message)


# ------------------------------------------------------------------------------------------ an upload's files


class UploadFolder:
    """The files of one upload in a temporary folder, checked while they are written: names (:func:`safe_name`,
    recording suffixes, no duplicates), count, size per file and in total (413 as soon as one is passed)."""

    def __init__(self, settings: Settings) -> None:
        self.settings = settings
        self.path = Path(tempfile.mkdtemp(prefix="fpca-upload-"))
        self.names: list[str] = []
        self.total = 0

    def __enter__(self) -> UploadFolder:
        return self

    def __exit__(self, kind: type[BaseException] | None, exc: BaseException | None, tb: TracebackType | None) -> None:
        self.close()

    def close(self) -> None:
        shutil.rmtree(self.path, ignore_errors=True)

    def files(self) -> list[tuple[str, Path]]:
        return [(name, self.path / name) for name in self.names]

    def add(self, name: str, source: IO[bytes]) -> str:
        """Copy one file (read from ``source``) under its safe name; that name."""
        limits = self.settings
        base = safe_name(name)
        if not is_recording_name(base):
            raise _refused(f"{base}: not a recording (accepted: .bvh, .bvh.gz, .csv, .mat, .mcap)")
        if base in self.names:
            raise _refused(f"{base}: sent twice")
        if len(self.names) >= limits.max_upload_files:
            raise _refused(f"more than {limits.max_upload_files} files; at most {limits.max_upload_files} per "
                           "upload", 413)
        size = 0
        try:
            with open(self.path / base, "xb") as out:
                while chunk := source.read(1 << 20):
                    size += len(chunk)
                    self.total += len(chunk)
                    if size > limits.max_upload_file_bytes:
                        raise _refused(f"{base}: more than {limits.max_upload_file_bytes} bytes; at most "
                                       f"{limits.max_upload_file_bytes} per file", 413)
                    if self.total > limits.max_upload_bytes:
                        raise _refused(f"more than {limits.max_upload_bytes} bytes; at most "
                                       f"{limits.max_upload_bytes} per upload", 413)
                    out.write(chunk)
        except OSError as exc:  # a full disk or a file-size limit: refused, nothing kept
            if exc.errno in (errno.ENOSPC, errno.EFBIG, errno.EDQUOT):
                raise DatasetError(507, "storage_full", f"{base}: no room to check it ({exc.strerror})",
                                   field="files") from None
            raise
        self.names.append(base)
        return base

    def add_bytes(self, name: str, data: bytes) -> str:
        import io

        return self.add(name, io.BytesIO(data))


def check_upload(files: Sequence[tuple[str, bytes]], settings: Settings) -> list[tuple[str, bytes]]:
    """The uploaded files ``(name, bytes)``, each checked to be a readable recording within the limits, in this
    process (the service checks in a child process: :func:`check_isolated`)."""
    with UploadFolder(settings) as folder:
        for name, data in files:
            folder.add_bytes(name, data)
        check_folder(folder)
        return [(name, path.read_bytes()) for name, path in folder.files()]


def check_folder(folder: UploadFolder) -> None:
    """Every file of ``folder`` is a recording the readers accept, within the decompressed-size and frame limits
    (:func:`check_recording`); the first that is not is a DatasetError naming it."""
    if not folder.names:
        raise _refused("no files: send one or more recordings in the form field 'files'")
    for name, path in folder.files():
        check_recording(name, path, folder.settings)


def check_recording(name: str, path: Path, settings: Settings) -> None:
    """One uploaded file (``name`` as sent, ``path`` its copy): decompressed size, frame count, and readable."""
    data = path.read_bytes()
    _check_inflated_size(name, data, settings.max_upload_inflated_bytes)
    _check_frames(name, data)
    del data
    try:
        trials = read_recording(path, label_for(path, path.parent))
    except ArmDetectionError:
        return  # a readable file whose arm the build must be told (options.arm)
    except FpcaError as exc:
        message = scrub_paths(str(exc), [(path, name), (path.parent, "")])
        raise _refused(f"not a readable recording: {message}") from None
    for trial in trials:
        if trial.data.shape[0] > MAX_UPLOAD_FRAMES:
            raise _refused(f"{name}: {trial.data.shape[0]} frames; at most {MAX_UPLOAD_FRAMES} per recording", 413)


_FRAMES = re.compile(rb"(?im)^[ \t]*frames[ \t]*:[ \t]*([0-9]{1,12})[ \t]*\r?$")
_MOTION = re.compile(rb"(?im)^[ \t]*motion[ \t]*\r?$")


def _check_frames(name: str, data: bytes) -> None:
    """413 for a BVH whose header declares, or a CSV that holds, more than :data:`MAX_UPLOAD_FRAMES` frames,
    found before parsing (the readers parse as many as a BVH declares)."""
    lower = name.lower()
    if lower.endswith(".csv"):
        rows = data.count(b"\n")
        if rows > MAX_UPLOAD_FRAMES + 1:
            raise _refused(f"{name}: {rows} rows; at most {MAX_UPLOAD_FRAMES} frames per recording", 413)
        return
    if lower.endswith(".mat"):
        return  # counted once read (check_recording)
    head = _inflated_head(data, 4 << 20) if data[:2] == b"\x1f\x8b" else data[:4 << 20]
    motion = _MOTION.search(head)
    found = _FRAMES.search(head, motion.end()) if motion is not None else None
    if found is not None and int(found.group(1)) > MAX_UPLOAD_FRAMES:
        raise _refused(f"{name}: declares {int(found.group(1))} frames; at most {MAX_UPLOAD_FRAMES} per recording",
                       413)


def _inflated_head(stream: bytes, size: int) -> bytes:
    """The first ``size`` bytes ``stream`` (gzip) inflates to, or fewer (never more inflated)."""
    inflater = zlib.decompressobj(47)
    try:
        return inflater.decompress(stream, size)
    except zlib.error:
        return b""


# ------------------------------------------------------------------------------------------ the check's process

_CHECKS = threading.Lock()  # one check at a time: one child's memory at most


def check_isolated(folder: UploadFolder) -> None:
    """:func:`check_folder` in a child process, bounded in time (``upload_timeout_s``) and address space
    (:data:`CHECK_MEMORY_BYTES`); past either the child is killed and the upload is a 413 naming the file it
    was checking. Blocks the calling thread (not an event loop) until the answer."""
    if not folder.names:
        raise _refused("no files: send one or more recordings in the form field 'files'")
    settings = folder.settings
    timeout = settings.upload_timeout_s
    limits: dict[str, int | float] = {"max_upload_inflated_bytes": settings.max_upload_inflated_bytes,
                                      "upload_timeout_s": timeout, "memory": CHECK_MEMORY_BYTES}
    with _CHECKS:
        log.info("checking %d uploaded file(s) in a child process", len(folder.names))
        ctx = _forkserver()
        reader, writer = ctx.Pipe(duplex=False)
        process = ctx.Process(target=_check_main, args=(writer, str(folder.path), folder.names, limits),
                              name="fpca-upload-check", daemon=True)
        process.start()  # (the first starts the forkserver: about a second, not counted)
        started = time.monotonic()
        writer.close()
        current = folder.names[0]
        try:
            while True:
                remaining = started + timeout - time.monotonic()
                if remaining <= 0 or not reader.poll(remaining):
                    raise _refused(f"{current}: checking it took longer than {timeout:g} s (FPCA_UPLOAD_TIMEOUT_S); "
                                   "send a shorter recording", 413)
                try:
                    message = reader.recv()
                except (EOFError, OSError):
                    process.join(5)
                    raise _refused(f"{current}: checking it needed more than {int(limits['memory']) >> 20} MiB or "
                                   f"{timeout:g} s (the check stopped with {_exit(process.exitcode)}); send a "
                                   "shorter recording", 413) from None
                if message[0] == "checking":
                    current = message[1]
                elif message[0] == "ok":
                    log.info("checked %d uploaded file(s) in %.2f s", len(folder.names), time.monotonic() - started)
                    return
                else:
                    _, status, code, text, field = message
                    raise DatasetError(status, code, text, field)
        finally:
            if process.is_alive():
                process.kill()
            process.join(10)
            reader.close()


def _exit(code: int | None) -> str:
    if code is not None and code < 0:
        try:
            return signal.Signals(-code).name
        except ValueError:
            pass
    return f"exit code {code}"


_PRELOAD = ["service.dataset_files", "fpca.io.arm", "fpca.io.bvh", "fpca.io.glove_csv", "fpca.io.west_mat",
            "fpca.io.mcap_bag"]


def _forkserver() -> Any:
    ctx = mp.get_context("forkserver")
    ctx.set_forkserver_preload(_PRELOAD)
    return ctx


def _check_main(conn: Connection, folder: str, names: list[str], limits: dict[str, Any]) -> None:
    """The child: bound itself, check each file, tell the parent (``checking``, ``ok`` or ``error``)."""
    memory = int(limits["memory"])
    _limit_self(float(limits["upload_timeout_s"]), memory)
    settings = Settings.model_construct(max_upload_inflated_bytes=limits["max_upload_inflated_bytes"])
    name = names[0]
    try:
        for name in names:
            conn.send(("checking", name))
            check_recording(name, Path(folder) / name, settings)
        conn.send(("ok",))
    except DatasetError as exc:
        conn.send(("error", exc.status, exc.code, str(exc), exc.field))
    except MemoryError:
        conn.send(("error", 413, "too_large", f"{name}: checking it needs more than {memory >> 20} MiB; send a "
                                              "shorter recording", "files"))
    except Exception as exc:  # noqa: BLE001 - a reader's unexpected failure is the file's problem, told
        message = scrub_paths(str(exc), [(Path(folder) / name, name), (folder, "")])
        conn.send(("error", 422, "invalid_request", f"{name}: not a readable recording ({type(exc).__name__}: "
                                                    f"{message[:300]})", "files"))
    finally:
        conn.close()


def _limit_self(timeout: float, memory: int) -> None:
    """Die with the forkserver (which dies with the service), yield the CPU to plans, and bound this process's
    address space (what it has plus ``memory``, :data:`CHECK_MEMORY_BYTES`) and CPU time (a second bound to the
    parent's deadline, should the parent be gone)."""
    try:
        import ctypes

        ctypes.CDLL("libc.so.6", use_errno=True).prctl(1, signal.SIGKILL)  # PR_SET_PDEATHSIG
    except OSError:  # pragma: no cover - not Linux
        pass
    os.nice(10)
    with open("/proc/self/statm") as statm:
        size = int(statm.read().split()[0]) * os.sysconf("SC_PAGE_SIZE")
    resource.setrlimit(resource.RLIMIT_AS, (size + memory, size + memory))
    cpu = math.ceil(timeout) + 2
    resource.setrlimit(resource.RLIMIT_CPU, (cpu, cpu + 2))


# ------------------------------------------------------------------------------------------ decompressed size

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


def server_folder(spec: str) -> str:
    """The data-root folder of a server-side dataset (``bandai-namco-2`` or ``west-cyberglove``)."""
    return "west-cyberglove" if spec.split("/", 1)[0] in {"west", "west-cyberglove"} else "bandai-namco-2"


def check_server_side(spec: str, motion: str | None = None) -> None:
    """A server-side dataset reference names folders inside the data root: no ``.`` or ``..`` segment (in the
    dataset or the motion)."""
    if any(part in {".", ".."} for part in spec.split("/")):
        raise DatasetError(422, "invalid_request", f"dataset {spec!r}: '.' and '..' are not dataset names",
                           field="dataset")
    if motion in {".", ".."}:
        raise DatasetError(422, "invalid_request", f"motion {motion!r}: '.' and '..' are not motion names",
                           field="options.motion")


def _inside(path: Path, root: Path) -> Path:
    """``path`` with symlinks resolved, refused when it lies outside ``root``."""
    resolved = path.resolve()
    if not resolved.is_relative_to(root.resolve()):
        raise DatasetError(422, "invalid_request", f"{path.name}: resolves outside the data root",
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

    folder, _, sub = spec.partition("/")
    check_server_side(spec, sub or motion)
    if folder in {"west", "west-cyberglove"}:
        west = data_root(settings.data, dataset="west-cyberglove")
        _inside(west / "west-cyberglove", west)
        ms = load_west(west)
        return ms if not styles else MotionSet(t for t in ms if t.label in set(styles))
    root = data_root(settings.data, dataset="bandai-namco-2")
    files = [_inside(f.path, root) for f in list_bandai(root, sub or motion, styles)]
    if not files:
        raise DatasetError(404, "not_found", f"no recordings of {spec!r}", field="dataset")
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
