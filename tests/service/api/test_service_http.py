"""The HTTP API in-process (the app factory with a temporary store): routes, the one error body, limits.

Kernel sets are built in the test process from the real Bandai raises (two styles) and stored through the
use cases (service.core), so these tests need no worker process; builds, restarts and Zenoh are tested on a
real process in tests/service/core/test_jobs_e2e.py.
"""

from __future__ import annotations

import gzip
import json
import re
from collections.abc import Iterator
from pathlib import Path

import numpy as np
import pytest
from fastapi.testclient import TestClient

from fpca.datasets.bandai import list_bandai, load_bandai
from fpca.kernel_build import build_kernel_set
from fpca.kernel_set import KernelSet
from service.app import create_app
from service.core.errors import ServiceError
from service.core.kernel_sets import KernelSets
from service.settings import Settings

PLAN = "/v1/kernel-sets/raise/versions/latest/plan"


@pytest.fixture(scope="module")
def kernel_set(data_root: Path) -> KernelSet:
    return build_kernel_set(load_bandai(data_root, styles=["normal", "elderly"]))


@pytest.fixture(scope="module")
def client(tmp_path_factory: pytest.TempPathFactory, kernel_set: KernelSet, data_root: Path) -> Iterator[TestClient]:
    settings = Settings(home=tmp_path_factory.mktemp("home"), data=data_root, token="s3cret",
                        max_upload_files=5, max_upload_bytes=2_000_000, rerun_live="none")
    app = create_app(settings, jobs_enabled=False, zenoh_enabled=False, build_default=False)
    with TestClient(app) as c:
        app.state.service.kernel_sets.create("raise", kernel_set, {"dataset": "test"})
        yield c


