"""The service as a real process on loopback: upload real recordings, build through a job while reading its
progress events, plan over HTTP and over Zenoh from another process (bit-identical), build again (version 2,
version 1 unchanged), restart and plan against ``name@1``. A build killed mid-way, and the store it leaves, are
tested in tests/service/store/test_store_faults.py."""

from __future__ import annotations

import json
import subprocess
import sys
import textwrap
from pathlib import Path
from typing import Any

import httpx

from fpca.datasets.bandai import list_bandai
from tests.support.paths import PROJECT_ROOT
from tests.support.requests import thesis_task
from tests.support.service_process import ServiceProcess, http_json, start

NO_DEFAULT = {"FPCA_BUILD_DEFAULT": "false"}
STYLES = ("normal", "elderly")


def upload_files(data_root: Path) -> list[Path]:
    """12 real raises of each of two styles."""
    return [f.path for style in STYLES for f in list_bandai(data_root, styles=[style])[:12]]


def follow_events(base: str, job_url: str, timeout: float = 600.0) -> list[dict[str, Any]]:
    """Every ``job`` event of the job's SSE stream, until it ends."""
    events = []
    with httpx.stream("GET", base + job_url + "/events", timeout=timeout) as r:
        assert r.status_code == 200 and r.headers["content-type"].startswith("text/event-stream")
        for line in r.iter_lines():
            if line.startswith("data: "):
                events.append(json.loads(line[6:]))
    return events


ZENOH_PLAN = textwrap.dedent("""
    import json, sys, zenoh
    endpoint, key, payload = sys.argv[1], sys.argv[2], sys.stdin.read()
    from service.zenoh_config import zenoh_config
    conf = zenoh_config(mode="client", connect=[endpoint])
    with zenoh.open(conf) as session:
        replies = list(session.get(key, payload=payload.encode(), timeout=30))
    ok = [r.ok for r in replies if r.ok is not None]
    if not ok:
        errors = [r.err.payload.to_bytes().decode() for r in replies if r.err is not None]
        print(json.dumps({"zenoh_error": errors}))
    else:
        sys.stdout.write(ok[0].payload.to_bytes().decode())
""")


def plan_over_zenoh(svc: ServiceProcess, key: str, request: dict[str, Any]) -> dict[str, Any]:
    """A plan from a separate process speaking only Zenoh."""
    out = subprocess.run([sys.executable, "-c", ZENOH_PLAN, svc.zenoh_endpoint, key], input=json.dumps(request),
                         capture_output=True, text=True, timeout=120, cwd=PROJECT_ROOT, check=True)
    return json.loads(out.stdout)  # type: ignore[no-any-return]


def test_upload_build_plan_on_both_transports_rebuild_restart(tmp_path: Path, data_root: Path) -> None:
    home = tmp_path / "home"
    svc = start(home, data_root, NO_DEFAULT)
    try:
        base = svc.base_url
        with httpx.Client(base_url=base, timeout=60) as http:
            files = [("files", (p.name, p.read_bytes(), "application/gzip")) for p in upload_files(data_root)]
            r = http.post("/v1/datasets", files=files)
            assert r.status_code == 201, r.text
            dataset = r.json()
            assert dataset["n_files"] == 24

            r = http.post("/v1/kernel-sets/raises/builds", json={"dataset": dataset["id"]})
            assert r.status_code == 202, r.text
            job_url = r.json()["job"]["url"]
            assert r.headers["location"] == job_url
            events = follow_events(base, job_url)
            assert events[-1]["state"] == "succeeded", events[-1]
            stages = [e["stage"] for e in events]
            assert "reading" in stages and "stored" in stages, stages
            progress = [e["progress"] for e in events]
            assert progress == sorted(progress) and progress[-1] == 1.0
            v1 = events[-1]["result"]
            assert v1["version"] == 1
            shown = http.get("/v1/kernel-sets/raises/versions/1").json()
            assert shown["provenance"]["dataset_digest"] == dataset["digest"]
            # the report is a job of its own; it attaches to version 1 when done
            report_job = next(j for j in http.get("/v1/jobs").json()["jobs"] if j["kind"] == "report")
            assert report_job["result"] == v1
            assert follow_events(base, f"/v1/jobs/{report_job['id']}")[-1]["state"] == "succeeded"
            shown = http.get("/v1/kernel-sets/raises/versions/1").json()
            assert shown["report"]["n_trials"] == 24 and "analysis.rrd" in shown["artifacts"]
            npz_1 = http.get("/v1/kernel-sets/raises/versions/1/kernel-set.npz").content

            task = thesis_task(data_root)
            over_http = http.post("/v1/kernel-sets/raises/versions/latest/plan", json=task)
            assert over_http.status_code == 200, over_http.text
            over_zenoh = plan_over_zenoh(svc, "fpca/v1/plan/raises/latest", task)
            assert "zenoh_error" not in over_zenoh, over_zenoh
            assert over_zenoh["trajectory"] == over_http.json()["trajectory"]  # floats equal, bit for bit
            assert over_zenoh["kernel_set"] == over_http.json()["kernel_set"] == v1

            r = http.post("/v1/kernel-sets/raises/builds", json={"dataset": dataset["id"],
                                                                  "options": {"report": False}})
            events = follow_events(base, r.json()["job"]["url"])
            v2 = events[-1]["result"]
            assert events[-1]["state"] == "succeeded" and v2["version"] == 2
            assert v2["digest"] == v1["digest"]  # the same kernels: the same digest, a new version number
            assert http.get("/v1/kernel-sets/raises/versions/1").json()["digest"] == v1["digest"]
            assert http.get("/v1/kernel-sets/raises/versions/1/kernel-set.npz").content == npz_1
    finally:
        svc.stop()

    svc = start(home, data_root, NO_DEFAULT)
    try:
        status, versions = http_json(f"{svc.base_url}/v1/kernel-sets/raises/versions")
        assert status == 200 and [v["version"] for v in versions["versions"]] == [1, 2]
        again = httpx.post(f"{svc.base_url}/v1/kernel-sets/raises/versions/1/plan", json=task, timeout=60)
        assert again.status_code == 200
        assert again.json()["trajectory"] == over_http.json()["trajectory"]
        assert plan_over_zenoh(svc, "fpca/v1/plan/raises/1", task)["trajectory"] == again.json()["trajectory"]
    finally:
        svc.stop()
