"""Byte-level mutations of a valid input (a hypothesis strategy), shared by the readers' and the plan requests'
fuzz tests."""

from __future__ import annotations

from hypothesis import strategies as st


@st.composite
def byte_mutations(draw: st.DrawFn, seed: bytes) -> bytes:
    """``seed`` after 1-6 of: truncate, flip bits, set a byte, insert bytes, delete a span, repeat a span."""
    data = bytearray(seed)
    for _ in range(draw(st.integers(1, 6))):
        if not data:
            break
        op = draw(st.sampled_from(["truncate", "flip", "set", "insert", "delete", "repeat"]))
        i = draw(st.integers(0, len(data) - 1))
        if op == "truncate":
            del data[i:]
        elif op == "flip":
            data[i] ^= 1 << draw(st.integers(0, 7))
        elif op == "set":
            data[i] = draw(st.integers(0, 255))
        elif op == "insert":
            data[i:i] = draw(st.binary(min_size=1, max_size=16))
        elif op == "delete":
            del data[i:i + draw(st.integers(1, 64))]
        else:
            span = bytes(data[i:i + draw(st.integers(1, 64))])
            data[i:i] = span * draw(st.integers(1, 8))
    return bytes(data)
