"""Safe to share, on a real ``fpca serve`` (uvicorn, httptools, uvloop) on loopback: what a slow or hostile client
costs the process (docs/RELIABILITY.md, "Safe to share").

- A 300 MB chunked body is refused once it passes the limit, and the server's peak memory grows by no more than
  the limit (plus about a megabyte), measured from ``/proc/<pid>/status``.
- 50 connections that never finish their headers, 10 that send nothing, one that dribbles a byte at a time and
  one whose body stops are closed by the server after ``FPCA_HEADER_TIMEOUT_S``; ``/v1/health`` answers meanwhile.
- ``/v1/health`` answers while a maximal upload (a generated, valid ``.bvh.gz`` at the test's upload limits) is
  checked: the check runs in a child process, not on the event loop.

No timing is asserted: waits are bounded (a failure takes at most about a minute), and what is measured is
printed.
"""

from __future__ import annotations

import contextlib
import gzip
import json
import socket
import threading
import time
from collections.abc import Iterator
from pathlib import Path
from typing import Any

import httpx
import pytest

from fpca.datasets.bandai import list_bandai
from tests.service.test_datasets import long_bvh
from tests.support.service_process import (
    ServiceProcess,
    http_json,
    memory_kib,
    reset_peak_memory,
    start,
    start_live,
    wait_until,
)

TOKEN = "served-token"
AUTH = {"Authorization": f"Bearer {TOKEN}"}
BODY_LIMIT = 1 << 20
HEADER_TIMEOUT_S = 2.0
CHUNK = 64 * 1024
BIG_FRAMES = 30_000  # 39 MB of BVH text, 9 MB of gzip: seconds to check, hundreds of MB (in the child)
WAIT_S = 60.0  # the longest any wait here may take


@pytest.fixture(scope="module")
def big_upload(data_root: Path) -> bytes:
    return long_bvh(list_bandai(data_root, styles=["normal"])[0].path, BIG_FRAMES)


@pytest.fixture(scope="module")
def served(tmp_path_factory: pytest.TempPathFactory, data_root: Path, big_upload: bytes) -> Iterator[ServiceProcess]:
    inflated = len(gzip.decompress(big_upload))
    env = {"FPCA_TOKEN": TOKEN, "FPCA_BUILD_DEFAULT": "false", "FPCA_MAX_BODY_BYTES": str(BODY_LIMIT),
           "FPCA_HEADER_TIMEOUT_S": str(HEADER_TIMEOUT_S), "FPCA_RERUN_LIVE": "none",
           # the generated recording is the largest upload these limits allow
           "FPCA_MAX_UPLOAD_FILE_BYTES": str(len(big_upload)), "FPCA_MAX_UPLOAD_BYTES": str(len(big_upload) + 4096),
           "FPCA_MAX_UPLOAD_INFLATED_BYTES": str(inflated)}
    svc = start(tmp_path_factory.mktemp("home"), data_root, env)
    try:
        yield svc
    finally:
        svc.stop()
        assert "Traceback" not in svc.log(), svc.log_tail(60)


def connect(svc: ServiceProcess) -> socket.socket:
    return socket.create_connection(("127.0.0.1", svc.port), timeout=WAIT_S)


def read_until_closed(s: socket.socket, deadline: float) -> bytes:
    """What the server sent until it closed the connection (AssertionError when it is still open at
    ``deadline``, a time.monotonic())."""
    out = b""
    while True:
        s.settimeout(max(0.01, deadline - time.monotonic()))
        try:
            data = s.recv(65536)
        except TimeoutError:
            raise AssertionError(f"the server kept the connection open (after {out[:80]!r})") from None
        except ConnectionResetError:
            return out
        if not data:
            return out
        out += data


def send_chunked(svc: ServiceProcess, path: str, total: int, headers: str = "",
                 prefix: bytes = b"") -> tuple[bytes, int]:
    """POST ``prefix`` and ``total`` bytes more as a chunked body to ``path``; (what the server answered, bytes
    sent before it closed the connection)."""
    s = connect(svc)
    chunk = b"%x\r\n" % CHUNK + b"x" * CHUNK + b"\r\n"
    sent = 0
    with s:
        s.sendall(f"POST {path} HTTP/1.1\r\nHost: 127.0.0.1\r\nTransfer-Encoding: chunked\r\n{headers}\r\n".encode())
        with contextlib.suppress(BrokenPipeError, ConnectionResetError):
            if prefix:
                s.sendall(b"%x\r\n" % len(prefix) + prefix + b"\r\n")
            while sent < total:
                s.sendall(chunk)
                sent += CHUNK
            s.sendall(b"0\r\n\r\n")
        return read_until_closed(s, time.monotonic() + WAIT_S), sent


