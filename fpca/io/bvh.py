"""BVH motion capture: parsing (plain or gzip), the skeleton, forward kinematics, and writing back.

Conventions (the BVH de-facto standard, as Biovision and Blender read it):

- Euler rotation channels are *intrinsic* rotations in the order listed: ``Zrotation Xrotation Yrotation``
  means ``R = Rz @ Rx @ Ry`` (``scipy`` ``Rotation.from_euler("ZXY", ..., degrees=True)``).
- A joint's local translation is its OFFSET, replaced by its position channels when it has them.
- Global transform of a joint = parent's global transform @ (translation, rotation) of the joint.
"""

from __future__ import annotations

import gzip
import io
import re
import zlib
from collections.abc import Sequence
from dataclasses import dataclass, field, replace
from pathlib import Path

import numpy as np
from scipy.spatial.transform import Rotation

from fpca.arrays import FloatArray
from fpca.errors import DataNotFoundError, InputError

POSITION_CHANNELS = ("Xposition", "Yposition", "Zposition")
ROTATION_CHANNELS = ("Xrotation", "Yrotation", "Zrotation")
VALID_CHANNELS = frozenset(POSITION_CHANNELS + ROTATION_CHANNELS)


@dataclass(frozen=True)
class Joint:
    """One joint of the hierarchy.

    ``offset`` is in the file's length unit, ``channels`` as listed in the file, ``end_site`` the offset of
    an End Site child (or None), ``parent`` the index of the parent joint (-1 for the root).
    """

    name: str
    parent: int
    offset: tuple[float, float, float]
    channels: tuple[str, ...]
    end_site: tuple[float, float, float] | None = None

    @property
    def rotation_order(self) -> str:
        """Intrinsic Euler order of the rotation channels, e.g. ``"ZXY"`` ('' if none)."""
        return "".join(c[0] for c in self.channels if c in ROTATION_CHANNELS)


@dataclass(frozen=True)
class Skeleton:
    """The hierarchy: joints in file order (parents before children) and each joint's first column."""

    joints: tuple[Joint, ...]
    columns: tuple[int, ...] = field(init=False)

    def __post_init__(self) -> None:
        starts, col = [], 0
        for j in self.joints:
            starts.append(col)
            col += len(j.channels)
        object.__setattr__(self, "columns", tuple(starts))

    @property
    def n_channels(self) -> int:
        return sum(len(j.channels) for j in self.joints)

    @property
    def names(self) -> tuple[str, ...]:
        return tuple(j.name for j in self.joints)

    def index(self, name: str) -> int:
        for i, j in enumerate(self.joints):
            if j.name == name:
                return i
        raise KeyError(name)

    def children(self, i: int) -> tuple[int, ...]:
        return tuple(k for k, j in enumerate(self.joints) if j.parent == i)

    def chain(self, i: int) -> tuple[int, ...]:
        """Joint indices from the root down to joint ``i``."""
        out = []
        while i >= 0:
            out.append(i)
            i = self.joints[i].parent
        return tuple(reversed(out))