def task(kernel_set: KernelSet, n: int = 80) -> dict[str, object]:
    ck = kernel_set["normal"]
    pose = ck.mean_trajectory(np.linspace(0, 1, 3))
    return {"class": "normal", "n_frames": n, "frame_rate": 30.0,
            "constraints": [{"kind": "position", "frame": 0, "values": pose[0].tolist(), "name": "start"},
                            {"kind": "position", "frame": n // 2, "values": pose[1].tolist(), "name": "top"},
                            {"kind": "position", "frame": n - 1, "values": pose[2].tolist(), "name": "end"},
                            {"kind": "velocity", "frame": 0, "values": [0, 0, 0, 0], "name": "start velocity"}]}


def test_plan_meets_its_constraints_and_names_the_kernel_set(client: TestClient, kernel_set: KernelSet) -> None:
    r = client.post(PLAN, json=task(kernel_set))
    assert r.status_code == 200, r.text
    doc = r.json()
    assert np.asarray(doc["trajectory"]).shape == (80, 4) == np.asarray(doc["accelerations"]).shape
    assert doc["objective"] == "map" and doc["max_residual"] < 1e-8
    assert doc["kernel_set"] == {"name": "raise", "version": 1, "digest": kernel_set.digest}
    assert [r["constraint"] for r in doc["residuals"]][:1] == ["start"]  # the name, not "'start'"
    assert doc["times"][1] == pytest.approx(1 / 30)


def test_plan_by_version_number_and_the_library_agree(client: TestClient, kernel_set: KernelSet) -> None:
    from fpca.planning import Planner
    from service.core.wire import wire_plan_request
    from service.schemas import PlanRequestIn

    doc = task(kernel_set)
    r = client.post("/v1/kernel-sets/raise/versions/1/plan", json=doc)
    expected = Planner(kernel_set["normal"]).plan(wire_plan_request(PlanRequestIn.model_validate(doc), kernel_set))
    np.testing.assert_array_equal(np.asarray(r.json()["trajectory"]), expected.trajectory)


def error_of(r: object) -> dict[str, str]:
    body = r.json()  # type: ignore[attr-defined]
    assert set(body) <= {"code", "message", "field", "constraint"}, body
    return body  # type: ignore[no-any-return]


@pytest.mark.parametrize(("mutate", "status", "code", "field"), [
    (lambda d: d.update(n_frames=False), 422, "invalid_request", "n_frames"),
    (lambda d: d.update(n_frames="80"), 422, "invalid_request", "n_frames"),
    (lambda d: d["constraints"][2]["values"].__setitem__(1, False), 422, "invalid_request", "constraints[2].values[1]"),
    (lambda d: d["constraints"][1].update(values=[0.1, 0.2]), 422, "invalid_request", "constraints[1].values"),
    (lambda d: d["constraints"][0].update(time=0.5), 422, "invalid_request", "constraints[0]"),
    (lambda d: d["constraints"][0].update(frame=500), 422, "invalid_request", "constraints[0].frame"),
    (lambda d: d.update(score_bounds="false"), 422, "invalid_request", "score_bounds"),
    (lambda d: d.update(objective="fastest"), 422, "invalid_request", "objective"),
    (lambda d: d.update(colour="red"), 422, "invalid_request", "colour"),
    (lambda d: d.update(frame_rate=0), 422, "invalid_request", "frame_rate"),
    (lambda d: d.update(joint_limits=[[-1, 1]] * 3), 422, "invalid_request", "joint_limits"),
    (lambda d: d.update(joint_limits="nao"), 422, "invalid_request", "joint_limits"),
    (lambda d: d.update(**{"class": "clumsy"}), 404, "not_found", "class"),
    (lambda d: d.update(joint_limits=[[-0.01, 0.01]] * 4), 422, "infeasible", None),
])
def test_bad_plan_requests_get_a_4xx_naming_the_field(client: TestClient, kernel_set: KernelSet, mutate: object,
                                                      status: int, code: str, field: str | None) -> None:
    doc = json.loads(json.dumps(task(kernel_set)))
    mutate(doc)  # type: ignore[operator]
    r = client.post(PLAN, json=doc)
    assert r.status_code == status, r.text
    body = error_of(r)
    assert body["code"] == code
    if field is not None:
        assert body["field"] == field, body
    if code == "infeasible":
        assert "joint limit" in body["message"] and body["constraint"] == "start"


def test_unknown_kernel_set_and_version_are_404(client: TestClient, kernel_set: KernelSet) -> None:
    r = client.post("/v1/kernel-sets/nope/versions/latest/plan", json=task(kernel_set))
    assert r.status_code == 404 and error_of(r)["field"] == "name"
    r = client.post("/v1/kernel-sets/raise/versions/7/plan", json=task(kernel_set))
    assert r.status_code == 404 and error_of(r)["field"] == "version" and "no version 7" in r.json()["message"]
    assert client.get("/v1/kernel-sets/raise/versions/latest").json()["digest"] == kernel_set.digest
    assert client.get("/v1/nowhere").status_code == 404 and error_of(client.get("/v1/nowhere"))["code"] == "not_found"


def test_an_invalid_body_names_its_first_problem_and_counts_the_others(client: TestClient,
                                                                         kernel_set: KernelSet) -> None:
    one, two = {"n_frames": "many"}, {"n_frames": "many", "frame_rate": "fast"}
    for wrong, more in ((one, ""), (two, " (and 1 more problem)"), ({**two, "objective": 3}, " (and 2 more problems)")):
        r = client.post(PLAN, json={**task(kernel_set), **wrong})
        body = error_of(r)
        assert (r.status_code, body["code"], body["field"]) == (422, "invalid_request", "n_frames"), r.text
        assert body["message"].startswith("n_frames: ") and body["message"].endswith(f'got "many"{more}'), body


def test_a_version_number_beyond_the_stores_integers_is_not_found_before_the_store_is_asked() -> None:
    """HTTP paths hold at most 9 digits; a Zenoh key has no limit, so the core refuses a number SQLite cannot hold
    (2^63 and above) as 404 itself, and passes every smaller one to the store."""
    for number in (1, 7, 2**62, 2**63 - 1):
        assert KernelSets._number("raise", str(number)) == number == KernelSets._number("raise", number)
    for number in (2**63, 2**64, 10**30):
        with pytest.raises(ServiceError) as caught:
            KernelSets._number("raise", str(number))
        assert (caught.value.status, caught.value.body.field) == (404, "version")
        assert caught.value.body.message == f"kernel set 'raise' has no version {str(number)[:20]}..."


def test_cancelling_a_job_where_no_jobs_run_is_404_naming_the_job(client: TestClient) -> None:
    r = client.delete("/v1/jobs/0123456789abcdef", headers=AUTH)
    assert r.status_code == 404 and error_of(r)["field"] == "job", r.text
    assert r.json()["message"] == "no job '0123456789abcdef'"


def test_a_recording_is_served_by_its_sha_and_an_unknown_one_is_404(client: TestClient) -> None:
    app_store = client.app.state.service.store  # type: ignore[attr-defined]
    sha = app_store.put_blob(b"a stored recording", "recording")
    r = client.get(f"/v1/recordings/{sha}")
    assert (r.status_code, r.content, r.headers["content-type"]) == (200, b"a stored recording",
                                                                    "application/octet-stream")
    r = client.get(f"/v1/recordings/{'0' * 64}")
    assert r.status_code == 404 and error_of(r) == {"code": "not_found", "message": "no recording 000000000000",
                                                    "field": "sha"}, r.text


def test_malformed_json_is_400_and_oversized_bodies_413(client: TestClient) -> None:
    r = client.post(PLAN, content=b'{"n_frames": 80,', headers={"content-type": "application/json"})
    assert r.status_code == 400 and error_of(r)["code"] == "malformed_json"
    r = client.post(PLAN, content=b"", headers={"content-type": "application/json"})
    assert r.status_code == 400
    r = client.post(PLAN, content=b"[" + b"0," * 3_000_000 + b"0]", headers={"content-type": "application/json"})
    assert r.status_code == 413 and error_of(r)["code"] == "too_large"


def test_classify_a_real_trial_of_each_class(client: TestClient, data_root: Path) -> None:
    for style in ("normal", "elderly"):
        trial = load_bandai(data_root, styles=[style])[3]
        r = client.post("/v1/kernel-sets/raise/versions/latest/classify", json={"frames": trial.data.tolist()})
        assert r.status_code == 200, r.text
        doc = r.json()
        assert set(doc["distances"]) == {"normal", "elderly"} and doc["class"] in doc["distances"]
    r = client.post("/v1/kernel-sets/raise/versions/latest/classify", json={"frames": [[0.0, 1.0]] * 10})
    assert r.status_code == 422 and error_of(r)["field"] == "frames[0]"


def test_mutating_calls_need_the_token(client: TestClient) -> None:
    r = client.post("/v1/kernel-sets/raise/builds", json={"dataset": "west"})
    assert r.status_code == 401 and error_of(r)["code"] == "unauthorized"
    r = client.post("/v1/kernel-sets/raise/builds", json={"dataset": "west"}, headers={"Authorization": "Bearer x"})
    assert r.status_code == 403 and error_of(r)["code"] == "forbidden"


AUTH = {"Authorization": "Bearer s3cret"}


def test_uploads_store_real_recordings_and_refuse_what_is_not_one(client: TestClient, data_root: Path) -> None:
    files = [f.path for f in list_bandai(data_root, styles=["normal"])][:3]
    r = client.post("/v1/datasets", headers=AUTH,
                    files=[("files", (p.name, p.read_bytes(), "application/gzip")) for p in files])
    assert r.status_code == 201, r.text
    doc = r.json()
    assert doc["n_files"] == 3 and doc["id"].startswith("ds-")
    assert client.get(f"/v1/datasets/{doc['id']}").json() == doc
    assert doc["id"] in [d["id"] for d in client.get("/v1/datasets").json()["datasets"]]
    bad = gzip.compress(b"HIERARCHY\nROOT Hips\n{\n")
    r = client.post("/v1/datasets", headers=AUTH, files=[("files", ("broken.bvh.gz", bad, "application/gzip"))])
    assert r.status_code == 422 and "broken.bvh.gz" in error_of(r)["message"], r.text
    r = client.post("/v1/datasets", headers=AUTH, files=[("files", ("notes.txt", b"hello", "text/plain"))])
    assert r.status_code == 422 and "not a recording" in error_of(r)["message"]
    r = client.post("/v1/datasets", headers=AUTH,
                    files=[("files", (f"x{i}.bvh", b"x", "text/plain")) for i in range(6)])
    assert r.status_code == 413 and error_of(r)["code"] == "too_large"
    r = client.post("/v1/datasets", headers=AUTH, files=[("files", ("big.bvh", b"0" * 2_100_000, "text/plain"))])
    assert r.status_code == 413


def test_health_ready_metrics_and_openapi(client: TestClient, kernel_set: KernelSet) -> None:
    assert client.get("/v1/health").json()["status"] == "ok"
    ready = client.get("/v1/ready")  # Zenoh is off in this app (create_app's flag): fine, not a problem
    assert ready.status_code == 200 and ready.json() == {"ready": True, "store": True, "zenoh": True,
                                                         "role": "primary", "detail": ""}, ready.text
    client.post(PLAN, json=task(kernel_set))
    text = client.get("/metrics").text
    solved = re.search(r"^fpca_plan_solve_seconds_count (\S+)$", text, flags=re.M)
    assert solved is not None and float(solved.group(1)) >= 1
    assert "fpca_http_requests_total" in text and 'route="/v1/kernel-sets/{name}/versions/{version}/plan"' in text
    plan_route = 'method="POST",route="/v1/kernel-sets/{name}/versions/{version}/plan"'
    took = re.search(r"^fpca_http_request_seconds_sum\{" + re.escape(plan_route) + r"\} (\S+)$", text, flags=re.M)
    count = re.search(r"^fpca_http_request_seconds_count\{" + re.escape(plan_route) + r"\} (\S+)$", text, flags=re.M)
    assert took is not None and count is not None and float(count.group(1)) >= 1
    assert 0 < float(took.group(1)) / float(count.group(1)) < 60  # seconds a plan took, not a clock reading
    spec = client.get("/openapi.json").json()
    plan = spec["paths"]["/v1/kernel-sets/{name}/versions/{version}/plan"]["post"]
    assert plan["requestBody"]["content"]["application/json"]["schema"]["$ref"].endswith("PlanRequestIn")
    assert "PlanRequestIn" in spec["components"]["schemas"] and "422" in plan["responses"]


def test_concurrent_plans_through_the_use_case_are_bit_identical_to_serial(client: TestClient,
                                                                            kernel_set: KernelSet) -> None:
    """8 threads x 200 mixed requests on one service (one planner per class) give the bytes of serial runs."""
    import random
    from concurrent.futures import ThreadPoolExecutor

    svc = client.app.state.service  # type: ignore[attr-defined]
    rng = np.random.default_rng(3)
    requests = []
    for i in range(200):
        doc = task(kernel_set, n=int(rng.choice([60, 75, 90])))
        for c in doc["constraints"][:3]:  # type: ignore[index]
            c["values"] = (np.asarray(c["values"]) + rng.normal(0, 0.02, 4)).tolist()
        doc["class"] = "normal" if i % 3 else "elderly"
        doc["objective"] = ("map", "velocity", "mix")[i % 3]
        if i % 4 == 1:
            doc["joint_limits"] = [[-3.0, 3.0]] * 4
        if i % 5 == 2:
            doc["velocity_limits"] = [20.0] * 4
        if i % 7 == 3:
            doc["score_bounds"] = True
        requests.append(json.dumps(doc).encode())

    def run(body: bytes) -> bytes:
        try:
            return svc.plans.plan("raise", "1", body)  # type: ignore[no-any-return]
        except Exception as exc:  # noqa: BLE001 - infeasible requests must fail the same way too
            return f"{type(exc).__name__}: {exc}".encode()

    def strip_time(result: bytes) -> bytes:
        return re.sub(rb'"solve_time_s":[^,]+,', b"", result)

    import re

    serial = [strip_time(run(b)) for b in requests]
    orders = [random.Random(k).sample(range(200), 200) for k in range(8)]
    with ThreadPoolExecutor(8) as pool:
        results = list(pool.map(lambda order: [(i, strip_time(run(requests[i]))) for i in order], orders))
    for per_thread in results:
        for i, result in per_thread:
            assert result == serial[i], i


def test_a_jobs_event_stream_sends_a_keep_alive_comment_while_nothing_changes(
        client: TestClient, monkeypatch: pytest.MonkeyPatch) -> None:
    """A job that stays queued (this app runs no jobs): after its first ``job`` event the stream sends the SSE
    comment ``: keep-alive`` each ``KEEPALIVE_S`` without an event (proxies close idle streams), and no second
    event."""
    from service.api import jobs

    monkeypatch.setattr(jobs, "KEEPALIVE_S", 0.05)
    store = client.app.state.service.store  # type: ignore[attr-defined]
    job = store.create_job("build", "raise", {"dataset": "test"})
    lines: list[str] = []
    try:
        with client.stream("GET", f"/v1/jobs/{job['id']}/events") as r:
            assert r.status_code == 200
            for line in r.iter_lines():
                lines.append(line)
                if lines.count(": keep-alive") == 2:
                    break
    finally:  # the module's other tests see no active job
        store.update_job(job["id"], state="cancelled", stage="cancelled")
    assert lines[0] == "event: job" and json.loads(lines[1].removeprefix("data: "))["state"] == "queued"
    assert lines[2:] == ["", ": keep-alive", "", ": keep-alive"]