# ------------------------------------------------------------------------------------------ 1. body limits


MULTIPART = b'--b\r\nContent-Disposition: form-data; name="files"; filename="big.bvh"\r\n\r\n'


@pytest.mark.parametrize(("path", "headers", "prefix", "limit"), [
    ("/v1/kernel-sets/default/versions/latest/plan", "Content-Type: application/json\r\n", b"", BODY_LIMIT),
    ("/v1/datasets", f"Content-Type: multipart/form-data; boundary=b\r\nAuthorization: Bearer {TOKEN}\r\n",
     MULTIPART, None),
])
def test_a_300_mb_chunked_body_costs_no_more_than_its_limit(served: ServiceProcess, path: str, headers: str,
                                                           prefix: bytes, limit: int | None) -> None:
    send_chunked(served, path, 4 * BODY_LIMIT, headers, prefix)  # the refusal's code paths, warmed
    before = reset_peak_memory(served.process)
    started = time.perf_counter()
    answer, sent = send_chunked(served, path, 300 << 20, headers, prefix)
    took = time.perf_counter() - started
    grown = (memory_kib(served.process, "VmHWM") - before) * 1024
    print(f"\n{path}: answered after {sent / 2**20:.1f} MiB sent in {took:.2f} s; peak memory +{grown / 2**20:.2f} MiB")
    assert grown <= (limit or 0) + (2 << 20), f"peak memory grew {grown} bytes (limit {limit})"  # the upload's
    # files are spooled to disk past 1 MiB each: its memory stays as small as a JSON body's
    assert answer.startswith(b"HTTP/1.1 413 "), answer[:300]
    assert b'"code":"too_large"' in answer and b"connection: close" in answer.lower()
    assert sent < 300 << 20  # the server stopped reading: the client could not send it all
    assert http_json(f"{served.base_url}/v1/health")[0] == 200


# ------------------------------------------------------------------------------------------ 2. slow clients


def test_slow_clients_are_cut_off_after_the_header_timeout(served: ServiceProcess) -> None:
    partial = [connect(served) for _ in range(50)]
    for s in partial:
        s.sendall(b"GET /v1/health HTTP/1.1\r\nHost: 127.0.0.1\r\nX-Slow: ")  # headers never finished
    silent = [connect(served) for _ in range(10)]  # nothing at all
    body = connect(served)  # headers complete, then the body stops
    body.sendall(b"POST /v1/kernel-sets/default/versions/latest/plan HTTP/1.1\r\nHost: 127.0.0.1\r\n"
                 b"Content-Type: application/json\r\nContent-Length: 1000\r\n\r\n{\"n_frames\": ")
    dribbled: list[str] = []

    def dribble() -> None:  # a byte every 0.25 s: each arrives well within the timeout, the headers never
        with connect(served) as s:
            try:
                for i in range(int(4 * WAIT_S)):
                    s.sendall(b"GET /v1/health HTTP/1.1\r\nHost: 127.0.0.1\r\nX-Slow: "[i:i + 1] or b"x")
                    time.sleep(0.25)
                dribbled.append("still open")
            except (BrokenPipeError, ConnectionResetError):
                dribbled.append("closed")

    dribbler = threading.Thread(target=dribble)
    dribbler.start()
    try:
        status, doc = http_json(f"{served.base_url}/v1/health", timeout=WAIT_S)
        assert status == 200 and doc["status"] == "ok"  # while 62 slow connections are open
        deadline = time.monotonic() + WAIT_S
        answers = [read_until_closed(s, deadline) for s in [*partial, *silent, body]]
        for answer in answers:
            assert answer == b"" or answer.startswith(b"HTTP/1.1 408 "), answer[:200]
        assert answers[-1].startswith(b"HTTP/1.1 408 ")  # the stalled body is told why
        assert http_json(f"{served.base_url}/v1/health", timeout=WAIT_S)[0] == 200
    finally:
        for s in [*partial, *silent, body]:
            s.close()
        dribbler.join(2 * WAIT_S)
    assert dribbled == ["closed"]


