"""Property-based fuzzing of the BVH reader (hypothesis): every input is an InputError naming the file (and
the line, for a problem in the text) or a valid motion -- never another exception, never unbounded work.

Inputs: random valid files (random trees, channel counts and orders, names with spaces, CRLF) and mutations of
them -- truncations, byte flips, huge / tiny / NaN / inf numbers, channel counts and frame counts that lie,
repeated hierarchies, deep nesting -- plus random bytes and gzip data (valid, truncated, flipped, bombs).
A valid motion: frames (n_frames >= 1, n_channels) finite within ``MAX_ABS_VALUE``, a frame time within the
limits, at most ``MAX_JOINTS`` joints; it writes and reads back; its arm is found or an InputError says why.
``FPCA_FUZZ_EXAMPLES`` sets the examples per property (default 200).
"""

from __future__ import annotations

import gzip
import os
import tracemalloc
import zlib
from pathlib import Path

import numpy as np
import pytest
from hypothesis import HealthCheck, given, settings
from hypothesis import strategies as st

from fpca.errors import InputError
from fpca.io import bvh
from fpca.io.arm import arm_trial
from fpca.io.bvh import BvhMotion, format_bvh, parse_bvh, parse_bvh_bytes, read_bvh

EXAMPLES = int(os.environ.get("FPCA_FUZZ_EXAMPLES", "200"))
FUZZ = settings(max_examples=EXAMPLES, deadline=None, database=None,
                suppress_health_check=[HealthCheck.too_slow, HealthCheck.data_too_large])
SOURCE = "fuzz.bvh"
ROTATIONS = ("Xrotation", "Yrotation", "Zrotation")
POSITIONS = ("Xposition", "Yposition", "Zposition")
ODD_NUMBERS = ("nan", "NaN", "inf", "-inf", "1e309", "-1e309", "1e-320", "4.9e-324", "1e400", "1e9", "1e10",
               "-0", "99999999999999999999999", "0x10", "1_000", "１２", "", "-", ".", "e5", "1e", "+.5")
SMALL_FLOATS = st.floats(min_value=-500, max_value=500, allow_nan=False, allow_infinity=False)


@st.composite
def bvh_texts(draw: st.DrawFn) -> str:
    """A valid BVH text: a random tree of 1-10 joints, 0/3/6 channels in random orders, 1-6 frames."""
    n = draw(st.integers(1, 10))
    parents = [-1] + [draw(st.integers(0, i - 1)) for i in range(1, n)]
    channels = []
    for i in range(n):
        rot = list(draw(st.permutations(ROTATIONS)))
        kind = draw(st.sampled_from([3, 6, 6] if i == 0 else [0, 3, 3, 6]))
        channels.append(([] if kind == 3 else list(draw(st.permutations(POSITIONS)))) + rot if kind else [])
    names = [draw(st.sampled_from([f"J{i}", f"Bip01 R Part{i}", f"ns:Joint_{i}", f"RightArm{i}"])) for i in range(n)]
    lines = ["HIERARCHY"]

    def emit(i: int, depth: int) -> None:
        pad = "\t" * depth
        lines.append(f"{pad}{'ROOT' if i == 0 else 'JOINT'} {names[i]}")
        lines.append(pad + "{")
        offset = " ".join(repr(draw(SMALL_FLOATS)) for _ in range(3))
        lines.append(f"{pad}\tOFFSET {offset}")
        lines.append(f"{pad}\tCHANNELS {len(channels[i])} {' '.join(channels[i])}".rstrip())
        kids = [k for k in range(n) if parents[k] == i]
        for k in kids:
            emit(k, depth + 1)
        if not kids or draw(st.booleans()):
            lines.append(f"{pad}\tEnd Site\n{pad}\t{{\n{pad}\t\tOFFSET 0 {draw(SMALL_FLOATS)!r} 0\n{pad}\t}}")
        lines.append(pad + "}")

    emit(0, 0)
    n_frames = draw(st.integers(1, 6))
    width = sum(len(c) for c in channels)
    lines += ["MOTION", f"Frames: {n_frames}", f"Frame Time: {draw(st.sampled_from(['0.0333333', '0.008333', '1']))}"]
    lines += [" ".join(repr(draw(SMALL_FLOATS)) for _ in range(width)) for _ in range(n_frames)]
    return draw(st.sampled_from(["\n", "\r\n"])).join(lines) + "\n"


