"""The wire schema (service/schemas.py) at every bound and type: what it accepts, what it refuses, and that the
refusal names the field. Requests are parsed with the use cases' own ``parse`` (what ``Plans.plan``, the HTTP
routes, Zenoh and ``fpca plan --request`` call), from JSON bytes and from parsed documents.

Two bugs of the old request parser (``service/plan_io.request_from_dict``, before the wire schema) are pinned
here: ``"score_bounds": "false"`` was read as true, and ``"limit_stride": "x"`` raised a bare ValueError;
``tests/service/cli/test_request_errors.py`` checks both through ``fpca plan --request``.
"""

from __future__ import annotations

import json
import struct
from typing import Any, TypeVar

import numpy as np
import pytest
from pydantic import BaseModel

from service.core.errors import ServiceError, parse
from service.schemas import (
    BuildOptions,
    BuildRequestIn,
    ClassifyRequestIn,
    ConstraintIn,
    ErrorBody,
    IngestStartIn,
    JobOut,
    KernelSetVersionOut,
    PlanRequestIn,
    decode_frames,
    encode_frames,
    parse_ref,
)

START = {"kind": "position", "frame": 0, "values": [0.1, 0.2, None, 0.4], "name": "start"}
GOOD: dict[str, Any] = {"n_frames": 50, "constraints": [START]}
M = TypeVar("M", bound=BaseModel)


def refused(model: type, doc: dict[str, Any]) -> ServiceError:
    """The error of an invalid document, the same from JSON bytes and from the parsed document."""
    with pytest.raises(ServiceError) as from_dict:
        parse(model, doc)
    with pytest.raises(ServiceError) as from_json:
        parse(model, json.dumps(doc).encode())
    assert from_dict.value.status == from_json.value.status == 422
    assert from_dict.value.body.field == from_json.value.body.field  # (pydantic words lists "array" in JSON)
    return from_dict.value


def accepted(model: type[M], doc: dict[str, Any]) -> M:
    a, b = parse(model, doc), parse(model, json.dumps(doc).encode())
    assert a == b
    return a


# ------------------------------------------------------------------------------------------ the two bugs


@pytest.mark.parametrize("value", ["false", "true", "False", 0, 1, None, [], "no"])
def test_score_bounds_must_be_a_json_boolean(value: object) -> None:
    error = refused(PlanRequestIn, {**GOOD, "score_bounds": value})
    assert error.body.field == "score_bounds" and error.body.code == "invalid_request"
    assert "valid boolean" in error.body.message


def test_score_bounds_false_and_true_are_read_as_written() -> None:
    assert accepted(PlanRequestIn, {**GOOD, "score_bounds": False}).score_bounds is False
    assert accepted(PlanRequestIn, {**GOOD, "score_bounds": True}).score_bounds is True
    assert accepted(PlanRequestIn, GOOD).score_bounds is False  # DECISIONS.md: the default is false


@pytest.mark.parametrize("value", ["x", "5", 2.5, True, None, 0, 1001])
def test_limit_stride_must_be_an_integer_in_1_1000(value: object) -> None:
    error = refused(PlanRequestIn, {**GOOD, "limit_stride": value})
    assert error.body.field == "limit_stride"


def test_limit_stride_bounds_and_default() -> None:
    assert accepted(PlanRequestIn, GOOD).limit_stride == 5
    assert accepted(PlanRequestIn, {**GOOD, "limit_stride": 1}).limit_stride == 1
    assert accepted(PlanRequestIn, {**GOOD, "limit_stride": 1000}).limit_stride == 1000


# ------------------------------------------------------------------------------------------ constraints


@pytest.mark.parametrize("frame", [True, False, "0", 1.0, -1])
def test_a_constraint_frame_is_a_non_negative_integer_not_a_boolean(frame: object) -> None:
    error = refused(PlanRequestIn, {**GOOD, "constraints": [{**START, "frame": frame}]})
    assert error.body.field == "constraints[0].frame"


