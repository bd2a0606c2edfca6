"""Safe to share over HTTP, in-process (the app factory, a temporary store): what a client without the token, or
with a careless one, cannot do (docs/RELIABILITY.md, "Safe to share").

Bodies are sent to the ASGI app message by message (64 KiB each, as uvicorn hands them over), so these tests
count how much of a body the service read before it answered: a body past its limit is refused after at most
one message beyond the limit, and a token route reads nothing before it has checked the token. The same promises
on a real ``fpca serve`` (memory of a 300 MB chunked body, slow clients, an upload checked while health
answers): tests/service/api/test_attacks_served.py.
"""

from __future__ import annotations

import json
from collections.abc import Iterable, Iterator
from pathlib import Path
from typing import Any

import numpy as np
import pytest
from fastapi.testclient import TestClient
from starlette.types import ASGIApp, Message

from fpca.datasets.bandai import list_bandai, load_bandai
from fpca.errors import InputError
from fpca.kernel_build import build_kernel_set
from fpca.kernel_set import KernelSet
from service.app import create_app
from service.settings import Settings

TOKEN = "s3cret-token"
AUTH = {"Authorization": f"Bearer {TOKEN}"}
CHUNK = 64 * 1024
BODY_LIMIT = 1 << 20
UPLOAD_LIMIT = 3_000_000


@pytest.fixture(scope="module")
def kernel_set(data_root: Path) -> KernelSet:
    return build_kernel_set(load_bandai(data_root, styles=["normal", "elderly"]))


def make_client(home: Path, data_root: Path | None, **settings: Any) -> TestClient:
    values: dict[str, Any] = {"home": home, "data": data_root, "token": TOKEN, "rerun_live": "none",
                              "max_body_bytes": BODY_LIMIT, "max_upload_bytes": UPLOAD_LIMIT,
                              "max_upload_file_bytes": 2_000_000, **settings}
    return TestClient(create_app(Settings(**values), jobs_enabled=False, zenoh_enabled=False, build_default=False))


@pytest.fixture(scope="module")
def client(tmp_path_factory: pytest.TempPathFactory, data_root: Path, kernel_set: KernelSet) -> Iterator[TestClient]:
    with make_client(tmp_path_factory.mktemp("home"), data_root) as c:
        c.app.state.service.kernel_sets.create("raise", kernel_set, {"dataset": "test"})  # type: ignore[attr-defined]
        yield c


# ------------------------------------------------------------------------------------------ the ASGI app itself


class Sent:
    """What one ASGI request got: the status, headers and body of the answer, and how many body messages the
    app read."""

    def __init__(self, status: int, headers: dict[str, str], body: bytes, read: int) -> None:
        self.status, self.headers, self.body, self.read = status, headers, body, read

    def json(self) -> Any:
        return json.loads(self.body)


def send(client: TestClient, method: str, path: str, chunks: Iterable[bytes], headers: dict[str, str] | None = None,
         declared: int | None = None) -> Sent:
    """``method path`` to the app with its body as ``chunks`` (one ``http.request`` message each; chunked unless
    ``declared`` gives a Content-Length)."""
    raw = [(k.lower().encode(), v.encode("latin-1") if isinstance(v, str) else v) for k, v in (headers or {}).items()]
    raw.append((b"content-length", str(declared).encode()) if declared is not None
               else (b"transfer-encoding", b"chunked"))
    scope = {"type": "http", "asgi": {"version": "3.0", "spec_version": "2.3"}, "http_version": "1.1",
             "method": method, "scheme": "http", "path": path, "raw_path": path.encode(), "query_string": b"",
             "root_path": "", "headers": raw, "client": ("127.0.0.1", 50000), "server": ("127.0.0.1", 8000),
             "state": {}}
    source = iter(chunks)
    pending = [next(source, None)]
    read = [0]
    out: list[Message] = []

    async def receive() -> Message:
        chunk = pending[0]
        if chunk is None:
            return {"type": "http.disconnect"}
        pending[0] = next(source, None)
        read[0] += 1
        return {"type": "http.request", "body": chunk, "more_body": pending[0] is not None}

    async def sent(message: Message) -> None:
        out.append(message)

    app: ASGIApp = client.app

    async def request() -> None:
        await app(scope, receive, sent)

    assert client.portal is not None  # (inside the client's `with`: its event loop runs)
    client.portal.call(request)
    start = next(m for m in out if m["type"] == "http.response.start")
    body = b"".join(m.get("body", b"") for m in out if m["type"] == "http.response.body")
    return Sent(start["status"], {k.decode(): v.decode() for k, v in start["headers"]}, body, read[0])