@dataclass(frozen=True, eq=False)
class BvhMotion:
    """A parsed BVH file.

    Attributes
    ----------
    skeleton : Skeleton
    frames : array, shape (n_frames, n_channels)
        Channel values as in the file (lengths in the file's unit, angles in degrees). Read-only.
    frame_time : float, seconds
    source : str
    """

    skeleton: Skeleton
    frames: FloatArray
    frame_time: float
    source: str = ""

    def __post_init__(self) -> None:
        frames = np.array(self.frames, dtype=np.float64)
        frames.setflags(write=False)
        object.__setattr__(self, "frames", frames)

    @property
    def n_frames(self) -> int:
        return int(self.frames.shape[0])

    @property
    def frame_rate(self) -> float:
        return 1.0 / self.frame_time

    def channels_of(self, joint: str | int) -> tuple[int, tuple[str, ...]]:
        """(first column, channel names) of a joint."""
        i = joint if isinstance(joint, int) else self.skeleton.index(joint)
        return self.skeleton.columns[i], self.skeleton.joints[i].channels

    def local_rotations(self, joint: str | int) -> Rotation:
        """Per-frame rotation of a joint relative to its parent (n_frames rotations)."""
        start, channels = self.channels_of(joint)
        cols = [start + k for k, c in enumerate(channels) if c in ROTATION_CHANNELS]
        if not cols:
            return Rotation.identity(self.n_frames)
        order = "".join(channels[c - start][0] for c in cols)
        return Rotation.from_euler(order.upper(), self.frames[:, cols], degrees=True)

    def local_translations(self, joint: int) -> FloatArray:
        """Per-frame translation of a joint in its parent's frame, shape (n_frames, 3)."""
        j = self.skeleton.joints[joint]
        out = np.tile(np.asarray(j.offset, dtype=np.float64), (self.n_frames, 1))
        start = self.skeleton.columns[joint]
        for k, c in enumerate(j.channels):
            if c in POSITION_CHANNELS:
                out[:, POSITION_CHANNELS.index(c)] = self.frames[:, start + k]
        return out

    def with_frames(self, frames: FloatArray) -> BvhMotion:
        """A copy with new channel values (same skeleton)."""
        return replace(self, frames=frames)


def forward_kinematics(motion: BvhMotion, joints: Sequence[str] | None = None) -> dict[str, FloatArray]:
    """Global joint positions per frame.

    Returns
    -------
    dict joint name -> array, shape (n_frames, 3), in the file's length unit. Only the requested joints
    (and their ancestors, computed once) are evaluated; all joints when ``joints`` is None.
    """
    sk = motion.skeleton
    wanted = range(len(sk.joints)) if joints is None else [sk.index(n) for n in joints]
    needed = sorted({i for w in wanted for i in sk.chain(w)})
    rot: dict[int, Rotation] = {}
    pos: dict[int, FloatArray] = {}
    for i in needed:
        parent = sk.joints[i].parent
        local_r, local_t = motion.local_rotations(i), motion.local_translations(i)
        if parent < 0:
            rot[i], pos[i] = local_r, local_t
        else:
            pos[i] = pos[parent] + rot[parent].apply(local_t)
            rot[i] = rot[parent] * local_r
    return {sk.joints[i].name: pos[i] for i in wanted}


# --------------------------------------------------------------------------------------------- reading

# Limits of what the reader accepts (an InputError names the one exceeded); they bound its time and memory.
MAX_FILE_BYTES = 64 * 2**20  # a file on disk, compressed or not
MAX_TEXT_BYTES = 128 * 2**20  # the BVH text after decompression (a gzip bomb stops here)
MAX_JOINTS = 1024
MAX_DEPTH = 256  # nesting of JOINT blocks
MAX_FRAMES = 1_000_000  # declared frame count (~2.3 h at 120 fps)
MAX_ABS_VALUE = 1e9  # any offset or channel value (degrees or the file's length unit)
MIN_FRAME_TIME = 1e-6  # s (1 MHz)
MAX_FRAME_TIME = 60.0  # s


def read_bvh(path: str | Path) -> BvhMotion:
    """Read a ``.bvh`` or ``.bvh.gz`` file (gzip is recognised by its magic bytes, whatever the name).

    Raises
    ------
    DataNotFoundError
        The file does not exist (an :class:`~fpca.errors.InputError` too).
    InputError
        Naming the file (and the line, for a problem in the text): a malformed hierarchy, a missing MOTION
        section, a bad channel count, a truncated or non-numeric frame, a value out of range, or a limit
        exceeded (:data:`MAX_FILE_BYTES`, :data:`MAX_TEXT_BYTES`, :data:`MAX_JOINTS`, :data:`MAX_DEPTH`,
        :data:`MAX_FRAMES`, :data:`MAX_ABS_VALUE`).
    """
    path = Path(path)
    return parse_bvh_bytes(_file_bytes(path), source=str(path))


