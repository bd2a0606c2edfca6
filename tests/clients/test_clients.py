"""The clients against a real ``fpca serve`` on loopback: every method over HTTP and over Zenoh, the same
answers bit for bit on both, the same errors, builds followed by events, and the robot example.

One service per module (the ``served_default`` fixture of tests/conftest.py): it builds the ``default`` kernel set
from the Bandai raises on first start. Tests run in file order: the build tests come last and add ``default@2``.
"""

from __future__ import annotations

import contextlib
import json
import queue
import subprocess
import sys
import threading
import time
from collections.abc import Iterator
from pathlib import Path
from typing import Any

import httpx
import numpy as np
import pytest

from clients import FpcaApiError, FpcaClient, FpcaZenohClient
from clients.examples.robot_replan import thesis_task
from clients.retry import RetryPolicy
from fpca.kernel_set import KernelSet
from service.schemas import JobOut, KernelSetRef, PlanRequestIn, PlanResultOut
from tests.support.paths import PROJECT_ROOT
from tests.support.service_process import ServiceProcess, free_port, wait_until

REQUEST: dict[str, Any] = {"class": "normal", "n_frames": 90, "frame_rate": 30, "constraints": [
    {"kind": "position", "frame": 0, "values": [-0.05, -1.3, 0.2, 0.3], "name": "start"}]}
TERMINAL = {"succeeded", "failed", "cancelled", "interrupted"}
BUILD_TIMEOUT_S = 900.0  # the machines running this are shared and often loaded


@pytest.fixture(scope="module")
def api(served_default: ServiceProcess) -> Iterator[FpcaClient]:
    with FpcaClient(served_default.base_url, timeout=60.0) as client:
        yield client


@pytest.fixture(scope="module")
def zc(served_default: ServiceProcess) -> Iterator[FpcaZenohClient]:
    with FpcaZenohClient(served_default.zenoh_endpoint, mode="client", timeout=30.0) as client:
        yield client


@pytest.fixture(scope="module", params=["http", "zenoh"])
def client(request: pytest.FixtureRequest, api: FpcaClient, zc: FpcaZenohClient) -> FpcaClient | FpcaZenohClient:
    return api if request.param == "http" else zc


def _raises(call: Any) -> FpcaApiError:
    with pytest.raises(FpcaApiError) as info:
        call()
    return info.value


# ------------------------------------------------------------------------------------------ health, nodes


def test_health_ready_and_nodes(api: FpcaClient, zc: FpcaZenohClient) -> None:
    health = api.health()
    assert health.status == "ok" and health.node
    ready = api.ready()
    assert ready.ready and ready.store and ready.zenoh and ready.role == "primary"
    assert health.node in zc.nodes()  # the service's liveliness token
    assert 0 < zc.ping() < 30


# ------------------------------------------------------------------------------------------ kernel sets


def test_kernel_sets_versions_and_metadata_agree(api: FpcaClient, zc: FpcaZenohClient) -> None:
    listing = api.kernel_sets()
    assert listing == zc.kernel_sets()
    default = next(k for k in listing.kernel_sets if k.name == "default")
    assert default.latest.version == 1 and default.n_versions == 1
    versions = api.versions("default")
    assert versions == zc.versions("default")
    assert [v.version for v in versions.versions] == [1]
    meta = api.version("default")
    assert meta == api.version("default@1") == zc.version("default@1")
    assert meta.digest == default.latest.digest
    assert meta.dof_names == ["shoulder_x_right", "shoulder_y_right", "shoulder_z_right", "elbow_flexion_right"]
    assert {"normal", "active"} <= {c.label for c in meta.classes}
    assert meta.provenance["dataset"] == "bandai-namco-2/raise-up-right-hand"


