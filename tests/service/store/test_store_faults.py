"""The store under faults of a real ``fpca serve`` process, and what survives them.

SIGKILL while a build reads its recordings, over an empty store: no version appears, the job reads ``interrupted``
after the restart. Every other test starts from a copy of one store holding ``default@1`` (kernels of the real
Bandai normal and elderly raises) and ``default@2`` (normal only), then: SIGKILL mid-build, SIGKILL mid-upload
(while the body streams and while the files are checked and stored), a full disk (``RLIMIT_FSIZE`` on the service
process, SIGXFSZ ignored, so writes fail with EFBIG) and a flipped byte in a stored blob. After each, a restart
must serve every complete version (the store check passes, each plans), nothing half-written is visible, and the
damaged version (only it) is refused.
"""

from __future__ import annotations

import gzip
import resource
import shutil
import signal
import socket
import threading
import time
from pathlib import Path
from typing import Any

import httpx
import pytest

from fpca.datasets.bandai import list_bandai, load_bandai
from fpca.kernel_build import build_kernel_set
from service.store import Store
from tests.support.requests import thesis_task
from tests.support.service_process import ServiceProcess, http_json, start, store_check, store_kernel_set, wait_until

NO_DEFAULT = {"FPCA_BUILD_DEFAULT": "false"}
# kernels of a style the seed lacks: a new blob to write (identical kernels would reuse the stored blob)
BUILD = {"dataset": "bandai-namco-2/raise-up-right-hand", "options": {"styles": ["active"], "report": False}}


@pytest.fixture(scope="module")
def seed(tmp_path_factory: pytest.TempPathFactory, data_root: Path) -> Path:
    """A closed store with default@1 (normal + elderly) and default@2 (normal)."""
    home = tmp_path_factory.mktemp("seed") / "home"
    for styles in (["normal", "elderly"], ["normal"]):
        store_kernel_set(home, "default", build_kernel_set(load_bandai(data_root, styles=styles)),
                         {"dataset": f"test: {', '.join(styles)}"})
    return home


@pytest.fixture
def home(seed: Path, tmp_path: Path) -> Path:
    copy = tmp_path / "home"
    shutil.copytree(seed, copy)
    return copy


@pytest.fixture(scope="module")
def request_doc(data_root: Path) -> dict[str, Any]:
    return thesis_task(data_root)


def plan(svc: ServiceProcess, version: int | str, request: dict[str, Any]) -> httpx.Response:
    return httpx.post(f"{svc.base_url}/v1/kernel-sets/default/versions/{version}/plan", json=request, timeout=60)


def assert_every_version_served(svc: ServiceProcess, request: dict[str, Any], at_least: int = 2) -> list[int]:
    """Every version the service lists plans, with the digest it lists; returns the version numbers."""
    status, body = http_json(f"{svc.base_url}/v1/kernel-sets/default/versions")
    assert status == 200, body
    numbers = [v["version"] for v in body["versions"]]
    assert numbers == list(range(1, len(numbers) + 1)) and len(numbers) >= at_least, numbers
    for v in body["versions"]:
        status, detail = http_json(f"{svc.base_url}/v1/kernel-sets/default/versions/{v['version']}")
        assert status == 200, detail
        classes = [c["class"] for c in detail["classes"]]  # a build of other styles plans its own classes
        r = plan(svc, v["version"], request if request["class"] in classes else {**request, "class": classes[0]})
        assert r.status_code == 200, r.text
        assert r.json()["kernel_set"]["digest"] == v["digest"]
    return numbers


def assert_whole_after_restart(home: Path, data_root: Path, request: dict[str, Any]) -> list[int]:
    """Restart over ``home``: nothing half-written left, the store check clean, every version served."""
    svc = start(home, data_root, NO_DEFAULT)
    try:
        assert not list((home / "tmp").iterdir())  # half-written blobs removed at start
        numbers = assert_every_version_served(svc, request)
        status, ready = http_json(f"{svc.base_url}/v1/ready")
        assert status == 200 and ready["detail"] == "", ready
    finally:
        svc.stop()
    checked = store_check(home)
    assert checked.returncode == 0, checked.stdout + checked.stderr
    return numbers


# ------------------------------------------------------------------------------------------ SIGKILL


