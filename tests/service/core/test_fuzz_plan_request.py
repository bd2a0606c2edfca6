"""Property-based fuzzing (hypothesis, seeded) of plan requests through the wire schema and the handler, and of
Zenoh queries to a live node.

The handler (``Service.plan``, what HTTP and Zenoh both call) runs over a store holding real kernels (Bandai
normal and elderly raises). Requests are a valid thesis-task request with 1-4 fields replaced by values of
every JSON type and extreme (huge, tiny, negative, NaN/Infinity as JSON text, wrong types, long lists, unknown
keys), or its JSON bytes mutated (truncated, flipped, spliced). The property: a plan whose arrays are finite
and whose shape is what was asked, or a ServiceError with the wire body and a 4xx status (400 malformed JSON,
404 unknown class, 413, 422 invalid or infeasible) - never a 500, never another exception.

Over Zenoh: malformed payloads, oversized payloads and wrong key expressions under the served keys all get one
error reply carrying its status, and the node keeps answering good plans.
"""

from __future__ import annotations

import json
from collections.abc import Iterator
from pathlib import Path
from typing import Any

import numpy as np
import orjson
import pytest
import zenoh
from hypothesis import HealthCheck, given, settings
from hypothesis import strategies as st

from fpca.datasets.bandai import load_bandai
from fpca.kernel_build import build_kernel_set
from service.core.errors import ServiceError
from service.core.service import Service, build_service
from service.schemas import ErrorBody, PlanResultOut
from service.settings import Settings
from service.zenoh_config import zenoh_config
from tests.support.mutations import byte_mutations
from tests.support.requests import thesis_task
from tests.support.service_process import ServiceProcess, start_with_kernel_set

EXAMPLES = 400
FUZZ = settings(max_examples=EXAMPLES, deadline=None, derandomize=True, database=None,
                suppress_health_check=[HealthCheck.too_slow, HealthCheck.data_too_large])
CLIENT_ERRORS = {400, 404, 413, 422}


@pytest.fixture(scope="module")
def service(tmp_path_factory: pytest.TempPathFactory, data_root: Path) -> Iterator[Service]:
    home = tmp_path_factory.mktemp("fuzz-home")
    svc = build_service(Settings(home=home, rerun_live="none"), jobs_enabled=False, live_enabled=False)
    svc.kernel_sets.create("default", build_kernel_set(load_bandai(data_root, styles=["normal", "elderly"])), {})
    yield svc
    svc.close()


@pytest.fixture(scope="module")
def good(data_root: Path) -> dict[str, Any]:
    return thesis_task(data_root)


# JSON values of every type, with extremes; "NaN"/"Infinity" are written as the bare tokens Python's JSON
# accepts (not JSON; the service must refuse them).
NUMBERS = st.sampled_from([0, 1, -1, 2, 3, 10**6, 10**18, 10**400, -10**18, 0.5, 1e-320, 1e308, -1e308, 1e-9,
                           float("nan"), float("inf"), float("-inf")])
SCALARS = NUMBERS | st.booleans() | st.none() | st.text(max_size=12) | st.integers() | st.floats()
JSON_VALUES = st.recursive(SCALARS, lambda inner: st.lists(inner, max_size=6)
                           | st.dictionaries(st.text(max_size=8), inner, max_size=4), max_leaves=30)
FIELDS = ["class", "n_frames", "frame_rate", "duration", "objective", "weights", "score_bounds", "joint_limits",
          "velocity_limits", "units", "constraints", "limit_stride", "record", "unknown"]


@st.composite
def constraint(draw: st.DrawFn, n_frames: int) -> dict[str, Any]:
    kind = draw(st.sampled_from(["position", "velocity", "acceleration", "jerk", 3]))
    values = draw(st.lists(NUMBERS | st.none(), min_size=0, max_size=8))
    at = draw(st.sampled_from(["frame", "time", "both", "neither"]))
    doc: dict[str, Any] = {"kind": kind, "values": values}
    if at in ("frame", "both"):
        doc["frame"] = draw(st.sampled_from([0, 1, n_frames - 1, n_frames, -1, 10**12, 0.5]))
    if at in ("time", "both"):
        doc["time"] = draw(st.sampled_from([0.0, 0.5, 1.0, 1.5, -0.1, float("nan")]))
    return doc