def parse_bvh_bytes(raw: bytes, source: str = "<bytes>") -> BvhMotion:
    """Parse BVH file content (plain or gzip); the checks and errors of :func:`read_bvh` after the file is read."""
    if raw[:2] == b"\x1f\x8b":
        raw = gunzip_bounded(raw, source)
    return parse_bvh(_decoded(raw, source), source=source)


def _file_bytes(path: Path) -> bytes:
    """The file's bytes, at most :data:`MAX_FILE_BYTES` (more is an error)."""
    try:
        with path.open("rb") as fh:
            raw = fh.read(MAX_FILE_BYTES + 1)
    except FileNotFoundError:
        raise DataNotFoundError("file not found", source=path) from None
    except OSError as exc:
        raise InputError(f"cannot read as BVH text ({exc.strerror or exc})", source=path) from None
    if len(raw) > MAX_FILE_BYTES:
        raise InputError(f"file larger than the limit of {MAX_FILE_BYTES} bytes", source=path)
    return raw


def gunzip_bounded(raw: bytes, source: str | Path, limit: int = MAX_TEXT_BYTES) -> bytes:
    """Decompress gzip data (one or more members) to at most ``limit`` bytes; more is an error (a bomb)."""
    out = bytearray()
    data = raw
    while data:
        if data[:2] != b"\x1f\x8b":
            raise InputError("cannot read as BVH text (bytes after the gzip data)", source=source)
        inflater = zlib.decompressobj(wbits=31)
        try:
            out += inflater.decompress(data, limit - len(out) + 1)
        except zlib.error as exc:
            raise InputError(f"cannot read as BVH text (corrupt gzip: {exc})", source=source) from None
        if len(out) > limit:
            raise InputError(f"decompresses to more than the limit of {limit} bytes", source=source)
        if not inflater.eof:
            raise InputError("cannot read as BVH text (gzip data truncated)", source=source)
        data = inflater.unused_data
    return bytes(out)


def _decoded(raw: bytes, source: str | Path) -> str:
    if len(raw) > MAX_TEXT_BYTES:
        raise InputError(f"text larger than the limit of {MAX_TEXT_BYTES} bytes", source=source)
    try:
        return raw.decode("utf-8-sig")
    except UnicodeDecodeError as exc:
        line = raw.count(b"\n", 0, exc.start) + 1
        raise InputError(f"cannot read as BVH text (not UTF-8: byte {raw[exc.start]:#04x})", source=source,
                         line=line) from None


def parse_bvh(text: str, source: str = "<string>") -> BvhMotion:
    """Parse BVH text; see :func:`read_bvh`. Every error names ``source`` and the line."""
    lines = text.splitlines()
    parser = _HierarchyParser(lines, source)
    skeleton, motion_line = parser.parse()
    frames, frame_time = _parse_motion(lines, motion_line, skeleton, source)
    return BvhMotion(skeleton=skeleton, frames=frames, frame_time=frame_time, source=source)


_COUNT = re.compile(r"[0-9]{1,3}")