def test_constraint_instants_values_and_names() -> None:
    c = accepted(ConstraintIn, {"frame": 0, "values": [1.0]})
    assert (c.kind, c.frame, c.time, c.name) == ("position", 0, None, "")
    for t in (0.0, 1.0, 0.5):
        assert accepted(ConstraintIn, {"time": t, "values": [1.0]}).time == t
    for doc, field in (({"time": -0.01, "values": [1.0]}, "time"), ({"time": 1.01, "values": [1.0]}, "time"),
                       ({"time": True, "values": [1.0]}, "time"), ({"time": "0.5", "values": [1.0]}, "time"),
                       ({"frame": 0, "values": []}, "values"), ({"frame": 0, "values": [1.0] * 65}, "values"),
                       ({"frame": 0, "values": [True]}, "values[0]"), ({"frame": 0, "values": ["1"]}, "values[0]"),
                       ({"frame": 0, "values": [1.0], "name": "x" * 201}, "name"),
                       ({"frame": 0, "values": [1.0], "kind": "jerk"}, "kind"),
                       ({"frame": 0, "values": [1.0], "weight": 2}, "weight")):
        assert refused(ConstraintIn, doc).body.field == field, doc
    assert len(accepted(ConstraintIn, {"frame": 0, "values": [None] * 64, "name": "x" * 200}).values) == 64
    assert accepted(ConstraintIn, {"frame": 3, "values": [1.0], "kind": "acceleration"}).kind == "acceleration"
    for both_or_neither in ({"values": [1.0]}, {"frame": 0, "time": 0.0, "values": [1.0]}):
        assert "exactly one of frame or time" in refused(ConstraintIn, both_or_neither).body.message


def test_non_finite_values_are_refused() -> None:
    text = b'{"frame": 0, "values": [NaN]}'
    with pytest.raises(ServiceError):
        parse(ConstraintIn, text)
    assert refused(ConstraintIn, {"frame": 0, "values": [float("inf")]}).body.field == "values[0]"


# ------------------------------------------------------------------------------------------ the plan request


def test_plan_request_defaults() -> None:
    r = accepted(PlanRequestIn, {"n_frames": 2})
    assert (r.label, r.frame_rate, r.duration, r.objective, r.weights, r.score_bounds, r.joint_limits,
            r.velocity_limits, r.units, r.constraints, r.limit_stride, r.record) == \
        (None, None, None, "map", [1.0, 1.0], False, None, None, "rad", [], 5, False)


@pytest.mark.parametrize("change, field", [
    ({"n_frames": 1}, "n_frames"), ({"n_frames": 10_001}, "n_frames"), ({"n_frames": 50.0}, "n_frames"),
    ({"n_frames": True}, "n_frames"), ({"n_frames": "50"}, "n_frames"),
    ({"frame_rate": 0}, "frame_rate"), ({"frame_rate": -1}, "frame_rate"), ({"frame_rate": "30"}, "frame_rate"),
    ({"frame_rate": False}, "frame_rate"), ({"duration": 0.0}, "duration"), ({"duration": True}, "duration"),
    ({"objective": "fast"}, "objective"), ({"weights": [1.0]}, "weights"), ({"weights": [1, 1, 1]}, "weights"),
    ({"weights": [-0.1, 1]}, "weights[0]"), ({"weights": [1, True]}, "weights[1]"),
    ({"joint_limits": [[0.0]]}, "joint_limits"), ({"joint_limits": [[0, 1, 2]]}, "joint_limits"),
    ({"joint_limits": "robot"}, "joint_limits"), ({"joint_limits": [[0, True]]}, "joint_limits"),
    ({"velocity_limits": [0.0]}, "velocity_limits[0]"), ({"velocity_limits": [True]}, "velocity_limits[0]"),
    ({"units": "grad"}, "units"), ({"record": "true"}, "record"), ({"record": 1}, "record"),
    ({"class": "a b"}, "class"), ({"class": ""}, "class"), ({"class": "x" * 101}, "class"), ({"class": 3}, "class"),
    ({"constraints": [START] * 1001}, "constraints"), ({"speed": 1}, "speed"),
])
def test_each_bad_plan_field_is_refused_by_name(change: dict[str, Any], field: str) -> None:
    error = refused(PlanRequestIn, {**GOOD, **change})
    assert error.body.field is not None and error.body.field.startswith(field), error.body