def test_download_and_blob_are_the_kernel_set(api: FpcaClient, zc: FpcaZenohClient) -> None:
    meta = api.version("default@1")
    data = api.download("default@1")
    assert data == api.download("default") == zc.blob(meta.digest)
    assert KernelSet.from_bytes(data).digest == meta.digest
    unknown = _raises(lambda: zc.blob("0" * 64))
    assert (unknown.status, unknown.code, unknown.field) == (404, "not_found", "digest")


# ------------------------------------------------------------------------------------------ plan


def test_plan_is_bit_identical_over_http_and_zenoh(served_default: ServiceProcess, api: FpcaClient,
                                                   zc: FpcaZenohClient) -> None:
    over_http = api.plan("default", REQUEST)
    over_zenoh = zc.plan("default", REQUEST)
    assert over_http.kernel_set == over_zenoh.kernel_set
    assert over_http.kernel_set.version == 1
    for key in ("trajectory", "velocities", "accelerations", "times", "residuals", "max_residual", "dof_names",
                "objective_value", "method", "status", "frame_rate", "label"):
        assert getattr(over_http, key) == getattr(over_zenoh, key), key  # floats compared exactly
    assert np.array_equal(np.asarray(over_http.trajectory), np.asarray(over_zenoh.trajectory))
    assert len(over_http.trajectory) == 90 and len(over_http.trajectory[0]) == 4
    assert over_http.trajectory[0] == pytest.approx(REQUEST["constraints"][0]["values"], abs=1e-9)
    assert over_http.max_residual < 1e-6 and over_http.label == "normal"
    # the models carry the floats exactly as sent: the raw JSON of the same plan parses to the same numbers
    raw = json.loads(httpx.post(f"{served_default.base_url}/v1/kernel-sets/default/versions/1/plan",
                                json=REQUEST, timeout=60).content)
    assert raw["trajectory"] == over_http.trajectory and raw["accelerations"] == over_zenoh.accelerations


def test_plan_takes_a_model_or_a_dict_and_pins_versions(client: FpcaClient | FpcaZenohClient) -> None:
    task = thesis_task("normal", 60)
    from_dict = client.plan("default@1", task)
    from_model = client.plan("default@latest", PlanRequestIn.model_validate(task))
    assert isinstance(from_model, PlanResultOut)
    assert from_dict.trajectory == from_model.trajectory
    # residual labels name their constraint (the bare name, "via", not "'via'")
    assert all(any(name in r.constraint for r in from_dict.residuals) for name in ("start", "via", "end"))
    assert {r.kind for r in from_dict.residuals} == {"position", "velocity"}
    assert from_dict.max_residual < 1e-6
    velocities = np.asarray(from_dict.velocities)
    assert np.abs(velocities[[0, 24, 59]]).max() < 1e-6  # zero velocity at start, via and end


def test_plan_errors_are_the_service_body(client: FpcaClient | FpcaZenohClient) -> None:
    unknown = _raises(lambda: client.plan("no-such-set", REQUEST))
    assert (unknown.status, unknown.code, unknown.field) == (404, "not_found", "name")
    assert "no-such-set" in unknown.message
    no_version = _raises(lambda: client.plan("default@99", REQUEST))
    assert (no_version.status, no_version.code, no_version.field) == (404, "not_found", "version")
    no_class = _raises(lambda: client.plan("default", {**REQUEST, "class": "nonchalant"}))
    assert (no_class.status, no_class.code, no_class.field) == (404, "not_found", "class")
    bad_type = _raises(lambda: client.plan("default", {**REQUEST, "n_frames": "90"}))
    assert (bad_type.status, bad_type.code, bad_type.field) == (422, "invalid_request", "n_frames")
    bad_value = {**REQUEST, "constraints": [{"kind": "position", "frame": 0, "values": [0, 0, "x", 0]}]}
    err = _raises(lambda: client.plan("default", bad_value))
    assert (err.status, err.code, err.field) == (422, "invalid_request", "constraints[0].values[2]")
    strict_bool = _raises(lambda: client.plan("default", {**REQUEST, "record": "false"}))
    assert (strict_bool.status, strict_bool.field) == (422, "record")
    wrong_dof = {**REQUEST, "constraints": [{"kind": "position", "frame": 0, "values": [0.0, 0.0]}]}
    err = _raises(lambda: client.plan("default", wrong_dof))
    assert (err.status, err.code, err.field) == (422, "invalid_request", "constraints[0].values")
    assert err.body.status in (None, 422)  # Zenoh bodies carry the HTTP status, HTTP bodies do not
    with pytest.raises(ValueError, match="reference"):
        client.plan("default@v1", REQUEST)  # not a reference: refused before anything is sent