@st.composite
def mutated_requests(draw: st.DrawFn, good: dict[str, Any]) -> dict[str, Any]:
    doc: dict[str, Any] = json.loads(json.dumps(good))
    for _ in range(draw(st.integers(1, 4))):
        key = draw(st.sampled_from(FIELDS))
        op = draw(st.sampled_from(["value", "value", "drop", "constraint", "limits"]))
        if op == "drop":
            doc.pop(key, None)
        elif op == "constraint":
            i = draw(st.integers(0, max(0, len(doc.get("constraints", [])) - 1)))
            cons = list(doc.get("constraints", [])) if isinstance(doc.get("constraints"), list) else []
            new = draw(constraint(doc["n_frames"] if isinstance(doc.get("n_frames"), int) else 75))
            cons[i:i + 1] = [new] * draw(st.integers(1, 3))
            doc["constraints"] = cons
        elif op == "limits":
            n = draw(st.integers(0, 6))
            lo = draw(NUMBERS)
            doc["joint_limits"] = [[lo, draw(NUMBERS)]] * n
            if draw(st.booleans()):
                doc["velocity_limits"] = [draw(NUMBERS)] * n
        else:
            doc[key] = draw(JSON_VALUES)
    return doc


def check_plan(svc: Service, body: bytes | dict[str, Any]) -> None:
    try:
        out = svc.plans.plan("default", "latest", body)
    except ServiceError as exc:
        assert exc.status in CLIENT_ERRORS, (exc.status, exc.body)
        ErrorBody.model_validate_json(exc.json_bytes())
        assert exc.body.message
        return
    plan = PlanResultOut.model_validate_json(out)
    request = json.loads(body) if isinstance(body, bytes) else body
    assert len(plan.trajectory) == request["n_frames"]
    assert all(np.isfinite(plan.trajectory).all() for _ in [0])
    assert np.isfinite(np.asarray(plan.velocities)).all() and np.isfinite(plan.max_residual)


@given(data=st.data())
@FUZZ
def test_mutated_plan_requests_plan_or_get_a_4xx(service: Service, good: dict[str, Any], data: st.DataObject) -> None:
    doc = data.draw(mutated_requests(good))
    body = json.dumps(doc, allow_nan=True).encode()  # NaN / Infinity tokens: not JSON, must be refused
    check_plan(service, body)


@given(data=st.data())
@FUZZ
def test_mutated_plan_request_bytes_plan_or_get_a_4xx(service: Service, good: dict[str, Any],
                                                      data: st.DataObject) -> None:
    check_plan(service, data.draw(byte_mutations(json.dumps(good).encode())))


def test_the_good_request_plans(service: Service, good: dict[str, Any]) -> None:
    plan = PlanResultOut.model_validate_json(service.plans.plan("default", "latest", json.dumps(good).encode()))
    assert len(plan.trajectory) == good["n_frames"] and plan.max_residual < 1e-6


# ------------------------------------------------------------------------------------------ Zenoh


@pytest.fixture(scope="module")
def node(tmp_path_factory: pytest.TempPathFactory, data_root: Path) -> Iterator[ServiceProcess]:
    svc = start_with_kernel_set(tmp_path_factory.mktemp("fuzz-zenoh"), data_root,
                                {"FPCA_MAX_BODY_BYTES": str(256 * 1024)})
    try:
        yield svc
    finally:
        svc.stop()


@pytest.fixture(scope="module")
def session(node: ServiceProcess) -> Iterator[Any]:
    with zenoh.open(zenoh_config(mode="client", connect=[node.zenoh_endpoint])) as s:
        yield s


def replies(session: Any, key: str, payload: bytes | None) -> tuple[list[bytes], list[dict[str, Any]]]:
    got = list(session.get(key, payload=payload, timeout=30))
    oks = [r.ok.payload.to_bytes() for r in got if r.ok is not None]
    errors = [orjson.loads(r.err.payload.to_bytes()) for r in got if r.err is not None]
    return oks, errors