class _HierarchyParser:
    """Recursive-descent parser of the HIERARCHY block, reading tokens lazily and tracking line numbers.

    Tokens are produced only as the grammar asks for them, so a malformed hierarchy fails after a bounded
    amount of work whatever follows it; nesting is bounded by :data:`MAX_DEPTH` and joints by
    :data:`MAX_JOINTS`. A joint name is everything after ``ROOT`` / ``JOINT`` on its line up to ``{`` (names
    with spaces, such as ``Bip01 R UpperArm``, are kept whole).
    """

    def __init__(self, lines: list[str], source: str) -> None:
        self.lines = lines
        self.source = source
        self.motion_line = -1
        self.line_no = 0  # lines consumed
        self.pending: list[tuple[str, int]] = []
        self.last_line = 1
        self.joints: list[Joint] = []

    def _fill(self) -> bool:
        """Tokens of the next non-empty line before MOTION; False at MOTION or the end."""
        while not self.pending:
            if self.motion_line >= 0 or self.line_no >= len(self.lines):
                return False
            line = self.lines[self.line_no]
            self.line_no += 1
            if line.strip().upper() == "MOTION":
                self.motion_line = self.line_no
                return False
            self.pending = [(tok, self.line_no) for tok in line.replace("{", " { ").replace("}", " } ").split()]
        return True

    def error(self, message: str, line: int | None = None) -> InputError:
        return InputError(message, source=self.source, line=line if line is not None else self.last_line)

    def peek(self) -> tuple[str, int] | None:
        return self.pending[0] if self._fill() else None

    def next(self, what: str) -> tuple[str, int]:
        if not self._fill():
            raise self.error(f"unexpected end of hierarchy while reading {what}")
        tok = self.pending.pop(0)
        self.last_line = tok[1]
        return tok

    def expect(self, word: str) -> int:
        tok, line = self.next(repr(word))
        if tok.upper() != word.upper():
            raise self.error(f"expected {word!r}, found {tok[:40]!r}", line)
        return line

    def number(self, what: str) -> float:
        tok, line = self.next(what)
        try:
            value = float(tok)
        except ValueError:
            raise self.error(f"{what}: expected a number, found {tok[:40]!r}", line) from None
        if not abs(value) <= MAX_ABS_VALUE:
            raise self.error(f"{what}: {tok[:40]} is not a finite number within +-{MAX_ABS_VALUE:g}", line)
        return value

    def parse(self) -> tuple[Skeleton, int]:
        if self.peek() is None and self.motion_line < 0:
            raise InputError("empty file: no HIERARCHY", source=self.source, line=1)
        self.expect("HIERARCHY")
        tok, line = self.next("ROOT")
        if tok.upper() != "ROOT":
            raise self.error(f"expected 'ROOT', found {tok[:40]!r}", line)
        self.joint(parent=-1, depth=0)
        extra = self.peek()
        if extra is not None:
            raise self.error(f"unexpected {extra[0][:40]!r} after the root joint's closing brace", extra[1])
        if self.motion_line < 0:
            raise self.error("no MOTION section (file truncated after the hierarchy?)", max(1, len(self.lines)))
        return Skeleton(tuple(self.joints)), self.motion_line

    def joint_name(self) -> tuple[str, int]:
        first, line = self.next("joint name")
        if first in {"{", "}"}:
            raise self.error("joint without a name", line)
        words = [first]
        while self.pending and self.pending[0][1] == line and self.pending[0][0] not in {"{", "}"}:
            words.append(self.pending.pop(0)[0])
        return " ".join(words), line

    def joint(self, parent: int, depth: int) -> None:
        if depth >= MAX_DEPTH:
            raise self.error(f"joints nested deeper than the limit of {MAX_DEPTH}")
        if len(self.joints) >= MAX_JOINTS:
            raise self.error(f"more than the limit of {MAX_JOINTS} joints")
        name, line = self.joint_name()
        if any(j.name == name for j in self.joints):
            raise self.error(f"duplicate joint name {name[:40]!r}", line)
        self.expect("{")
        self.expect("OFFSET")
        offset = (self.number("OFFSET x"), self.number("OFFSET y"), self.number("OFFSET z"))
        channels = self.channels(name)
        index = len(self.joints)
        self.joints.append(Joint(name, parent, offset, channels))
        while True:
            tok, line = self.next(f"the body of joint {name[:40]!r}")
            key = tok.upper()
            if key == "}":
                return
            if key == "JOINT":
                self.joint(parent=index, depth=depth + 1)
            elif key == "END":
                self.expect("Site")
                self.expect("{")
                self.expect("OFFSET")
                site = (self.number("End Site x"), self.number("End Site y"), self.number("End Site z"))
                self.expect("}")
                if self.joints[index].end_site is not None:
                    raise self.error(f"joint {name[:40]!r} has a second End Site", line)
                self.joints[index] = replace(self.joints[index], end_site=site)
            else:
                raise self.error(f"unexpected {tok[:40]!r} in joint {name[:40]!r}", line)

    def channels(self, joint: str) -> tuple[str, ...]:
        line = self.expect("CHANNELS")
        count_tok, _ = self.next("channel count")
        if not _COUNT.fullmatch(count_tok):
            raise self.error(f"joint {joint[:40]!r}: channel count must be an integer, found {count_tok[:40]!r}",
                             line)
        count = int(count_tok)
        names: list[str] = []
        while len(names) <= 6 and (tok := self.peek()) is not None and tok[0] in VALID_CHANNELS:
            names.append(self.next("channel")[0])
        if len(names) != count:
            raise self.error(
                f"joint {joint[:40]!r} declares {count} channels but lists {len(names)} ({' '.join(names)})", line
            )
        if count not in (0, 3, 6):
            raise self.error(f"joint {joint[:40]!r}: {count} channels; expected 3 or 6", line)
        if sum(c in ROTATION_CHANNELS for c in names) not in (0, 3) or len(set(names)) != len(names):
            raise self.error(f"joint {joint[:40]!r}: channels {names} are not 3 distinct rotations (+ positions)",
                             line)
        return tuple(names)


