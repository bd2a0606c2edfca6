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


def global_rotations(motion: BvhMotion, joint: str) -> Rotation:
    """Per-frame rotation of a joint's frame relative to the world."""
    sk = motion.skeleton
    out: Rotation | None = None
    for i in sk.chain(sk.index(joint)):
        r = motion.local_rotations(i)
        out = r if out is None else out * r
    assert out is not None
    return out


# --------------------------------------------------------------------------------------------- reading


def read_bvh(path: str | Path) -> BvhMotion:
    """Read a ``.bvh`` or ``.bvh.gz`` file.

    Raises
    ------
    DataNotFoundError
        The file does not exist (an :class:`~fpca.errors.InputError` too).
    InputError
        Naming the file and line for a malformed hierarchy, a missing MOTION section, a bad channel count,
        a truncated or non-numeric frame.
    """
    path = Path(path)
    try:
        raw = path.read_bytes()
        text = (gzip.decompress(raw) if raw[:2] == b"\x1f\x8b" else raw).decode("utf-8-sig")
    except FileNotFoundError:
        raise DataNotFoundError("file not found", source=path) from None
    except (OSError, EOFError, UnicodeDecodeError) as exc:
        raise InputError(f"cannot read as BVH text ({exc})", source=path) from None
    return parse_bvh(text, source=str(path))


def parse_bvh(text: str, source: str = "<string>") -> BvhMotion:
    """Parse BVH text; see :func:`read_bvh`."""
    lines = text.splitlines()
    parser = _HierarchyParser(lines, source)
    skeleton, motion_line = parser.parse()
    frames, frame_time = _parse_motion(lines, motion_line, skeleton, source)
    return BvhMotion(skeleton=skeleton, frames=frames, frame_time=frame_time, source=source)


class _HierarchyParser:
    """Recursive-descent parser of the HIERARCHY block, tracking line numbers for errors."""

    def __init__(self, lines: list[str], source: str) -> None:
        self.tokens: list[tuple[str, int]] = []
        self.source = source
        self.motion_line = -1
        for n, line in enumerate(lines, start=1):
            if line.strip().upper() == "MOTION":
                self.motion_line = n
                break
            self.tokens.extend((tok, n) for tok in line.replace("{", " { ").replace("}", " } ").split())
        self.pos = 0
        self.joints: list[Joint] = []

    def error(self, message: str, line: int | None = None) -> InputError:
        if line is None:
            line = self.tokens[min(self.pos, len(self.tokens) - 1)][1] if self.tokens else 1
        return InputError(message, source=self.source, line=line)

    def next(self, what: str) -> tuple[str, int]:
        if self.pos >= len(self.tokens):
            last = self.tokens[-1][1] if self.tokens else 1
            raise self.error(f"unexpected end of hierarchy while reading {what}", last)
        tok = self.tokens[self.pos]
        self.pos += 1
        return tok

    def expect(self, word: str) -> int:
        tok, line = self.next(repr(word))
        if tok.upper() != word.upper():
            raise self.error(f"expected {word!r}, found {tok!r}", line)
        return line

    def number(self, what: str) -> float:
        tok, line = self.next(what)
        try:
            return float(tok)
        except ValueError:
            raise self.error(f"{what}: expected a number, found {tok!r}", line) from None

    def parse(self) -> tuple[Skeleton, int]:
        if not self.tokens:
            raise InputError("empty file: no HIERARCHY", source=self.source, line=1)
        self.expect("HIERARCHY")
        tok, line = self.next("ROOT")
        if tok.upper() != "ROOT":
            raise self.error(f"expected 'ROOT', found {tok!r}", line)
        self.joint(parent=-1)
        if self.pos < len(self.tokens):
            tok, line = self.tokens[self.pos]
            raise self.error(f"unexpected {tok!r} after the root joint's closing brace", line)
        if self.motion_line < 0:
            raise InputError("no MOTION section (file truncated after the hierarchy?)", source=self.source)
        return Skeleton(tuple(self.joints)), self.motion_line

    def joint(self, parent: int) -> None:
        name, line = self.next("joint name")
        if name in {"{", "}"}:
            raise self.error("joint without a name", line)
        if any(j.name == name for j in self.joints):
            raise self.error(f"duplicate joint name {name!r}", line)
        self.expect("{")
        self.expect("OFFSET")
        offset = (self.number("OFFSET x"), self.number("OFFSET y"), self.number("OFFSET z"))
        channels = self.channels(name)
        index = len(self.joints)
        self.joints.append(Joint(name, parent, offset, channels))
        while True:
            tok, line = self.next(f"the body of joint {name!r}")
            key = tok.upper()
            if key == "}":
                return
            if key == "JOINT":
                self.joint(parent=index)
            elif key == "END":
                self.expect("Site")
                self.expect("{")
                self.expect("OFFSET")
                site = (self.number("End Site x"), self.number("End Site y"), self.number("End Site z"))
                self.expect("}")
                self.joints[index] = replace(self.joints[index], end_site=site)
            else:
                raise self.error(f"unexpected {tok!r} in joint {name!r}", line)

    def channels(self, joint: str) -> tuple[str, ...]:
        line = self.expect("CHANNELS")
        count_tok, _ = self.next("channel count")
        if not count_tok.isdigit():
            raise self.error(f"joint {joint!r}: channel count must be an integer, found {count_tok!r}", line)
        count = int(count_tok)
        names: list[str] = []
        while self.pos < len(self.tokens) and self.tokens[self.pos][0] in VALID_CHANNELS:
            names.append(self.tokens[self.pos][0])
            self.pos += 1
        if len(names) != count:
            raise self.error(
                f"joint {joint!r} declares {count} channels but lists {len(names)} ({' '.join(names)})", line
            )
        if count not in (0, 3, 6):
            raise self.error(f"joint {joint!r}: {count} channels; expected 3 or 6", line)
        if sum(c in ROTATION_CHANNELS for c in names) not in (0, 3) or len(set(names)) != len(names):
            raise self.error(f"joint {joint!r}: channels {names} are not 3 distinct rotations (+ positions)",
                             line)
        return tuple(names)


