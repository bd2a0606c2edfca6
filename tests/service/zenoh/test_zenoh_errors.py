"""Bad requests over Zenoh get error replies with the HTTP body and status, naming the field, from another
process speaking only Zenoh (as a robot would). A key with a wildcard (``fpca/v1/**``, ``fpca/v1/plan/**``, ...)
gets a 400 error reply from every queryable it reaches, at once, and the service logs no traceback."""

from __future__ import annotations

import json
import subprocess
import sys
import textwrap
from typing import Any

import pytest

from tests.support.paths import PROJECT_ROOT
from tests.support.service_process import ServiceProcess

QUERY = textwrap.dedent("""
    import json, sys, zenoh
    endpoint, cases = sys.argv[1], json.loads(sys.stdin.read())
    from service.zenoh_config import zenoh_config
    conf = zenoh_config(mode="client", connect=[endpoint])
    out = []
    with zenoh.open(conf) as session:
        for key, payload in cases:
            replies = list(session.get(key, payload=payload.encode(), timeout=30))
            errors = [json.loads(r.err.payload.to_bytes()) for r in replies if r.err is not None]
            oks = [r for r in replies if r.ok is not None]
            out.append({"errors": errors, "ok": len(oks)})
    print(json.dumps(out))
""")

GOOD: dict[str, Any] = {"class": "normal", "n_frames": 60, "frame_rate": 30.0, "constraints": [
    {"kind": "position", "frame": 0, "values": [0.07, -0.66, -1.19, 0.37], "name": "start"}]}


def with_(**changes: Any) -> str:
    return json.dumps({**GOOD, **changes})


CASES = [
    ("fpca/v1/plan/nope/latest", json.dumps(GOOD), 404, "not_found", "name"),
    ("fpca/v1/plan/default/9", json.dumps(GOOD), 404, "not_found", "version"),
    ("fpca/v1/plan/default/latest", with_(**{"class": "clumsy"}), 404, "not_found", "class"),
    ("fpca/v1/plan/default/latest", '{"n_frames": 60,', 400, "malformed_json", None),
    ("fpca/v1/plan/default/latest", with_(n_frames="60"), 422, "invalid_request", "n_frames"),
    ("fpca/v1/plan/default/latest", with_(frame_rate=False), 422, "invalid_request", "frame_rate"),
    ("fpca/v1/plan/default/latest", with_(joint_limits=[[-0.01, 0.01]] * 4), 422, "infeasible", None),
    ("fpca/v1/plan/default/latest", with_(constraints=[{"frame": 0, "values": [0.1, 0.2]}]), 422,
     "invalid_request", "constraints[0].values"),
    ("fpca/v1/classify/default/latest", json.dumps({"frames": [[0.0, 1.0]] * 8}), 422, "invalid_request",
     "frames[0]"),
]


def test_zenoh_error_replies_carry_status_code_and_field(served_kernel_set: ServiceProcess) -> None:
    cases = [[key, payload] for key, payload, *_ in CASES]
    run = subprocess.run([sys.executable, "-c", QUERY, served_kernel_set.zenoh_endpoint], input=json.dumps(cases),
                         capture_output=True, text=True, timeout=120, cwd=PROJECT_ROOT)
    assert run.returncode == 0, run.stderr[-2000:]
    for (key, _, status, code, field), got in zip(CASES, json.loads(run.stdout), strict=True):
        assert got["ok"] == 0 and len(got["errors"]) == 1, (key, got)
        error = got["errors"][0]
        assert (error["status"], error["code"], error.get("field")) == (status, code, field), (key, error)
        if code == "infeasible":
            assert error["constraint"] == "start" and "joint limits" in error["message"]


@pytest.mark.parametrize("key", ["fpca/v1/plan/default/latest"])
def test_a_good_plan_still_answers_after_the_bad_ones(served_kernel_set: ServiceProcess, key: str) -> None:
    run = subprocess.run([sys.executable, "-c", QUERY, served_kernel_set.zenoh_endpoint],
                         input=json.dumps([[key, json.dumps(GOOD)]]), capture_output=True, text=True, timeout=120,
                         cwd=PROJECT_ROOT)
    assert json.loads(run.stdout) == [{"errors": [], "ok": 1}], run.stderr[-2000:]