def test_plan_recording_over_http(api: FpcaClient) -> None:
    plan = api.plan("default", {**REQUEST, "record": True})
    assert plan.recording and plan.recording.startswith("/v1/recordings/")
    assert len(api.recording(plan.recording)) > 100


# ------------------------------------------------------------------------------------------ classify


def test_classify_over_both_transports(api: FpcaClient, zc: FpcaZenohClient) -> None:
    frames = np.asarray(api.plan("default", REQUEST).trajectory)
    over_http = api.classify("default", frames)
    over_zenoh = zc.classify("default@1", frames.tolist())
    assert over_http == over_zenoh
    labels = {c.label for c in api.version("default").classes}
    assert over_http.label in labels and set(over_http.distances) <= labels
    assert over_http.kernel_set.version == 1
    in_degrees = zc.classify("default", np.degrees(frames), units="deg")
    assert in_degrees.label == over_http.label
    assert in_degrees.distances == pytest.approx(over_http.distances, rel=1e-9)
    for c in (api, zc):
        err = _raises(lambda c=c: c.classify("default", frames[:, :3]))
        assert (err.status, err.code, err.field) == (422, "invalid_request", "frames[0]")
        err = _raises(lambda c=c: c.classify("nothing", frames))
        assert (err.status, err.code, err.field) == (404, "not_found", "name")


# ------------------------------------------------------------------------------------------ transport failures


def test_unreachable_services_are_unavailable() -> None:
    port = free_port()  # nothing listens there
    with FpcaClient(f"http://127.0.0.1:{port}", timeout=5) as nowhere:
        err = _raises(nowhere.health)
    assert (err.status, err.code) == (0, "unavailable") and f"127.0.0.1:{port}" in err.message
    err = _raises(lambda: FpcaZenohClient(f"tcp/127.0.0.1:{port}", mode="client"))
    assert (err.status, err.code) == (0, "unavailable") and f"127.0.0.1:{port}" in err.message
    with FpcaZenohClient(f"tcp/127.0.0.1:{port}", mode="peer", timeout=0.3) as alone:  # a peer opens alone
        err = _raises(lambda: alone.plan("default", REQUEST))
        assert (err.status, err.code) == (0, "unavailable") and "fpca/v1/plan/default/latest" in err.message


def test_http_client_sends_the_token_and_reads_foreign_errors() -> None:
    seen: list[httpx.Request] = []

    def handler(request: httpx.Request) -> httpx.Response:
        seen.append(request)
        if request.url.path == "/v1/health":
            return httpx.Response(502, text="<html>bad gateway</html>")
        return httpx.Response(403, json={"code": "forbidden", "message": "the bearer token is not the service's"})

    with FpcaClient("http://fpca.invalid", token="s3cret", transport=httpx.MockTransport(handler)) as c:
        err = _raises(lambda: c.cancel("0123456789abcdef"))
        assert (err.status, err.code) == (403, "forbidden")
        err = _raises(c.health)
        assert err.status == 502 and err.code == "internal" and "bad gateway" in err.message
    assert all(r.headers["authorization"] == "Bearer s3cret" for r in seen)
    assert seen[0].method == "DELETE" and seen[0].url.path == "/v1/jobs/0123456789abcdef"


# ------------------------------------------------------------------------------------------ the robot example