def _channel_name(skeleton: Skeleton, column: int) -> str:
    for j, start in zip(skeleton.joints, skeleton.columns, strict=True):
        if start <= column < start + len(j.channels):
            return f"{j.name}.{j.channels[column - start]}"
    return f"column {column}"


def _parse_motion(lines: list[str], motion_line: int, skeleton: Skeleton, source: str) -> tuple[FloatArray, float]:
    n_channels = skeleton.n_channels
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
    try:
        n_frames = int(header["frames"][0])
    except ValueError:
        raise InputError(f"bad frame count {header['frames'][0]!r}", source=source,
                         line=header["frames"][1]) from None
    try:
        frame_time = float(header["frame time"][0])
    except ValueError:
        raise InputError(f"bad frame time {header['frame time'][0]!r}", source=source,
                         line=header["frame time"][1]) from None
    if not frame_time > 0:
        raise InputError(f"frame time must be positive, got {frame_time}", source=source,
                         line=header["frame time"][1])
    rows = [(n, lines[n - 1]) for n in range(idx + 1, len(lines) + 1) if lines[n - 1].strip()]
    if len(rows) < n_frames:
        raise InputError(f"truncated: header says {n_frames} frames, found {len(rows)}", source=source,
                         line=len(lines))
    rows = rows[:n_frames]
    try:
        data = np.loadtxt(io.StringIO("\n".join(r for _, r in rows)), dtype=np.float64, ndmin=2)
    except ValueError:
        data = None
    if data is None or data.shape[1] != n_channels:
        for n, r in rows:  # find the first bad line to name it
            parts = r.split()
            if len(parts) != n_channels:
                raise InputError(f"frame has {len(parts)} values, the hierarchy declares {n_channels} channels",
                                 source=source, line=n)
            try:
                [float(p) for p in parts]
            except ValueError:
                raise InputError(f"non-numeric value in frame: {r[:60]!r}", source=source, line=n) from None
    assert data is not None
    bad = ~np.isfinite(data)
    if bad.any():
        frame, col = np.argwhere(bad)[0]
        raise InputError(f"non-finite value {data[frame, col]} in {_channel_name(skeleton, int(col))}",
                         source=source, line=rows[frame][0])
    return data, frame_time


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
    out += [" ".join(_num(v, precision) for v in row) for row in motion.frames]
    return "\n".join(out) + "\n"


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