def chunks_of(total: int, chunk: bytes = b"x" * CHUNK) -> Iterator[bytes]:
    for _ in range(total // len(chunk)):
        yield chunk


def multipart(files: list[tuple[bytes, bytes]], boundary: bytes = b"fpca-test-boundary") -> tuple[bytes, str]:
    """A multipart/form-data body of ``(file name as sent, content)`` under the field ``files``, written by hand
    (a client library would escape what these tests need to send as it is)."""
    out = b""
    for name, data in files:
        out += (b"--" + boundary + b'\r\nContent-Disposition: form-data; name="files"; filename="' + name
                + b'"\r\nContent-Type: application/octet-stream\r\n\r\n' + data + b"\r\n")
    return out + b"--" + boundary + b"--\r\n", f"multipart/form-data; boundary={boundary.decode()}"


# ------------------------------------------------------------------------------------------ 1. body limits


@pytest.mark.parametrize(("method", "path", "headers"), [
    ("POST", "/v1/kernel-sets/raise/versions/latest/plan", {}),
    ("POST", "/v1/kernel-sets/raise/versions/latest/classify", {}),
    ("POST", "/v1/kernel-sets/raise/builds", AUTH),
    ("POST", "/v1/datasets/ingested/trials", AUTH),
])
def test_a_chunked_json_body_is_refused_as_soon_as_it_passes_the_limit(client: TestClient, method: str, path: str,
                                                                       headers: dict[str, str]) -> None:
    sent = send(client, method, path, chunks_of(64 << 20), {"content-type": "application/json", **headers})
    assert sent.status == 413 and sent.json()["code"] == "too_large", sent.body
    assert sent.read <= BODY_LIMIT // CHUNK + 1  # one message past the limit, not the 64 MiB sent
    assert sent.headers["connection"] == "close"  # the rest of the body is never read


def test_an_upload_is_refused_as_soon_as_it_passes_its_limit(client: TestClient) -> None:
    body, kind = multipart([(b"big.bvh", b"x" * (64 << 20))])
    parts = (body[i:i + CHUNK] for i in range(0, len(body), CHUNK))
    sent = send(client, "POST", "/v1/datasets", parts, {"content-type": kind, **AUTH})
    assert sent.status == 413 and sent.json()["code"] == "too_large" and sent.json()["field"] == "files", sent.body
    assert sent.read <= (UPLOAD_LIMIT + (1 << 20)) // CHUNK + 1
    assert sent.headers["connection"] == "close"


def test_a_declared_length_over_the_limit_is_refused_before_the_body_is_read(client: TestClient) -> None:
    sent = send(client, "POST", "/v1/kernel-sets/raise/versions/latest/plan", chunks_of(8 << 20),
                {"content-type": "application/json"}, declared=8 << 20)
    assert sent.status == 413 and sent.read == 0 and str(BODY_LIMIT) in sent.json()["message"]
    sent = send(client, "POST", "/v1/datasets", chunks_of(8 << 20), {"content-type": "multipart/form-data; b=x",
                                                                      **AUTH}, declared=8 << 20)
    assert sent.status == 413 and sent.read == 0 and sent.json()["field"] == "files"


def test_a_body_within_the_limit_still_arrives_whole(client: TestClient, kernel_set: KernelSet) -> None:
    ck = kernel_set["normal"]
    pose = ck.mean_trajectory(np.linspace(0, 1, 2))
    doc = json.dumps({"class": "normal", "n_frames": 60, "frame_rate": 30.0, "constraints": [
        {"kind": "position", "frame": 0, "values": pose[0].tolist()},
        {"kind": "position", "frame": 59, "values": pose[1].tolist()}]}).encode()
    padded = doc[:-1] + b" " * (BODY_LIMIT - len(doc) - 1) + b"}"  # exactly the limit, in 16 messages
    sent = send(client, "POST", "/v1/kernel-sets/raise/versions/latest/plan",
                (padded[i:i + CHUNK] for i in range(0, len(padded), CHUNK)), {"content-type": "application/json"})
    assert sent.status == 200, sent.body
    assert "connection" not in sent.headers  # read to its end: the connection stays open


# ------------------------------------------------------------------------------------------ 1. token before body

TOKEN_ROUTES = [("POST", "/v1/kernel-sets/raise/builds"), ("POST", "/v1/datasets"),
                ("POST", "/v1/datasets/ingested/trials"), ("POST", "/v1/datasets/ingested/seal"),
                ("DELETE", "/v1/jobs/0123456789abcdef")]


@pytest.mark.parametrize(("method", "path"), TOKEN_ROUTES)
def test_token_routes_check_the_token_before_reading_the_body(client: TestClient, method: str, path: str) -> None:
    kind = "multipart/form-data; boundary=x" if path == "/v1/datasets" else "application/json"
    for headers, status in (({}, 401), ({"Authorization": f"Bearer {TOKEN}x"}, 403),
                            ({"Authorization": f"Basic {TOKEN}"}, 401)):
        sent = send(client, method, path, [b"{not json"] * 4, {"content-type": kind, **headers})
        assert sent.status == status, (path, headers, sent.body)
        assert sent.read == 0, f"{method} {path} read {sent.read} body message(s) before checking the token"
        assert sent.headers["connection"] == "close"


# ------------------------------------------------------------------------------------------ 4. never a 500


@pytest.mark.parametrize("name", [b"a" * 296 + b".bvh", "\u00e9".encode() * 148 + b".bvh", b"a\x00b.bvh",
                                  b"line\x01feed.bvh.gz"])
def test_odd_upload_file_names_are_a_422_naming_files(client: TestClient, data_root: Path, name: bytes) -> None:
    real = list_bandai(data_root, styles=["normal"])[0].path.read_bytes()
    body, kind = multipart([(name, real)])
    r = client.post("/v1/datasets", content=body, headers={"content-type": kind, **AUTH})
    assert r.status_code == 422, r.text
    assert r.json()["code"] == "invalid_request" and r.json()["field"] == "files"


def test_a_bearer_token_outside_ascii_is_a_403_and_such_a_token_works(tmp_path: Path) -> None:
    with make_client(tmp_path / "a", None) as c:
        for given in ("Bearer t\u00f6k\u00e9n".encode(), b"Bearer \xff\xfe", "Bearer s3cret-t\u00f6ken".encode()):
            r = c.post("/v1/kernel-sets/raise/builds", json={"dataset": "west"}, headers={"Authorization": given})
            assert r.status_code == 403 and r.json()["code"] == "forbidden", (given, r.text)
    with make_client(tmp_path / "b", None, token="t\u00f6k\u00e9n") as c:  # a UTF-8 token, sent as UTF-8 bytes
        r = c.post("/v1/kernel-sets/raise/builds", json={"dataset": "west"},
                   headers={"Authorization": "Bearer t\u00f6k\u00e9n".encode()})
        assert r.status_code not in (401, 403, 500), r.text  # past the token (then 404: no West data here)
        r = c.post("/v1/kernel-sets/raise/builds", json={"dataset": "west"}, headers={"Authorization": "Bearer tok"})
        assert r.status_code == 403


# ------------------------------------------------------------------------------------------ 5. writes need the token


def plan_doc(kernel_set: KernelSet, record: bool) -> dict[str, Any]:
    pose = kernel_set["normal"].mean_trajectory(np.linspace(0, 1, 2))
    return {"class": "normal", "n_frames": 40, "frame_rate": 30.0, "record": record,
            "constraints": [{"kind": "position", "frame": 0, "values": pose[0].tolist()},
                            {"kind": "position", "frame": 39, "values": pose[1].tolist()}]}


def test_recording_a_plan_is_a_write_that_needs_the_token(client: TestClient, kernel_set: KernelSet) -> None:
    plan = "/v1/kernel-sets/raise/versions/latest/plan"
    for headers in ({}, {"Authorization": f"Bearer {TOKEN}x"}, {"Authorization": "Basic x"}):
        r = client.post(plan, json=plan_doc(kernel_set, True), headers=headers)
        assert r.status_code == 401 and r.json()["field"] == "record", (headers, r.text)
    r = client.post(plan, json=plan_doc(kernel_set, False))
    assert r.status_code == 200, r.text  # reading needs no token
    r = client.post(plan, json=plan_doc(kernel_set, True), headers=AUTH)
    assert r.status_code == 200, r.text
    assert "recording" in json.dumps(r.json())


def test_without_a_token_configured_anyone_may_record(tmp_path: Path, kernel_set: KernelSet) -> None:
    with make_client(tmp_path, None, token=None) as c:
        c.app.state.service.kernel_sets.create("raise", kernel_set, {"dataset": "test"})  # type: ignore[attr-defined]
        r = c.post("/v1/kernel-sets/raise/versions/latest/plan", json=plan_doc(kernel_set, True))
        assert r.status_code == 200, r.text


# ------------------------------------------------------------------------------------------ 6. kernel-set names


@pytest.mark.parametrize("name", ["%2e%2e", "%2e", "..", "Upper", "-lead", ".hidden", "a" * 65, "sp%20ace",
                                  "new%0a"])
def test_kernel_set_names_are_lower_case_words_never_dot_or_dot_dot(client: TestClient, name: str) -> None:
    r = client.post(f"/v1/kernel-sets/{name}/builds", headers=AUTH,
                    json={"dataset": "bandai-namco-2/raise-up-right-hand"})
    assert r.status_code in (404, 422) and r.status_code != 202, (name, r.text)  # ('..' may collapse: no route)
    if r.status_code == 422:
        assert r.json()["field"] in ("path.name", "name"), r.text
    assert client.get(f"/v1/kernel-sets/{name}/versions").status_code in (404, 422)


def test_the_use_case_refuses_such_names_too(client: TestClient) -> None:
    from service.core.errors import ServiceError

    builds = client.app.state.service.builds  # type: ignore[attr-defined]
    for name in ("..", ".", "Raise", "a" * 65, "x/y", "new\n"):
        with pytest.raises(ServiceError) as caught:
            builds.submit(name, {"dataset": "bandai-namco-2/raise-up-right-hand"})
        assert caught.value.status == 422 and caught.value.body.field == "name", name
    for name in ("raise", "a", "0.9_x-y", "a" * 64):  # valid: past the name (then 503: no build workers here)
        with pytest.raises(ServiceError) as caught:
            builds.submit(name, {"dataset": "bandai-namco-2/raise-up-right-hand"})
        assert caught.value.status == 503, (name, caught.value.body)


# ------------------------------------------------------------------------------------------ 7. builds refused early


def no_server_path(text: str, *roots: Path) -> None:
    for root in roots:
        assert str(root) not in text, text
    assert "/work/" not in text and "/tmp/" not in text and "/home/" not in text, text


@pytest.mark.parametrize(("body", "status", "field"), [
    ({"dataset": "bandai-namco-2/nosuch"}, 404, "dataset"),
    ({"dataset": "bandai-namco-2", "options": {"motion": "nosuch"}}, 404, "dataset"),
    ({"dataset": "bandai-namco-2/raise-up-right-hand", "options": {"styles": ["nosuch"]}}, 422, "options.styles"),
    ({"dataset": "bandai-namco-2/raise-up-right-hand", "options": {"styles": ["normal", "nosuch"]}}, 422,
     "options.styles"),
    ({"dataset": "bandai-namco-2", "options": {"motion": ".."}}, 422, "options.motion"),
    ({"dataset": "west", "options": {"styles": ["normal"]}}, 422, "options.styles"),
    ({"dataset": "ds-0123456789abcdef"}, 404, "dataset"),
])
def test_a_build_of_what_the_server_lacks_is_refused_when_asked(client: TestClient, data_root: Path,
                                                                body: dict[str, Any], status: int,
                                                                field: str) -> None:
    r = client.post("/v1/kernel-sets/raise/builds", headers=AUTH, json=body)
    assert r.status_code == status and r.json()["field"] == field, r.text
    no_server_path(r.text, data_root, client.app.state.service.settings.home)  # type: ignore[attr-defined]
    if body["dataset"] == "bandai-namco-2/nosuch":
        assert "'bandai-namco-2/nosuch'" in r.json()["message"]  # as the client wrote it


def test_an_unknown_style_of_an_upload_is_refused_when_asked(client: TestClient, data_root: Path) -> None:
    files = [f.path for f in list_bandai(data_root, styles=["normal"])[:2]]
    r = client.post("/v1/datasets", headers=AUTH,
                    files=[("files", (p.name, p.read_bytes(), "application/gzip")) for p in files])
    assert r.status_code == 201, r.text
    build = {"dataset": r.json()["id"], "options": {"styles": ["elderly"]}}
    r = client.post("/v1/kernel-sets/raise/builds", headers=AUTH, json=build)
    assert r.status_code == 422 and r.json()["field"] == "options.styles" and "normal" in r.json()["message"]


def test_a_server_without_the_data_names_no_path(tmp_path: Path) -> None:
    empty = tmp_path / "no-data"
    empty.mkdir()
    with make_client(tmp_path / "home", empty) as c:
        r = c.post("/v1/kernel-sets/raise/builds", headers=AUTH, json={"dataset": "bandai-namco-2/raise-up-right-hand"})
        assert r.status_code == 404 and r.json()["field"] == "dataset", r.text
        no_server_path(r.text, empty, tmp_path)


def test_a_failed_build_names_files_as_the_client_knows_them(data_root: Path) -> None:
    from service.build_worker import _error_body

    motion = data_root / "bandai-namco-2" / "raise-up-right-hand" / "dataset-2_x_normal_001.bvh.gz"
    spec = {"data_root": str(data_root), "files": None}
    body = _error_body(InputError("truncated: header says 50 frames", source=motion, line=3), spec)
    assert body["message"].startswith("bandai-namco-2/raise-up-right-hand/dataset-2_x_normal_001.bvh.gz, line 3")
    uploaded = {"data_root": None, "files": [{"name": "mine.bvh", "path": "/var/lib/fpca/blobs/ab/abcdef"}]}
    body = _error_body(InputError("bad", source="/tmp/fpca-build-x1y2/mine.bvh"), uploaded)
    assert body["message"] == "mine.bvh: bad"
    body = _error_body(FileNotFoundError(2, "No such file", "/var/lib/fpca/blobs/ab/abcdef"), uploaded)
    no_server_path(body["message"])
    assert "/var/lib" not in body["message"] and "mine.bvh" in body["message"], body


# ------------------------------------------------------------------------------------------ 8. ready means ready


def test_not_ready_while_the_default_kernel_set_cannot_be_built(tmp_path: Path, data_root: Path) -> None:
    settings = Settings(home=tmp_path / "home", data=data_root, rerun_live="none", zenoh_listen="none",
                        default_dataset="bandai-namco-2/nosuch")
    with TestClient(create_app(settings, zenoh_enabled=False)) as c:  # build workers on, default build on
        r = c.get("/v1/ready")
        assert r.status_code == 503 and r.json()["ready"] is False, r.text
        assert "'default'" in r.json()["detail"] and "nosuch" in r.json()["detail"], r.text
        no_server_path(r.text, data_root)
        assert c.get("/v1/health").status_code == 200  # alive, not ready


def test_store_failures_name_the_store_by_its_setting_not_its_path(tmp_path: Path, kernel_set: KernelSet) -> None:
    with make_client(tmp_path / "home", None) as c:
        svc = c.app.state.service  # type: ignore[attr-defined]
        row = svc.kernel_sets.create("raise", kernel_set, {"dataset": "test"})
        svc.store.blob_path(row.blob).unlink()  # the blob is gone (a disk that lost it)
        r = c.get("/v1/kernel-sets/raise/versions/1/kernel-set.npz")
        assert r.status_code == 500 and r.json()["code"] == "corrupt", r.text
        assert "FPCA_HOME" in r.json()["message"], r.text
        no_server_path(r.text, tmp_path)


def test_a_job_that_failed_on_the_server_names_no_path(tmp_path: Path) -> None:
    with make_client(tmp_path / "home", None) as c:
        store = c.app.state.service.store  # type: ignore[attr-defined]
        job = store.create_job("build", "raise", {"dataset": "west"})
        store.update_job(job["id"], state="failed", error={  # what the server writes when its disk is full
            "code": "internal", "message": f"storing the result failed: no room for a blob in {store.blob_dir}"})
        for r in (c.get(f"/v1/jobs/{job['id']}"), c.get("/v1/jobs"), c.get(f"/v1/jobs/{job['id']}/events")):
            assert r.status_code == 200 and "FPCA_HOME/blobs" in r.text, r.text
            no_server_path(r.text, tmp_path)


# ------------------------------------------------------------------- the body limit alone (service.api.limits)


def test_an_upload_may_carry_one_mib_of_multipart_framing_past_its_files_limit() -> None:
    """docs/RELIABILITY.md: the multipart body of an upload is bounded by ``FPCA_MAX_UPLOAD_BYTES`` + 1 MiB (its
    boundaries and part headers), every other body by ``FPCA_MAX_BODY_BYTES``; the refusal names ``files``."""
    from service.api.limits import body_limit

    settings = Settings(max_upload_bytes=5_000_000, max_body_bytes=70_000)
    assert body_limit(settings, "POST", "/v1/datasets") == (5_000_000 + 1_048_576, "files")
    for method, path in (("POST", "/v1/kernel-sets/default/versions/1/plan"), ("PUT", "/v1/datasets"),
                         ("POST", "/v1/datasets/abc/trials")):
        assert body_limit(settings, method, path) == (70_000, None)


def _through_body_limit(app: ASGIApp, chunks: list[bytes],
                        limit: int = 10) -> tuple[list[Message], BaseException | None]:
    """Run ``app`` behind :class:`BodyLimit` (body limit ``limit`` bytes) on a chunked POST of ``chunks``:
    (the messages sent to the client, the exception that left the middleware)."""
    import asyncio
    from types import SimpleNamespace

    from service.api.limits import BodyLimit

    settings = Settings(max_body_bytes=limit)
    scope = {"type": "http", "method": "POST", "path": "/v1/plan", "headers": [(b"transfer-encoding", b"chunked")],
             "app": SimpleNamespace(state=SimpleNamespace(service=SimpleNamespace(settings=settings)))}
    incoming = [{"type": "http.request", "body": c, "more_body": i < len(chunks) - 1} for i, c in enumerate(chunks)]
    sent: list[Message] = []

    async def receive() -> Message:
        return incoming.pop(0) if incoming else {"type": "http.disconnect"}

    async def send(message: Message) -> None:
        sent.append(message)

    try:
        asyncio.run(BodyLimit(app)(scope, receive, send))
    except BaseException as exc:  # noqa: BLE001 - what left the middleware is the result
        return sent, exc
    return sent, None


def test_a_refusal_the_application_lets_through_is_answered_as_the_413_and_other_errors_propagate() -> None:
    """An application that reads the body without catching anything (no FastAPI handlers): the body limit's own
    refusal becomes the 413 JSON answer and goes no further; any other error of the application leaves the
    middleware unchanged."""
    from service.core.errors import ServiceError

    async def reads_all(scope: Any, receive: Any, send: Any) -> None:
        while (await receive()).get("more_body"):
            pass

    sent, escaped = _through_body_limit(reads_all, [b"12345", b"67890", b"x"])
    assert escaped is None
    assert [m["type"] for m in sent] == ["http.response.start", "http.response.body"] and sent[0]["status"] == 413
    assert json.loads(sent[1]["body"])["code"] == "too_large" and (b"connection", b"close") in sent[0]["headers"]
    other = ServiceError(409, "conflict", "another error")

    async def refuses(scope: Any, receive: Any, send: Any) -> None:
        await receive()
        raise other

    sent, escaped = _through_body_limit(refuses, [b"12345"])
    assert escaped is other and sent == []