@st.composite
def mutated(draw: st.DrawFn) -> bytes:
    """A valid text with 1-4 mutations."""
    text = draw(bvh_texts())
    for _ in range(draw(st.integers(1, 4))):
        kind = draw(st.sampled_from(["truncate", "flip", "number", "channels", "frames", "repeat", "delete_line",
                                     "swap_lines"]))
        lines = text.split("\n")
        if kind == "truncate":
            text = text[: draw(st.integers(0, len(text)))]
        elif kind == "flip":
            raw = bytearray(text.encode())
            for _ in range(draw(st.integers(1, 8))):
                if raw:
                    raw[draw(st.integers(0, len(raw) - 1))] = draw(st.integers(0, 255))
            text = raw.decode("latin-1")
        elif kind == "number":
            tokens = text.split(" ")
            k = draw(st.integers(0, len(tokens) - 1))
            tokens[k] = draw(st.sampled_from(ODD_NUMBERS))
            text = " ".join(tokens)
        elif kind == "channels":
            lie = draw(st.sampled_from(["0", "1", "2", "4", "7", "999", "-3"]))
            text = text.replace("CHANNELS ", f"CHANNELS {lie} ", 1).replace("CHANNELS 3 ", "CHANNELS 6 ",
                                                                            draw(st.integers(0, 1)))
        elif kind == "frames":
            count = draw(st.sampled_from(["0", "-1", "10000000", str(10**12), str(10**30), "1e3", "7", "99"]))
            text = "\n".join(f"Frames: {count}" if line.startswith("Frames") else line for line in lines)
        elif kind == "repeat":
            head, sep, tail = text.partition("MOTION")
            text = head * draw(st.integers(2, 3)) + sep + tail
        elif kind == "delete_line" and len(lines) > 1:
            del lines[draw(st.integers(0, len(lines) - 1))]
            text = "\n".join(lines)
        elif kind == "swap_lines" and len(lines) > 1:
            a, b = draw(st.integers(0, len(lines) - 1)), draw(st.integers(0, len(lines) - 1))
            lines[a], lines[b] = lines[b], lines[a]
            text = "\n".join(lines)
    encoding = draw(st.sampled_from(["utf-8", "latin-1"]))
    return text.encode(encoding, errors="replace")


def check(raw: bytes) -> BvhMotion | None:
    """The property: an InputError naming the file (and line for text problems), or a valid motion."""
    try:
        motion = parse_bvh_bytes(raw, SOURCE)
    except InputError as exc:
        assert exc.source == SOURCE, exc
        if not raw.startswith(b"\x1f\x8b") and "limit of" not in exc.reason:
            assert exc.line is not None and exc.line >= 1, exc
        return None
    frames = motion.frames
    assert frames.ndim == 2 and frames.shape[0] >= 1 and frames.shape[1] == motion.skeleton.n_channels
    assert np.all(np.abs(frames) <= bvh.MAX_ABS_VALUE)
    assert bvh.MIN_FRAME_TIME <= motion.frame_time <= bvh.MAX_FRAME_TIME
    assert 1 <= len(motion.skeleton.joints) <= bvh.MAX_JOINTS
    assert all(np.all(np.isfinite(j.offset)) for j in motion.skeleton.joints)
    back = parse_bvh(format_bvh(motion, precision=9), SOURCE)  # writes and reads back
    assert back.skeleton.names == motion.skeleton.names
    np.testing.assert_allclose(back.frames, frames, rtol=1e-9, atol=1e-8)
    try:
        trial = arm_trial(motion)
    except InputError:
        return motion
    assert np.all(np.isfinite(trial.data)) and trial.data.shape == (motion.n_frames, 4)
    return motion


@FUZZ
@given(bvh_texts())
def test_valid_random_files_read_as_valid_motions(text: str) -> None:
    assert check(text.encode()) is not None


@FUZZ
@given(mutated())
def test_mutated_files_are_input_errors_or_valid_motions(raw: bytes) -> None:
    check(raw)


@FUZZ
@given(st.binary(max_size=2000))
def test_random_bytes_are_input_errors(raw: bytes) -> None:
    check(raw)


@FUZZ
@given(bvh_texts(), st.sampled_from(["whole", "truncate", "flip", "two members", "trailing junk"]), st.data())
def test_gzip_data_valid_truncated_or_flipped(text: str, kind: str, data: st.DataObject) -> None:
    raw = bytearray(gzip.compress(text.encode(), mtime=0))
    if kind == "truncate":
        raw = raw[: data.draw(st.integers(2, len(raw) - 1))]
    elif kind == "flip":
        raw[data.draw(st.integers(2, len(raw) - 1))] ^= data.draw(st.integers(1, 255))
    elif kind == "two members":
        raw += gzip.compress(b"", mtime=0)
    elif kind == "trailing junk":
        raw += b"junk"
    motion = check(bytes(raw))
    if kind in ("whole", "two members"):
        assert motion is not None


@FUZZ
@given(st.integers(1, 3 * bvh.MAX_DEPTH))
def test_deep_hierarchies_stop_at_the_depth_limit(depth: int) -> None:
    text = "HIERARCHY\nROOT J0\n{\nOFFSET 0 0 0\nCHANNELS 3 Zrotation Xrotation Yrotation\n"
    for k in range(1, depth):
        text += f"JOINT J{k}\n{{\nOFFSET 0 1 0\nCHANNELS 3 Zrotation Xrotation Yrotation\n"
    text += "}\n" * depth + f"MOTION\nFrames: 1\nFrame Time: 0.1\n{' '.join(['0'] * 3 * depth)}\n"
    if depth <= bvh.MAX_DEPTH:
        assert len(parse_bvh(text).skeleton.joints) == depth
    else:
        with pytest.raises(InputError, match=f"nested deeper than the limit of {bvh.MAX_DEPTH}"):
            parse_bvh(text, SOURCE)


