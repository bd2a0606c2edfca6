"""Security defaults: loopback binds, the token (required off loopback, on every mutating call, compared in
constant time), upload limits including decompressed size (a gzip bomb, a MAT bomb), datasets that cannot leave
their roots (``..``, absolute names, symlinks), no pickle ever loaded, Zenoh on loopback without scouting."""

from __future__ import annotations

import hmac
import io
import json
import os
import struct
import subprocess
import sys
import zlib
from collections.abc import Iterator
from pathlib import Path
from typing import Any

import numpy as np
import pytest
from fastapi.testclient import TestClient
from pydantic import ValidationError

from fpca.datasets.bandai import list_bandai
from fpca.errors import InputError
from fpca.kernel_set import KernelSet
from service.app import create_app
from service.dataset_files import DatasetError, load_server_side
from service.settings import Settings
from service.zenoh_config import zenoh_config
from tests.support.paths import PROJECT_ROOT

TOKEN = "s3cret-token"
AUTH = {"Authorization": f"Bearer {TOKEN}"}
INFLATED_LIMIT = 4 * 1024 * 1024


@pytest.fixture
def clean_env(monkeypatch: pytest.MonkeyPatch) -> None:
    for key in list(os.environ):
        if key.startswith("FPCA_") and key != "FPCA_DATA":
            monkeypatch.delenv(key)


@pytest.fixture
def client(tmp_path: Path, data_root: Path) -> Iterator[TestClient]:
    settings = Settings(home=tmp_path / "home", data=data_root, token=TOKEN, rerun_live="none", max_upload_files=4,
                        max_upload_bytes=3_000_000, max_upload_file_bytes=2_000_000,
                        max_upload_inflated_bytes=INFLATED_LIMIT)
    with TestClient(create_app(settings, jobs_enabled=False, zenoh_enabled=False, build_default=False)) as c:
        yield c


def upload(client: TestClient, files: list[tuple[str, bytes]], headers: dict[str, str] = AUTH) -> Any:
    return client.post("/v1/datasets", headers=headers,
                       files=[("files", (name, data, "application/octet-stream")) for name, data in files])


# ------------------------------------------------------------------------------------------ binds and token


def test_binds_loopback_by_default_and_refuses_another_address_without_a_token(clean_env: None) -> None:
    settings = Settings()
    assert settings.host == "127.0.0.1" and settings.token is None
    with pytest.raises(ValidationError, match="FPCA_TOKEN"):
        Settings(host="0.0.0.0")
    with pytest.raises(ValidationError, match="FPCA_TOKEN"):
        Settings(host="192.168.1.20", token="")  # an empty token is no token
    assert Settings(host="0.0.0.0", token=TOKEN).host == "0.0.0.0"
    env = {k: v for k, v in os.environ.items() if not k.startswith("FPCA_")}
    done = subprocess.run([sys.executable, "-m", "service.cli", "serve"], cwd=PROJECT_ROOT, capture_output=True,
                          text=True, timeout=120, env={**env, "FPCA_HOST": "0.0.0.0", "FPCA_ZENOH_LISTEN": "none"})
    assert done.returncode != 0 and "FPCA_TOKEN" in done.stderr and "Traceback" not in done.stderr, done.stderr


def test_mutating_calls_need_the_token_compared_in_constant_time(client: TestClient,
                                                                 monkeypatch: pytest.MonkeyPatch) -> None:
    compared: list[tuple[bytes, bytes]] = []
    real = hmac.compare_digest

    def spy(a: bytes, b: bytes) -> bool:  # bytes: a token outside ASCII is compared too (a 403, not a TypeError)
        compared.append((a, b))
        return real(a, b)

    monkeypatch.setattr("service.api.deps.hmac.compare_digest", spy)
    calls: list[tuple[str, str, dict[str, Any]]] = [  # (method, path, the request's keyword arguments)
        ("POST", "/v1/kernel-sets/x/builds", {"json": {"dataset": "west"}}),
        ("POST", "/v1/datasets", {"files": [("files", ("a.csv", b"t\n0\n", "text/csv"))]}),
        ("DELETE", "/v1/jobs/0123456789abcdef", {})]
    for method, path, kwargs in calls:
        r = client.request(method, path, **kwargs)
        assert r.status_code == 401 and r.json()["code"] == "unauthorized", (path, r.text)
        assert r.headers["www-authenticate"] == "Bearer"
        r = client.request(method, path, headers={"Authorization": f"Bearer {TOKEN}x"}, **kwargs)
        assert r.status_code == 403 and r.json()["code"] == "forbidden", (path, r.text)
        r = client.request(method, path, headers={"Authorization": f"Basic {TOKEN}"}, **kwargs)
        assert r.status_code == 401
        r = client.request(method, path, headers=AUTH, **kwargs)
        assert r.status_code not in (401, 403), (path, r.text)  # past the token (then 404, 422, 503 ...)
    assert (f"{TOKEN}x".encode(), TOKEN.encode()) in compared and (TOKEN.encode(), TOKEN.encode()) in compared
    assert client.get("/v1/kernel-sets").status_code == 200  # reads need no token