def test_plan_request_bounds_that_are_accepted() -> None:
    doc = {"class": "a.B-9_z", "n_frames": 10_000, "duration": 2.5, "objective": "mix", "weights": [0, 3],
           "joint_limits": [[-1, 1], [-2.5, 0]], "velocity_limits": [0.5, 4], "units": "deg",
           "constraints": [START] * 1000, "record": True}
    r = accepted(PlanRequestIn, doc)
    assert r.label == "a.B-9_z" and r.n_frames == 10_000 and r.weights == [0.0, 3.0] and r.record is True
    assert r.joint_limits == [[-1.0, 1.0], [-2.5, 0.0]] and r.units == "deg" and len(r.constraints) == 1000
    assert accepted(PlanRequestIn, {**GOOD, "joint_limits": "nao"}).joint_limits == "nao"
    assert accepted(PlanRequestIn, {**GOOD, "frame_rate": 0.001}).frame_rate == 0.001
    assert accepted(PlanRequestIn, {**GOOD, "class": "x" * 100}).label == "x" * 100
    assert "give frame_rate or duration, not both" in refused(PlanRequestIn, {**GOOD, "frame_rate": 30,
                                                                             "duration": 2}).body.message


def test_malformed_json_is_a_400_not_a_422() -> None:
    with pytest.raises(ServiceError) as info:
        parse(PlanRequestIn, b'{"n_frames": 50,')
    assert info.value.status == 400 and info.value.body.code == "malformed_json"


# ------------------------------------------------------------------------------------------ other requests


def test_classify_request_bounds() -> None:
    assert accepted(ClassifyRequestIn, {"frames": [[0.0]] * 4}).units == "rad"
    for doc, field in (({"frames": [[0.0]] * 3}, "frames"), ({"frames": [[True]] * 4}, "frames"),
                       ({"frames": [[0.0]] * 4, "units": "m"}, "units")):
        refused_field = refused(ClassifyRequestIn, doc).body.field
        assert refused_field is not None and refused_field.startswith(field)


def test_build_options_defaults_and_bounds() -> None:
    o = accepted(BuildOptions, {})
    assert (o.n_harmonics, o.n_basis, o.motion, o.styles, o.report, o.seed) == (29, 30, "raise-up-right-hand",
                                                                                 None, True, 0)
    edges = accepted(BuildOptions, {"n_harmonics": 1, "n_basis": 4, "seed": 0, "report": False})
    assert (edges.n_harmonics, edges.n_basis, edges.report) == (1, 4, False)
    top = accepted(BuildOptions, {"n_harmonics": 200, "n_basis": 200})
    assert (top.n_harmonics, top.n_basis) == (200, 200)
    for change in ({"n_harmonics": 0}, {"n_harmonics": 201}, {"n_basis": 3}, {"n_basis": 201}, {"seed": -1},
                   {"report": "false"}, {"styles": ["a b"]}, {"n_harmonics": 2.0}):
        assert refused(BuildOptions, change).body.field == next(iter(change)) or change == {"styles": ["a b"]}


def test_build_request_dataset_names() -> None:
    for name in ("abc", "bandai-namco-2/raise-up-right-hand", "west", "a.b_c-1"):
        r = accepted(BuildRequestIn, {"dataset": name})
        assert r.dataset == name and r.options == BuildOptions()
    for name in ("", "a/b/c", "a b", "x" * 101, "/abs", "a/"):
        assert refused(BuildRequestIn, {"dataset": name}).body.field == "dataset"


def test_reply_models_defaults() -> None:
    assert ErrorBody(code="x", message="y").model_dump() == {"code": "x", "message": "y", "field": None,
                                                              "constraint": None, "status": None}
    v = KernelSetVersionOut(name="a", version=1, digest="d", created_at="t", classes=[], dof_names=[], units=[],
                            provenance={})
    assert v.report is None and v.artifacts == []
    job = JobOut(id="j", kind="build", state="queued", stage="", progress=0.0, created_at="t", updated_at="t")
    assert job.name is None and job.result is None and job.error is None and job.stages == {}


@pytest.mark.parametrize("ref, expected", [("default", ("default", None)), ("default@3", ("default", 3)),
                                           ("a.b-c_d@latest", ("a.b-c_d", None)), ("x@12", ("x", 12))])
def test_kernel_set_references(ref: str, expected: tuple[str, int | None]) -> None:
    assert parse_ref(ref) == expected


@pytest.mark.parametrize("ref", ["", "a b", "a@", "a@-1", "a@x", "a@1.5", "@3", "a/b@1"])
def test_bad_kernel_set_references(ref: str) -> None:
    if ref == "a@":  # an empty version is the latest, as "a"
        assert parse_ref(ref) == ("a", None)
        return
    with pytest.raises(ValueError, match="not a kernel set reference"):
        parse_ref(ref)


# ------------------------------------------------------------------------------------------ mutation survivors