def test_a_client_that_keeps_up_is_served(served: ServiceProcess) -> None:
    with connect(served) as s:  # a request in pieces, each well within the timeout, and keep-alive between two
        for piece in (b"GET /v1/health HTTP/1.1\r\n", b"Host: 127.0.0.1\r\n", b"\r\n"):
            s.sendall(piece)
            time.sleep(HEADER_TIMEOUT_S / 8)
        s.settimeout(WAIT_S)
        first = s.recv(65536)
        s.sendall(b"GET /v1/health HTTP/1.1\r\nHost: 127.0.0.1\r\nConnection: close\r\n\r\n")
        second = read_until_closed(s, time.monotonic() + WAIT_S)
    assert first.startswith(b"HTTP/1.1 200 ") and second.startswith(b"HTTP/1.1 200 "), (first, second)


# ------------------------------------------------------------------------------------------ 3. uploads off the loop


def test_health_answers_while_a_maximal_upload_is_checked(served: ServiceProcess, big_upload: bytes) -> None:
    mark = len(served.log())
    result: dict[str, Any] = {}

    def upload() -> None:
        result["response"] = httpx.post(f"{served.base_url}/v1/datasets", headers=AUTH, timeout=300,
                                        files=[("files", ("long.bvh.gz", big_upload, "application/gzip"))])

    uploader = threading.Thread(target=upload)
    uploader.start()
    try:
        wait_until(lambda: "checking 1 uploaded file(s)" in served.log()[mark:], WAIT_S, interval=0.02,
                   message="the upload's check started", process=served.process)
        answered = [http_json(f"{served.base_url}/v1/health", timeout=WAIT_S)[0] for _ in range(3)]
        in_flight = uploader.is_alive()
    finally:
        uploader.join(300)
    print(f"\nupload of {len(big_upload) / 2**20:.1f} MiB ({BIG_FRAMES} frames): "
          f"{served.log()[mark:].strip().splitlines()[-1:]}")
    assert answered == [200, 200, 200] and in_flight  # health answered while the upload was being checked
    response = result["response"]
    assert response.status_code == 201, response.text
    assert response.json()["files"][0]["name"] == "long.bvh.gz"


# ------------------------------------------------------------------------------------------ 8. ready means ready


def test_ready_only_once_the_default_kernel_set_can_be_planned(tmp_path: Path, data_root: Path) -> None:
    svc = start_live(tmp_path / "home", data_root, {"FPCA_RERUN_LIVE": "none"})  # builds default on first start
    seen: list[tuple[int, int, str]] = []  # (ready, versions/latest of default, the readiness detail)

    def ready() -> bool:
        status, doc = http_json(f"{svc.base_url}/v1/ready")
        version = http_json(f"{svc.base_url}/v1/kernel-sets/default/versions/latest")[0]  # asked after readiness
        seen.append((status, version, doc.get("detail", "") if isinstance(doc, dict) else ""))
        return status == 200

    try:
        wait_until(ready, 900, interval=0.25, message="ready", process=svc.process)
        r = httpx.post(f"{svc.base_url}/v1/kernel-sets/default/versions/latest/plan", timeout=60,
                       json={"class": "normal", "n_frames": 40, "frame_rate": 30.0})
        assert r.status_code == 200, r.text
    finally:
        svc.stop()
    print(f"\nnot ready for {sum(s == 503 for s, _, _ in seen)} of {len(seen)} polls; first: {seen[0]}")
    assert all(version == 200 for status, version, _ in seen if status == 200)  # ready: default is there
    assert seen[0][0] == 503 and "building kernel set 'default'" in seen[0][2], seen[0]  # (a build takes seconds)


def test_a_request_line_the_parser_refuses_gets_a_json_error(served: ServiceProcess) -> None:
    """A path past the HTTP parser's 64 KB limit: 400 with the wire's error body (uvicorn's own answer was
    text/plain, which schemathesis found undocumented), and the service keeps serving."""
    with contextlib.closing(socket.create_connection(("127.0.0.1", served.port), timeout=WAIT_S)) as conn:
        conn.sendall(f"GET /v1/datasets/x/trials/{'%C3%9D' * 12_000}/trial.mcap HTTP/1.1\r\nhost: x\r\n\r\n".encode())
        answer = b""
        while chunk := conn.recv(65536):
            answer += chunk
    head, _, body = answer.partition(b"\r\n\r\n")
    assert head.startswith(b"HTTP/1.1 400") and b"content-type: application/json" in head, answer[:300]
    assert json.loads(body)["code"] == "malformed_request"
    assert http_json(f"{served.base_url}/v1/health")[0] == 200
