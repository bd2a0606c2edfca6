"""Bad requests over Zenoh get error replies with the HTTP body and status, naming the field, from another
process speaking only Zenoh (as a robot would)."""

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