@pytest.mark.parametrize("stage", ["reading"])
def test_a_build_killed_mid_way_leaves_no_version_and_reads_interrupted(tmp_path: Path, data_root: Path,
                                                                        stage: str) -> None:
    home = tmp_path / "home"
    svc = start(home, data_root, NO_DEFAULT)
    try:
        r = httpx.post(f"{svc.base_url}/v1/kernel-sets/doomed/builds",
                       json={"dataset": "bandai-namco-2/raise-up-right-hand"}, timeout=30)
        assert r.status_code == 202, r.text
        job_url = r.json()["job"]["url"]
        wait_until(lambda: http_json(svc.base_url + job_url)[1]["stage"] == stage, 300, interval=0.02,
                   message=f"the build reaching stage {stage}")
    finally:
        svc.kill()  # SIGKILL to the server and its build worker, mid-build
    assert not (home / "tmp").exists() or all(p.is_file() for p in (home / "tmp").iterdir())

    svc = start(home, data_root, NO_DEFAULT)
    try:
        status, job = http_json(svc.base_url + job_url)
        assert status == 200 and job["state"] == "interrupted", job
        assert job["result"] is None and job["error"]["code"] == "interrupted"
        status, body = http_json(f"{svc.base_url}/v1/kernel-sets/doomed/versions/latest")
        assert status == 404 and body["code"] == "not_found"
        assert http_json(f"{svc.base_url}/v1/kernel-sets")[1] == {"kernel_sets": []}
    finally:
        svc.stop()
    checked = store_check(home)
    assert checked.returncode == 0, checked.stdout + checked.stderr
    assert not list((home / "tmp").iterdir())


def test_sigkill_during_a_build_leaves_every_complete_version_and_no_half_one(home: Path, data_root: Path,
                                                                              request_doc: dict[str, Any]) -> None:
    svc = start(home, data_root, NO_DEFAULT)
    try:
        r = httpx.post(f"{svc.base_url}/v1/kernel-sets/default/builds", json=BUILD, timeout=30)
        assert r.status_code == 202, r.text
        job_url = r.json()["job"]["url"]
        # past reading (0.6 of the progress): the kernels are being learned, or handed over to be stored
        wait_until(lambda: http_json(svc.base_url + job_url)[1]["progress"] >= 0.6, 600, interval=0.01,
                   message="the build learning kernels")
    finally:
        svc.kill()
    numbers = assert_whole_after_restart(home, data_root, request_doc)
    assert numbers in ([1, 2], [1, 2, 3])  # version 3 whole, or not there at all
    svc = start(home, data_root, NO_DEFAULT)
    try:
        job = http_json(svc.base_url + job_url)[1]
        assert job["state"] == ("succeeded" if numbers == [1, 2, 3] else "interrupted"), job
    finally:
        svc.stop()


def _multipart(files: list[tuple[str, bytes]], boundary: str) -> bytes:
    parts = [f"--{boundary}\r\nContent-Disposition: form-data; name=\"files\"; filename=\"{name}\"\r\n"
             f"Content-Type: application/octet-stream\r\n\r\n".encode() + data + b"\r\n" for name, data in files]
    return b"".join(parts) + f"--{boundary}--\r\n".encode()


def _post_raw(port: int, body: bytes, boundary: str, first: int, pause: threading.Event) -> None:
    """POST an upload over a raw socket: ``first`` bytes of the body, wait for ``pause``, then the rest."""
    head = (f"POST /v1/datasets HTTP/1.1\r\nHost: 127.0.0.1\r\nContent-Length: {len(body)}\r\n"
            f"Content-Type: multipart/form-data; boundary={boundary}\r\n\r\n").encode()
    with socket.create_connection(("127.0.0.1", port), timeout=60) as s:
        s.sendall(head + body[:first])
        pause.wait(120)
        try:
            s.sendall(body[first:])
            s.recv(1024)
        except OSError:
            pass  # the server was killed


@pytest.mark.parametrize("moment", ["while the body streams", "while the files are checked and stored"])
def test_sigkill_during_an_upload_leaves_no_dataset_or_a_whole_one(home: Path, data_root: Path,
                                                                   request_doc: dict[str, Any], moment: str) -> None:
    files = [(f.path.name, f.path.read_bytes()) for f in list_bandai(data_root, styles=["normal", "active"])[:80]]
    boundary = "fpca-fault-boundary"
    body = _multipart(files, boundary)
    svc = start(home, data_root, NO_DEFAULT)
    n_blobs = len(list(home.glob("blobs/*/*")))
    release = threading.Event()
    streaming = moment == "while the body streams"
    sender = threading.Thread(target=_post_raw, args=(svc.port, body, boundary, len(body) // 2 if streaming
                                                      else len(body), release), daemon=True)
    try:
        sender.start()
        if streaming:
            time.sleep(1.0)  # half the body is in; the rest is held back
        else:
            release.set()  # the whole body is sent: kill while the service reads and stores the recordings
            wait_until(lambda: any((home / "tmp").iterdir()) or len(list(home.glob("blobs/*/*"))) > n_blobs, 120,
                       interval=0.002, message="the upload being stored")
    finally:
        svc.kill()
        release.set()
        sender.join(30)
    svc = start(home, data_root, NO_DEFAULT)
    try:
        datasets = http_json(f"{svc.base_url}/v1/datasets")[1]["datasets"]
        for d in datasets:  # at most the whole dataset: every file, each blob verified below by the store check
            assert d["n_files"] == len(files)
        if streaming:
            assert datasets == []
    finally:
        svc.stop()
    assert_whole_after_restart(home, data_root, request_doc)