def _example(*args: str, timeout: float = 120) -> subprocess.CompletedProcess[str]:
    return subprocess.run([sys.executable, "-m", "clients.examples.robot_replan", *args], cwd=PROJECT_ROOT,
                          capture_output=True, text=True, timeout=timeout)


def test_robot_example_once(served_default: ServiceProcess) -> None:
    done = _example("--connect", served_default.zenoh_endpoint, "--kernel-set", "default", "--class", "normal",
                    "--once")
    assert done.returncode == 0, done.stderr
    assert "planned 60 frames with default@1" in done.stdout and "max residual" in done.stdout


def test_robot_example_reports_errors(served_default: ServiceProcess) -> None:
    done = _example("--connect", served_default.zenoh_endpoint, "--kernel-set", "no-such-set", "--once")
    assert done.returncode == 2 and "not_found" in done.stderr


# ------------------------------------------------------------------------------------------ datasets


def _bandai_files(data_root: Path, style: str, n: int) -> list[Path]:
    folder = data_root / "bandai-namco-2" / "raise-up-right-hand"
    return sorted(folder.glob(f"*_{style}_*.bvh.gz"))[:n]


@pytest.fixture(scope="module")
def uploaded(api: FpcaClient, data_root: Path) -> Any:
    return api.upload(_bandai_files(data_root, "normal", 10) + _bandai_files(data_root, "active", 10))


def test_upload_and_list_datasets(api: FpcaClient, uploaded: Any, data_root: Path, tmp_path: Path) -> None:
    assert uploaded.n_files == len(uploaded.files) == 20
    assert all(f.name.endswith(".bvh.gz") and len(f.sha256) == 64 for f in uploaded.files)
    assert uploaded.id in {d.id for d in api.datasets().datasets}
    assert api.dataset(uploaded.id) == uploaded
    junk = tmp_path / "junk.bvh"
    junk.write_text("not a recording\n")
    err = _raises(lambda: api.upload([junk]))
    assert err.status == 422 and err.code == "invalid_request" and "junk.bvh" in err.message
    err = _raises(lambda: api.dataset("no-such-dataset"))
    assert (err.status, err.code, err.field) == (404, "not_found", "dataset")


# ------------------------------------------------------------------------------------------ builds and jobs


def _lines(process: subprocess.Popen[str]) -> queue.Queue[str]:
    """The process's output lines (stdout and stderr), read on a thread: a hung child cannot hang the test."""
    out: queue.Queue[str] = queue.Queue()

    def pump() -> None:
        assert process.stdout is not None
        for line in process.stdout:
            out.put(line)

    threading.Thread(target=pump, daemon=True).start()
    return out


def _drain(lines: queue.Queue[str]) -> list[str]:
    got = []
    with contextlib.suppress(queue.Empty):
        while True:
            got.append(lines.get(timeout=1.0))
    return got