def test_more_joints_than_the_limit_is_an_error_before_reading_them_all() -> None:
    joint = "JOINT J{k}\n{{\nOFFSET 0 1 0\nCHANNELS 3 Zrotation Xrotation Yrotation\n}}\n"
    n = 50 * bvh.MAX_JOINTS  # the 1024th joint (with the root) opens on line 5 + 5 * 1023 + 1
    text = "HIERARCHY\nROOT R\n{\nOFFSET 0 0 0\nCHANNELS 0\n" + "".join(joint.format(k=k) for k in range(n)) + "}\n"
    with pytest.raises(InputError, match=f"line {5 * bvh.MAX_JOINTS + 1}: more than the limit of {bvh.MAX_JOINTS}"):
        parse_bvh(text, SOURCE)


@pytest.mark.parametrize("count", [str(10**7), str(10**30), "0", "-5"])
def test_enormous_declared_frame_counts_allocate_nothing(count: str) -> None:
    text = ("HIERARCHY\nROOT R\n{\nOFFSET 0 0 0\nCHANNELS 3 Zrotation Xrotation Yrotation\n}\n"
            f"MOTION\nFrames: {count}\nFrame Time: 0.1\n0 0 0\n")
    with pytest.raises(InputError, match="line (8: (frame count|bad frame count)|10: truncated)"):
        parse_bvh(text, SOURCE)


@pytest.mark.parametrize(("value", "message"), [("1e10", "value out of range"), ("nan", "non-finite value nan"),
                                                ("inf", "non-finite value inf")])
def test_huge_and_non_finite_values_name_the_channel(value: str, message: str) -> None:
    text = (f"HIERARCHY\nROOT R\n{{\nOFFSET 0 0 0\nCHANNELS 3 Zrotation Xrotation Yrotation\n}}\n"
            f"MOTION\nFrames: 2\nFrame Time: 0.1\n0 0 0\n0 {value} 0\n")
    with pytest.raises(InputError, match=f"fuzz.bvh, line 11: {message} .*in R.Xrotation"):
        parse_bvh(text, SOURCE)


@pytest.mark.parametrize("frame_time", ["0", "1e-300", "-0.1", "1e300", "nan", "inf"])
def test_tiny_or_huge_frame_times_are_errors(frame_time: str) -> None:
    text = ("HIERARCHY\nROOT R\n{\nOFFSET 0 0 0\nCHANNELS 3 Zrotation Xrotation Yrotation\n}\n"
            f"MOTION\nFrames: 1\nFrame Time: {frame_time}\n0 0 0\n")
    with pytest.raises(InputError, match="line 9: frame time must be between"):
        parse_bvh(text, SOURCE)


def test_a_gzip_bomb_stops_at_the_decompressed_limit_in_bounded_memory(tmp_path: Path) -> None:
    compressor = zlib.compressobj(9, zlib.DEFLATED, 31)
    zeros = bytes(2**20)
    parts = [compressor.compress(zeros) for _ in range(bvh.MAX_TEXT_BYTES // 2**20 + 64)]
    path = tmp_path / "bomb.bvh.gz"
    path.write_bytes(b"".join(parts) + compressor.flush())
    assert path.stat().st_size < 2**20  # a ~1000:1 bomb
    tracemalloc.start()
    try:
        with pytest.raises(InputError, match=f"bomb.bvh.gz: decompresses to more than the limit of {bvh.MAX_TEXT_BYTES}"
                                             " bytes"):
            read_bvh(path)
        _, peak = tracemalloc.get_traced_memory()
    finally:
        tracemalloc.stop()
    assert peak < 2.5 * bvh.MAX_TEXT_BYTES  # the output buffer, never the whole inflation


def test_many_small_gzip_members_stop_at_the_limit_too() -> None:
    member = gzip.compress(bytes(2**20), mtime=0)
    raw = member * (bvh.MAX_TEXT_BYTES // 2**20 + 1)
    with pytest.raises(InputError, match="decompresses to more than the limit"):
        parse_bvh_bytes(raw, SOURCE)


def test_a_file_larger_than_the_limit_is_refused_unread(tmp_path: Path) -> None:
    path = tmp_path / "huge.bvh"
    with path.open("wb") as fh:  # sparse: no disk used
        fh.truncate(bvh.MAX_FILE_BYTES + 10)
    with pytest.raises(InputError, match=f"huge.bvh: file larger than the limit of {bvh.MAX_FILE_BYTES} bytes"):
        read_bvh(path)


def test_joint_names_with_spaces_are_kept_whole() -> None:
    text = ("HIERARCHY\nROOT Bip01\n{\nOFFSET 0 0 0\nCHANNELS 3 Zrotation Xrotation Yrotation\n"
            "JOINT Bip01 R UpperArm\n{\nOFFSET 1 0 0\nCHANNELS 3 Zrotation Xrotation Yrotation\n"
            "End Site\n{\nOFFSET 1 0 0\n}\n}\n}\nMOTION\nFrames: 1\nFrame Time: 0.1\n0 0 0 0 0 0\n")
    assert parse_bvh(text).skeleton.names == ("Bip01", "Bip01 R UpperArm")