def _channel_name(skeleton: Skeleton, column: int) -> str:
    for j, start in zip(skeleton.joints, skeleton.columns, strict=True):
        if start <= column < start + len(j.channels):
            return f"{j.name}.{j.channels[column - start]}"
    return f"column {column}"


def _motion_header(lines: list[str], motion_line: int, source: str) -> tuple[int, float, int]:
    """(frame count, frame time, 0-based index of the line after the header), checked against the limits."""
    idx = motion_line  # 0-based index of the line after MOTION
    header: dict[str, tuple[str, int]] = {}
    while idx < len(lines) and len(header) < 2:
        line = lines[idx].strip()
        idx += 1
        if not line:
            continue
        key, _, value = line.partition(":")
        header[key.strip().lower()] = (value.strip(), idx)
    if "frames" not in header or "frame time" not in header:
        raise InputError("MOTION section lacks 'Frames:' or 'Frame Time:'", source=source, line=motion_line)
    count_text, count_line = header["frames"]
    if not _FRAME_COUNT.fullmatch(count_text):
        raise InputError(f"bad frame count {count_text[:40]!r}", source=source, line=count_line)
    n_frames = int(count_text)
    if not 1 <= n_frames <= MAX_FRAMES:
        raise InputError(f"frame count {n_frames} outside 1..{MAX_FRAMES}", source=source, line=count_line)
    time_text, time_line = header["frame time"]
    try:
        frame_time = float(time_text)
    except ValueError:
        raise InputError(f"bad frame time {time_text[:40]!r}", source=source, line=time_line) from None
    if not MIN_FRAME_TIME <= frame_time <= MAX_FRAME_TIME:
        raise InputError(f"frame time must be between {MIN_FRAME_TIME:g} and {MAX_FRAME_TIME:g} s, got {frame_time}",
                         source=source, line=time_line)
    return n_frames, frame_time, idx


_FRAME_COUNT = re.compile(r"[0-9]{1,12}")


def _parse_motion(lines: list[str], motion_line: int, skeleton: Skeleton, source: str) -> tuple[FloatArray, float]:
    n_channels = skeleton.n_channels
    n_frames, frame_time, idx = _motion_header(lines, motion_line, source)
    rows: list[tuple[int, str]] = []
    for n in range(idx + 1, len(lines) + 1):
        if lines[n - 1].strip():
            rows.append((n, lines[n - 1]))
            if len(rows) == n_frames:
                break
    if len(rows) < n_frames:
        raise InputError(f"truncated: header says {n_frames} frames, found {len(rows)}", source=source,
                         line=max(1, len(lines)))
    if n_channels == 0:
        raise InputError("the hierarchy declares no channels", source=source, line=motion_line)
    data = _frame_values(rows, n_channels, source)
    bad = ~(np.abs(data) <= MAX_ABS_VALUE)
    if bad.any():
        frame, col = np.argwhere(bad)[0]
        what = "non-finite value" if not np.isfinite(data[frame, col]) else "value out of range"
        raise InputError(f"{what} {data[frame, col]} in {_channel_name(skeleton, int(col))}", source=source,
                         line=rows[frame][0])
    return data, frame_time