def test_build_events_wait_and_new_version(served_default: ServiceProcess, api: FpcaClient, zc: FpcaZenohClient,
                                           uploaded: Any) -> None:
    """A build of default@2 from the upload, followed four ways: wait() over SSE, events(), the job's Zenoh
    publications, and the version event (which the robot example also re-plans on)."""
    versions: list[KernelSetRef] = []
    any_versions: list[KernelSetRef] = []
    job_updates: list[JobOut] = []
    got_version = threading.Event()
    robot = subprocess.Popen([sys.executable, "-m", "clients.examples.robot_replan", "--connect",
                              served_default.zenoh_endpoint, "--class", "normal", "--wait-version",
                              str(BUILD_TIMEOUT_S)], cwd=PROJECT_ROOT, stdout=subprocess.PIPE,
                             stderr=subprocess.STDOUT, text=True)
    lines = _lines(robot)
    try:
        assert "planned" in lines.get(timeout=120)
        assert "waiting for new versions" in lines.get(timeout=60)  # subscribed before the build starts

        def on_version(ref: KernelSetRef) -> None:
            versions.append(ref)
            got_version.set()

        with zc.subscribe_versions("default", on_version), zc.subscribe_versions("*", any_versions.append):
            job = api.build("default", uploaded.id, styles=["normal", "active"], report=False)
            assert job.kind == "build" and job.name == "default" and job.state in ("queued", "running")
            with zc.subscribe_job(job.id, job_updates.append):
                seen: list[JobOut] = []
                final = api.wait(job.id, on_progress=seen.append, timeout=BUILD_TIMEOUT_S)
                assert got_version.wait(30), "no version event over zenoh"
                # the same publication reaches the "*" subscriber on its own callback, not necessarily first
                wait_until(lambda: final.result in any_versions, 30, message="the version event on '*'")
                wait_until(lambda: any(u.state in TERMINAL for u in job_updates), 30,
                           message="the job's terminal state over zenoh")
        assert final.state == "succeeded", final.error
        assert final.result is not None and final.result.name == "default" and final.result.version == 2
        assert final.progress == 1.0 and {"reading", "kernels"} <= set(final.stages)
        assert seen[-1] == final and seen[0].state in ("queued", "running")
        progress = [s.progress for s in seen]
        assert progress == sorted(progress), progress
        assert versions == [final.result] and final.result in any_versions
        assert job_updates[-1].state == "succeeded" and job_updates[-1].result == final.result
        assert any(u.stage == "stored" for u in job_updates + seen)
        # after the end, the event stream gives the final state once and ends; job() agrees
        assert list(api.events(job.id)) == [final] == [api.job(job.id)]
        robot.wait(timeout=120)
    finally:
        if robot.poll() is None:
            robot.kill()
            robot.wait()
    robot_out = "".join(_drain(lines))
    assert robot.returncode == 0, robot_out
    digest = final.result.digest
    assert f"new version default@2, digest {digest}" in robot_out
    assert f"planned 60 frames with default@2 (digest {digest[:12]})" in robot_out
    # the new version is the latest on both transports; version 1 still plans, and differently
    assert api.version("default").digest == zc.version("default@2").digest == digest
    assert digest != api.version("default@1").digest
    assert [v.version for v in zc.versions("default").versions] == [1, 2]
    assert zc.plan("default", REQUEST).kernel_set.version == 2
    assert api.plan("default@1", REQUEST).trajectory == zc.plan("default@1", REQUEST).trajectory


def test_default_build_attaches_its_recording(api: FpcaClient) -> None:
    """The first build's report and Rerun recording attach to default@1 (a report job of its own, which may
    still be running after the builds above)."""
    meta = wait_until(lambda: (lambda m: m if "analysis.rrd" in m.artifacts else None)(api.version("default@1")),
                      900, interval=1.0, message="the report of default@1")
    assert meta.report is not None
    assert api.analysis_recording("default@1")[:4] == b"RRF2"
    err = _raises(lambda: api.analysis_recording("default@2"))  # built with report=False
    assert (err.status, err.code) == (404, "not_found")


def test_cancel_and_wait_timeout(api: FpcaClient) -> None:
    # the 371 server-side raises: reading alone takes seconds, so a 0.3 s wait times out and a cancel finds the
    # job running (a small upload can finish within the 0.3 s)
    job = api.build("cancelled-set", "bandai-namco-2/raise-up-right-hand", report=False)
    if job.state not in TERMINAL:
        err = _raises(lambda: api.wait(job.id, timeout=0.3))
        assert (err.status, err.code) == (0, "timeout")
    cancelled = api.cancel(job.id)
    assert cancelled.state == "cancelled"
    assert api.wait(job.id, timeout=60).state == "cancelled"
    again = _raises(lambda: api.cancel(job.id))
    assert (again.status, again.code) == (409, "conflict")
    assert "cancelled-set" not in {k.name for k in api.kernel_sets().kernel_sets}