@pytest.mark.parametrize("model, doc, field", [
    (PlanRequestIn, {**GOOD, "frame_rate": float("inf")}, "frame_rate"),
    (PlanRequestIn, {**GOOD, "duration": float("inf")}, "duration"),
    (PlanRequestIn, {**GOOD, "velocity_limits": [float("inf")]}, "velocity_limits[0]"),
    (IngestStartIn, {"dof_names": ["a"], "units": ["rad"], "frame_rate": float("inf")}, "frame_rate"),
])
def test_positive_numbers_refuse_infinity(model: type, doc: dict[str, Any], field: str) -> None:
    # the module docstring: numbers are finite; an infinite rate or limit is nonsense, not "very large"
    assert refused(model, doc).body.field == field


@pytest.mark.parametrize("value", ["30", 30.0, "4"])
def test_build_n_basis_is_a_strict_integer(value: object) -> None:
    # strict wire: "1" and 1.0 are not integers (module docstring), for n_basis as for n_harmonics
    assert refused(BuildOptions, {"n_basis": value}).body.field == "n_basis"


def test_build_phase_is_off_by_default() -> None:
    # the field's description: amplitude-phase kernels cost about 4x the build time and `map` does not need them
    assert accepted(BuildOptions, {}).phase is False
    assert accepted(BuildOptions, {"phase": True}).phase is True


@pytest.mark.parametrize("doc, field", [({"dof_names": [], "units": ["rad"]}, "dof_names"),
                                        ({"dof_names": ["a"], "units": []}, "units")])
def test_ingest_start_needs_at_least_one_dof_and_unit(doc: dict[str, Any], field: str) -> None:
    # min_length=1 on each list: the empty one is named, not only the unit/dof count mismatch
    assert refused(IngestStartIn, {**doc, "frame_rate": 120.0}).body.field == field


def frames_message(seq: int, values: list[list[float]], magic: bytes = b"FPF1", n_frames: int | None = None,
                   n_dof: int | None = None) -> bytes:
    """The documented layout by hand (README, live ingest): "<4sIIIQ" magic, n_frames, n_dof, 0, seq; float64 LE."""
    n = len(values) if n_frames is None else n_frames
    d = (len(values[0]) if values else 0) if n_dof is None else n_dof
    body = b"".join(struct.pack(f"<{len(row)}d", *row) for row in values)
    return struct.pack("<4sIIIQ", magic, n, d, 0, seq) + body


ROWS = [[1.0, -2.5, 3.25], [0.5, 0.0, -7.0]]  # 2 frames x 3 DOF: n_frames != n_dof, so a swap shows


def test_encode_frames_matches_the_documented_layout() -> None:
    # 24-byte header then 2 x 3 float64, byte for byte as built with struct from the README's layout
    payload = encode_frames(7, np.array(ROWS))
    assert len(payload) == 24 + 8 * 6
    assert payload == frames_message(7, ROWS)
    with pytest.raises(ValueError, match="n_frames, n_dof"):
        encode_frames(0, np.array([1.0, 2.0, 3.0]))


def test_decode_frames_of_a_hand_built_message() -> None:
    # values are exact binary fractions, so equality is exact
    seq, frames = decode_frames(frames_message(2**40 + 3, ROWS))
    assert seq == 2**40 + 3 and frames.dtype == np.float64 and frames.tolist() == ROWS
    assert decode_frames(frames_message(0, [[4.0]]))[1].tolist() == [[4.0]]


@pytest.mark.parametrize("payload, problem", [
    (frames_message(0, ROWS, magic=b"FPF0"), "magic"),  # sorts before b"FPF1"
    (frames_message(0, ROWS, magic=b"ZZZZ"), "magic"),  # sorts after it
    (frames_message(0, ROWS)[:23], "shorter than the 24-byte header"),
    (frames_message(0, ROWS)[:-8], "expected 72"),
    (frames_message(0, ROWS) + bytes(8), "expected 72"),
    (frames_message(0, [], n_dof=3), "0 frames"),
    (frames_message(0, [], n_frames=3, n_dof=0), "x 0 values"),
], ids=["magic-below", "magic-above", "short", "truncated", "trailing", "zero-frames", "zero-dof"])
def test_decode_frames_refuses_bad_messages(payload: bytes, problem: str) -> None:
    # each header field checked against the payload; the message names what is wrong
    with pytest.raises(ValueError, match=problem):
        decode_frames(payload)