# ------------------------------------------------------------------------------------------ keys with wildcards
WILD_QUERY = textwrap.dedent("""
    import json, sys, time, zenoh
    endpoint, timeout, cases = sys.argv[1], float(sys.argv[2]), json.loads(sys.stdin.read())
    from service.zenoh_config import zenoh_config
    out = []
    with zenoh.open(zenoh_config(mode="client", connect=[endpoint])) as session:
        for key, payload in cases:
            start = time.monotonic()
            replies = list(session.get(key, payload=payload.encode(), timeout=timeout,
                                       consolidation=zenoh.ConsolidationMode.NONE))
            out.append({"errors": [json.loads(r.err.payload.to_bytes()) for r in replies if r.err is not None],
                        "ok": sum(r.ok is not None for r in replies), "seconds": time.monotonic() - start})
    print(json.dumps(out))
""")
WILDCARDS = ["fpca/v1/**", "fpca/v1/plan/**", "fpca/**", "fpca/v1/plan/*/latest", "fpca/v1/plan/default/*",
             "fpca/v1/p$*/default/latest", "fpca/v1/classify/**", "fpca/v1/kernel-sets/*", "fpca/v1/kernel-sets/**",
             "fpca/v1/blobs/*", "fpca/v1/*"]
TIMEOUT_S = 20.0


def test_a_key_with_a_wildcard_gets_400_error_replies_at_once_and_no_traceback(
        served_kernel_set: ServiceProcess) -> None:
    """Every queryable the pattern reaches answers 400 (field key) and finalises the query: the client's get ends
    before its timeout, with no answer to a pattern and nothing raised in the service."""
    logged = len(served_kernel_set.log())
    run = subprocess.run([sys.executable, "-c", WILD_QUERY, served_kernel_set.zenoh_endpoint, str(TIMEOUT_S)],
                         input=json.dumps([[key, json.dumps(GOOD)] for key in WILDCARDS]), capture_output=True,
                         text=True, timeout=300, cwd=PROJECT_ROOT)
    assert run.returncode == 0, run.stderr[-2000:]
    for key, got in zip(WILDCARDS, json.loads(run.stdout), strict=True):
        assert got["ok"] == 0 and got["errors"], (key, got)
        for error in got["errors"]:
            assert (error["status"], error["code"], error["field"]) == (400, "invalid_request", "key"), (key, error)
            assert key in error["message"]
        assert got["seconds"] < TIMEOUT_S, (key, got)  # finalised by the service, not ended by the timeout
    assert len(json.loads(run.stdout)[0]["errors"]) >= 5  # fpca/v1/**: plan, classify, kernel-sets, blobs, ping
    new = served_kernel_set.log()[logged:]
    assert "Traceback" not in new and "failed" not in new, new[-3000:]
    good = subprocess.run([sys.executable, "-c", QUERY, served_kernel_set.zenoh_endpoint],
                          input=json.dumps([["fpca/v1/plan/default/latest", json.dumps(GOOD)]]), capture_output=True,
                          text=True, timeout=120, cwd=PROJECT_ROOT)
    assert json.loads(good.stdout) == [{"errors": [], "ok": 1}], good.stderr[-2000:]  # and the service goes on


def test_a_concrete_key_of_the_wrong_shape_is_a_404_naming_the_key(served_kernel_set: ServiceProcess) -> None:
    cases = [["fpca/v1/kernel-sets/default/1/extra", ""], ["fpca/v1/kernel-sets/default/latest/a/b", ""]]
    run = subprocess.run([sys.executable, "-c", QUERY, served_kernel_set.zenoh_endpoint], input=json.dumps(cases),
                         capture_output=True, text=True, timeout=120, cwd=PROJECT_ROOT)
    for got in json.loads(run.stdout):
        assert got["ok"] == 0 and [(e["status"], e["code"], e["field"]) for e in got["errors"]] == [
            (404, "not_found", "key")], got