# ------------------------------------------------------------------------------------------ upload limits


def gzip_bomb(inflated: int) -> bytes:
    """A gzip stream of ``inflated`` zero bytes (about 1 KB per MB)."""
    z = zlib.compressobj(9, zlib.DEFLATED, 31)
    chunk = b"\0" * (1 << 20)
    out = [z.compress(chunk) for _ in range(inflated >> 20)]
    return b"".join(out) + z.flush()


def mat_bomb(inflated: int) -> bytes:
    """A MAT v5 file whose one compressed variable inflates to ``inflated`` bytes (a double matrix of zeros)."""
    n = inflated // 8
    name = b"X_R2G_SUBJECTbyOBJECT"
    padded = name + b"\0" * (-len(name) % 8)
    body = (struct.pack("<II", 6, 8) + struct.pack("<II", 6, 0)  # array flags: double
            + struct.pack("<II", 5, 8) + struct.pack("<ii", n, 1)  # dimensions n x 1
            + struct.pack("<II", 1, len(name)) + padded
            + struct.pack("<II", 9, n * 8))  # the doubles follow
    element = struct.pack("<II", 14, len(body) - 8 + n * 8 + 8) + body
    z = zlib.compressobj(9)
    stream = z.compress(element) + b"".join(z.compress(b"\0" * (1 << 20)) for _ in range((n * 8) >> 20)) + z.flush()
    header = b"MATLAB 5.0 MAT-file, fpca test bomb".ljust(116, b" ") + b"\0" * 8 + struct.pack("<H", 0x0100) + b"IM"
    return header + struct.pack("<II", 15, len(stream)) + stream


def test_uploads_are_bounded_in_size_count_and_decompressed_size(client: TestClient, data_root: Path) -> None:
    real = [(f.path.name, f.path.read_bytes()) for f in list_bandai(data_root, styles=["normal"])[:5]]
    assert upload(client, real[:2]).status_code == 201
    r = upload(client, real)  # 5 files, 4 allowed
    assert r.status_code == 413 and r.json()["code"] == "too_large" and "files" in r.json()["message"]
    r = upload(client, [("big.bvh", b"0" * 2_100_000)])
    assert r.status_code == 413 and "per file" in r.json()["message"]
    r = upload(client, [("a.bvh", b"0" * 1_900_000), ("b.bvh", b"0" * 1_900_000)])
    assert r.status_code == 413 and "per upload" in r.json()["message"]
    bomb = gzip_bomb(1 << 30)  # 1 GiB of zeros in about 1 MB
    assert len(bomb) < 2_000_000
    r = upload(client, [*real[:1], ("bomb.bvh.gz", bomb)])
    assert r.status_code == 413 and r.json()["code"] == "too_large", r.text
    assert "bomb.bvh.gz" in r.json()["message"] and "inflates" in r.json()["message"]
    r = upload(client, [("renamed.bvh", bomb)])  # gzip magic, whatever the name says
    assert r.status_code == 413 and "inflates" in r.json()["message"]
    r = upload(client, [("X_R2G_SUBJECTbyOBJECT.mat", mat_bomb(1 << 30))])
    assert r.status_code == 413 and "inflates" in r.json()["message"], r.text
    datasets = client.get("/v1/datasets").json()["datasets"]
    assert [d["n_files"] for d in datasets] == [2]  # only the good upload was kept


def test_a_small_mat_bomb_is_still_just_a_bad_recording(client: TestClient) -> None:
    r = upload(client, [("X_R2G_SUBJECTbyOBJECT.mat", mat_bomb(1 << 20))])  # within the limit: the reader decides
    assert r.status_code == 422 and r.json()["code"] == "invalid_request", r.text