def _frame_values(rows: list[tuple[int, str]], n_channels: int, source: str) -> FloatArray:
    """The frame rows as an array (n_frames, n_channels); an error naming the first bad line."""
    try:
        data = np.loadtxt(io.StringIO("\n".join(r for _, r in rows)), dtype=np.float64, ndmin=2, comments=None)
        if data.shape == (len(rows), n_channels):
            return np.asarray(data, dtype=np.float64)
    except ValueError:
        pass
    values = []
    for n, r in rows:  # slow path: name the first bad line (or read what numpy would not, e.g. other digits)
        parts = r.split()
        if len(parts) != n_channels:
            raise InputError(f"frame has {len(parts)} values, the hierarchy declares {n_channels} channels",
                             source=source, line=n)
        try:
            values.append([float(p) for p in parts])
        except ValueError:
            raise InputError(f"non-numeric value in frame: {r[:60]!r}", source=source, line=n) from None
    return np.asarray(values, dtype=np.float64).reshape(len(rows), n_channels)


# --------------------------------------------------------------------------------------------- writing


def format_bvh(motion: BvhMotion, precision: int = 6) -> str:
    """BVH text of a motion (hierarchy + frames)."""
    sk = motion.skeleton
    out = ["HIERARCHY"]

    def emit(i: int, depth: int) -> None:
        j, pad = sk.joints[i], "\t" * depth
        out.append(f"{pad}{'ROOT' if j.parent < 0 else 'JOINT'} {j.name}")
        out.append(f"{pad}{{")
        out.append(f"{pad}\tOFFSET {' '.join(_exact(v) for v in j.offset)}")
        out.append(f"{pad}\tCHANNELS {len(j.channels)} {' '.join(j.channels)}")
        for c in sk.children(i):
            emit(c, depth + 1)
        if j.end_site is not None:
            out.extend([f"{pad}\tEnd Site", f"{pad}\t{{",
                        f"{pad}\t\tOFFSET {' '.join(_exact(v) for v in j.end_site)}", f"{pad}\t}}"])
        out.append(f"{pad}}}")

    for r in (i for i, j in enumerate(sk.joints) if j.parent < 0):
        emit(r, 0)
    out += ["MOTION", f"Frames:\t{motion.n_frames}", f"Frame Time:\t{motion.frame_time:.7g}"]
    out += [" ".join(_num(v, precision) for v in row) for row in motion.frames[:, _depth_first_columns(sk)]]
    return "\n".join(out) + "\n"


def _depth_first_columns(sk: Skeleton) -> list[int]:
    """Frame columns in the order the hierarchy is written (depth first), whatever the joints' order."""
    order: list[int] = []

    def visit(i: int) -> None:
        order.extend(range(sk.columns[i], sk.columns[i] + len(sk.joints[i].channels)))
        for c in sk.children(i):
            visit(c)

    for r in (i for i, j in enumerate(sk.joints) if j.parent < 0):
        visit(r)
    return order


def write_bvh(motion: BvhMotion, path: str | Path, precision: int = 6) -> Path:
    """Write a motion as BVH (gzip-compressed when the name ends in ``.gz``), atomically."""
    from fpca.io.atomic import atomic_write_bytes

    path = Path(path)
    data = format_bvh(motion, precision).encode()
    if path.suffix == ".gz":
        data = gzip.compress(data, mtime=0)
    atomic_write_bytes(path, data)
    return path


def _num(v: float, precision: int) -> str:
    s = f"{v:.{precision}f}"
    return s[1:] if s.startswith("-") and float(s) == 0.0 else s


def _exact(v: float) -> str:
    """Shortest text that reads back as the same float (offsets keep every digit the file had)."""
    return repr(float(v))