def test_job_errors(api: FpcaClient) -> None:
    err = _raises(lambda: api.job("0123456789abcdef"))
    assert (err.status, err.code, err.field) == (404, "not_found", "job")
    err = _raises(lambda: list(api.events("0123456789abcdef")))
    assert (err.status, err.code) == (404, "not_found")
    err = _raises(lambda: api.build("default", "no-such-dataset"))
    assert (err.status, err.code, err.field) == (404, "not_found", "dataset")
    err = _raises(lambda: api.build("default", "bandai-namco-2/raise-up-right-hand", n_harmonics="many"))
    assert (err.status, err.code, err.field) == (422, "invalid_request", "options.n_harmonics")


def test_subscriptions_close_and_the_client_closes_cleanly(served_default: ServiceProcess) -> None:
    start = time.perf_counter()
    with FpcaZenohClient(served_default.zenoh_endpoint, mode="peer") as peer:
        sub = peer.subscribe_versions("*", lambda _ref: None)
        assert peer.plan("default@1", REQUEST).kernel_set.version == 1
        sub.close()
        sub.close()  # idempotent
        peer.subscribe_job("0123456789abcdef", lambda _job: None)  # closed with the client
    assert time.perf_counter() - start < 30
    err = _raises(lambda: peer.plan("default", REQUEST))
    assert err.code == "unavailable"


def test_job_events_skip_keep_alive_comments_and_end_at_the_terminal_state() -> None:
    """The SSE stream as the service writes it: a keep-alive comment (``: ...``) between events is skipped, other
    events are ignored, and the stream ends after the first terminal state (later lines are not read)."""
    def job(state: str, progress: float) -> str:
        return json.dumps({"id": "0123456789abcdef", "kind": "build", "state": state, "stage": "fpca",
                           "progress": progress, "created_at": "2026-12-22T00:00:00Z",
                           "updated_at": "2026-12-22T00:00:01Z"})

    stream = (f"event: job\ndata: {job('running', 0.25)}\n\n: keep-alive\n\nevent: progress\ndata: ignored\n\n"
              f": keep-alive\nevent: job\ndata: {job('succeeded', 1.0)}\n\nevent: job\ndata: {job('failed', 1.0)}\n\n")

    def answer(request: httpx.Request) -> httpx.Response:
        assert request.url.path == "/v1/jobs/0123456789abcdef/events"
        return httpx.Response(200, text=stream, headers={"content-type": "text/event-stream"})

    with FpcaClient("http://fpca.test", transport=httpx.MockTransport(answer)) as api:
        seen = list(api.events("0123456789abcdef"))
    assert [(j.state, j.progress) for j in seen] == [("running", 0.25), ("succeeded", 1.0)]


def _job_json(state: str) -> str:
    return json.dumps({"id": "0123456789abcdef", "kind": "build", "state": state, "stage": "fpca", "progress": 1.0,
                       "created_at": "2026-12-22T00:00:00Z", "updated_at": "2026-12-22T00:00:01Z"})


def test_wait_keeps_looking_while_the_service_cannot_be_reached_then_returns_its_answer() -> None:
    """wait() through a restart: the event stream and the job's state both unreachable (connection refused, no
    retries inside a call), then the service is back and the job reads ``interrupted``: that is returned."""
    calls: list[str] = []

    def answer(request: httpx.Request) -> httpx.Response:
        calls.append(request.url.path.rsplit("/", 1)[1])
        if len(calls) <= 4:  # down: events, job, events, job
            raise httpx.ConnectError("connection refused", request=request)
        if request.url.path.endswith("/events"):
            return httpx.Response(200, text=f"event: job\ndata: {_job_json('interrupted')}\n\n",
                                  headers={"content-type": "text/event-stream"})
        return httpx.Response(200, text=_job_json("interrupted"), headers={"content-type": "application/json"})

    with FpcaClient("http://fpca.test", transport=httpx.MockTransport(answer), retry=RetryPolicy(attempts=1)) as api:
        last = api.wait("0123456789abcdef", timeout=120)
    assert last.state == "interrupted"
    assert calls[:5] == ["events", "0123456789abcdef", "events", "0123456789abcdef", "events"]