# ------------------------------------------------------------------------------------------ a full disk

FILE_SIZE_LIMIT = 160 * 1024  # below one kernel-set blob (~200 KB): a build's result cannot be written


def _limit_file_size() -> None:
    signal.signal(signal.SIGXFSZ, signal.SIG_IGN)  # a write past the limit fails with EFBIG instead of killing
    resource.setrlimit(resource.RLIMIT_FSIZE, (FILE_SIZE_LIMIT, FILE_SIZE_LIMIT))


def test_a_full_disk_fails_writes_cleanly_and_keeps_serving(home: Path, data_root: Path,
                                                            request_doc: dict[str, Any]) -> None:
    big = max((f.path for f in list_bandai(data_root)), key=lambda p: p.stat().st_size)
    answers: list[int] = []
    svc = start(home, data_root, NO_DEFAULT, preexec=_limit_file_size)
    try:
        r = httpx.post(f"{svc.base_url}/v1/kernel-sets/default/builds", json=BUILD, timeout=30)
        answers.append(r.status_code)
        if r.status_code == 202:
            job_url = r.json()["job"]["url"]
            def ended() -> dict[str, Any] | None:
                j: dict[str, Any] = http_json(svc.base_url + job_url)[1]
                return j if j["state"] not in ("queued", "running") else None

            job = wait_until(ended, 900, interval=0.2, message="the build ending")
            assert job["state"] == "failed" and "no room" in job["error"]["message"], job
        else:
            assert r.status_code == 507 and r.json()["code"] == "storage_full", r.text
        raw = gzip.decompress(big.read_bytes())  # a real recording bigger than the limit
        assert len(raw) > FILE_SIZE_LIMIT
        r = httpx.post(f"{svc.base_url}/v1/datasets", timeout=60,
                       files=[("files", (big.name.removesuffix(".gz"), raw, "text/plain"))])
        assert r.status_code == 507 and r.json()["code"] == "storage_full", r.text
        for _ in range(30):  # plans keep answering, also those that write a recording
            answers.append(plan(svc, 1, request_doc).status_code)
            answers.append(plan(svc, 2, {**request_doc, "record": True}).status_code)
        assert svc.alive()
        assert all(a in (200, 201, 202, 507) for a in answers), answers
        assert answers.count(200) >= 30, answers  # plans without a recording never need the disk
        status, body = http_json(f"{svc.base_url}/v1/kernel-sets/default/versions")
        assert [v["version"] for v in body["versions"]] == [1, 2]  # no version without its blob
    finally:
        svc.stop()
    assert_whole_after_restart(home, data_root, request_doc)
    svc = start(home, data_root, NO_DEFAULT)  # room again: a build succeeds
    try:
        r = httpx.post(f"{svc.base_url}/v1/kernel-sets/default/builds", json=BUILD, timeout=30)
        assert r.status_code == 202, r.text
        job_url = r.json()["job"]["url"]
        job = wait_until(lambda: (j := http_json(svc.base_url + job_url)[1])["state"] == "succeeded" and j, 900,
                         interval=0.2, message="a build after the disk has room again")
        assert job["result"]["version"] == 3
    finally:
        svc.stop()


# ------------------------------------------------------------------------------------------ a flipped byte


def _blob_of(home: Path, version: int) -> Path:
    store = Store(home)
    try:
        row = store.version("default", version)
        assert row is not None
        return store.blob_path(row.blob)
    finally:
        store.close()


def test_a_flipped_byte_makes_that_version_refused_and_the_others_served(home: Path, data_root: Path,
                                                                        request_doc: dict[str, Any]) -> None:
    path = _blob_of(home, 1)
    data = bytearray(path.read_bytes())
    data[len(data) // 2] ^= 0x01
    path.chmod(0o644)
    path.write_bytes(bytes(data))
    svc = start(home, data_root, NO_DEFAULT)
    try:
        status, ready = http_json(f"{svc.base_url}/v1/ready")
        assert status == 200 and "corrupt" in ready["detail"], ready  # reported at start
        r = plan(svc, 1, request_doc)
        assert r.status_code == 500 and r.json()["code"] == "corrupt", r.text
        assert "default@1" in r.json()["message"]
        r = httpx.get(f"{svc.base_url}/v1/kernel-sets/default/versions/1/kernel-set.npz", timeout=30)
        assert r.status_code == 500 and r.json()["code"] == "corrupt"  # never sent
        for _ in range(3):
            assert plan(svc, 2, request_doc).status_code == 200
            assert plan(svc, "latest", request_doc).status_code == 200
    finally:
        svc.stop()
    checked = store_check(home)
    assert checked.returncode == 1 and "corrupt" in checked.stdout