SERVED_KEYS = ["fpca/v1/plan/default/latest", "fpca/v1/plan/default/1", "fpca/v1/plan/default/0",
               "fpca/v1/plan/default/99999999999999999999999", "fpca/v1/plan/default/notaversion",
               "fpca/v1/plan/no.such-set/latest", "fpca/v1/plan/default/١", "fpca/v1/classify/default/latest",
               "fpca/v1/classify/default/x", "fpca/v1/kernel-sets/default/latest/extra/parts",
               "fpca/v1/kernel-sets/default/nope", "fpca/v1/kernel-sets/nope", "fpca/v1/blobs/nothex",
               "fpca/v1/blobs/" + "0" * 64]


@given(key=st.sampled_from(SERVED_KEYS), payload=st.binary(max_size=200) | st.just(b"")
       | st.sampled_from([b"{}", b"[]", b"null", b'{"n_frames": 1e999}', b'{"class": "normal"}']))
@settings(FUZZ, max_examples=150)
def test_zenoh_malformed_queries_get_an_error_reply(session: Any, key: str, payload: bytes) -> None:
    oks, errors = replies(session, key, payload)
    if oks:  # metadata keys ignore the payload; a plan needs a valid one
        assert not key.startswith(("fpca/v1/plan/", "fpca/v1/classify/")) or payload.startswith(b"{"), (key, payload)
        return
    assert len(errors) == 1, (key, payload, errors)
    error = errors[0]
    assert error["status"] in CLIENT_ERRORS and error["code"] and error["message"], error


def test_zenoh_oversized_payloads_are_413_and_the_node_keeps_answering(session: Any, good: dict[str, Any]) -> None:
    big = json.dumps({**good, "constraints": good["constraints"] * 1000}).encode()
    assert len(big) > 256 * 1024
    oks, errors = replies(session, "fpca/v1/plan/default/latest", big)
    assert oks == [] and [(e["status"], e["code"]) for e in errors] == [(413, "too_large")]
    oks, errors = replies(session, "fpca/v1/plan/default/latest", json.dumps(good).encode())
    assert errors == [] and len(PlanResultOut.model_validate_json(oks[0]).trajectory) == good["n_frames"]


VELOCITY_AT_START = {"kind": "velocity", "frame": 0, "values": [0.0, 0.0, 0.0, 0.0]}


@pytest.mark.parametrize(("change", "field"), [
    # schemathesis (seed 1): weights near 1e308 and a duration of 6e202 s gave a non-finite plan, a 500
    ({"duration": 6.267050816171292e+202, "weights": [1.1655693170937204e+16, 5.851175738224493e+307]}, "duration"),
    ({"frame_rate": 1e308}, "frame_rate"),  # 75 frames in 7e-307 s: the velocity scale overflowed
    ({"frame_rate": 1e5}, "body"),  # 75 frames in 0.74 ms: shorter than any plan
    ({"duration": 1e-300, "constraints": [VELOCITY_AT_START]}, "duration"),
    ({"objective": "mix", "weights": [1e308, 1e308]}, "weights[0]"),  # LinAlgError in the eigen-solver
    ({"constraints": [{"kind": "acceleration", "frame": 0, "values": [1e300, 0.0, 0.0, 0.0]}]},
     "constraints[0].values[0]"),
    ({"velocity_limits": [1e308] * 4}, "velocity_limits[0]"),
])
def test_numbers_outside_the_planners_range_are_a_422_naming_the_field(service: Service, change: dict[str, object],
                                                                        field: str) -> None:
    """Plan numbers are bounded (|values| <= 1e6, 1 ms .. 1e6 s, weights <= 1e6): beyond, a 422 that names the
    field, never a non-finite plan or a 500."""
    body = {"class": "normal", "n_frames": 75, "objective": "velocity", **change}
    with pytest.raises(ServiceError) as caught:
        service.plans.plan("default", "latest", json.dumps(body).encode())
    assert (caught.value.status, caught.value.body.code, caught.value.body.field) == (422, "invalid_request", field)