# ------------------------------------------------------------------------------------------ paths


def test_upload_names_cannot_escape_the_dataset(client: TestClient, data_root: Path) -> None:
    f, g = (x.path for x in list_bandai(data_root, styles=["normal"])[:2])
    r = upload(client, [(f"../../../{f.name}", f.read_bytes()), (f"/etc/{g.name}", g.read_bytes())])
    assert r.status_code == 201, r.text
    assert [x["name"] for x in r.json()["files"]] == [f.name, g.name]
    for bad in ("..", "../..", "/"):
        r = upload(client, [(bad, f.read_bytes())])
        assert r.status_code == 422 and r.json()["field"] == "files", (bad, r.text)


@pytest.mark.parametrize("dataset", ["bandai-namco-2/..", "bandai-namco-2/.", "../etc", "/etc/passwd",
                                     "bandai-namco-2/../../etc", "west/.."])
def test_server_side_datasets_cannot_leave_the_data_root(client: TestClient, dataset: str) -> None:
    r = client.post("/v1/kernel-sets/x/builds", headers=AUTH, json={"dataset": dataset})
    assert r.status_code in (404, 422), r.text
    assert r.json()["field"] == "dataset"


def test_symlinks_out_of_the_data_root_are_refused(tmp_path: Path, data_root: Path) -> None:
    root = tmp_path / "data"
    motion = root / "bandai-namco-2" / "raise-up-right-hand"
    motion.mkdir(parents=True)
    outside = list_bandai(data_root, styles=["normal"])[0].path  # a real recording outside this root
    (motion / outside.name).symlink_to(outside)
    settings = Settings(home=tmp_path / "home", data=root, rerun_live="none")
    with pytest.raises(DatasetError, match="outside the data root") as caught:
        load_server_side("bandai-namco-2/raise-up-right-hand", settings, None, "raise-up-right-hand")
    assert caught.value.status == 422
    (motion / outside.name).unlink()
    motion.rmdir()
    motion.symlink_to(outside.parent)  # the whole motion folder elsewhere
    with pytest.raises(DatasetError, match="outside the data root"):
        load_server_side("bandai-namco-2/raise-up-right-hand", settings, None, "raise-up-right-hand")


# ------------------------------------------------------------------------------------------ no pickle


def test_a_kernel_set_file_with_object_arrays_is_refused(tmp_path: Path) -> None:
    buf = io.BytesIO()
    header = np.frombuffer(json.dumps({"format": "fpca-kernel-set/2"}).encode(), dtype=np.uint8)
    np.savez(buf, header=header, posture_variance_ratio=np.array([{"run": "me"}], dtype=object))
    with pytest.raises(InputError, match="object arrays") as caught:
        KernelSet.from_bytes(buf.getvalue(), source="evil.npz")
    assert "never loaded" in str(caught.value) and "evil.npz" in str(caught.value)


def test_no_module_loads_pickles() -> None:
    found = []
    for folder in ("fpca", "service", "clients"):
        for path in (PROJECT_ROOT / folder).rglob("*.py"):
            text = path.read_text()
            for needle in ("import pickle", "allow_pickle=True", "joblib", "pd.read_pickle", "dill"):
                if needle in text:
                    found.append(f"{path.relative_to(PROJECT_ROOT)}: {needle}")
    assert found == []


# ------------------------------------------------------------------------------------------ zenoh


def test_zenoh_listens_on_loopback_with_scouting_off_by_default(clean_env: None) -> None:
    settings = Settings()
    assert settings.zenoh_mode == "peer" and settings.endpoints("listen") == ["tcp/127.0.0.1:7447"]
    assert settings.endpoints("connect") == []
    configs = [zenoh_config(mode=settings.zenoh_mode, listen=settings.endpoints("listen"),
                            connect=settings.endpoints("connect")),
               zenoh_config(mode="client", connect=["tcp/127.0.0.1:7447"]),
               zenoh_config(mode="router", listen=["tcp/127.0.0.1:7447"])]
    for conf in configs:
        assert json.loads(conf.get_json("scouting/multicast/enabled")) is False
        assert json.loads(conf.get_json("scouting/gossip/enabled")) is False
    listen = json.loads(configs[0].get_json("listen/endpoints"))
    assert listen == ["tcp/127.0.0.1:7447"]
