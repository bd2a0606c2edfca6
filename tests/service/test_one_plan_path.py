"""One plan path and one plan document: the local CLI (``fpca plan`` on the version's own file), HTTP and Zenoh
answer the same request with the same document, bit for bit in every array, for every objective (map, velocity,
mix, warp) and for the PIQP path (joint limits on every frame). Only what names the kernel set differs: a local
plan's ``kernel_set`` has the file's path and no version; ``solve_time_s`` is the clock's."""

from __future__ import annotations

import json
import subprocess
import sys
import urllib.request
from collections.abc import Iterator
from pathlib import Path
from typing import Any

import numpy as np
import pytest
import zenoh

from service.zenoh_config import zenoh_config
from tests.support.paths import PROJECT_ROOT
from tests.support.requests import thesis_task
from tests.support.service_process import ServiceProcess

ARRAYS = ("trajectory", "velocities", "accelerations", "times")
REQUESTS: dict[str, dict[str, Any]] = {
    "map": {},
    "velocity": {"objective": "velocity"},
    "mix": {"objective": "mix", "weights": [1.0, 0.5]},
    "warp": {"objective": "warp"},
    "map with joint limits on every frame": {"joint_limits": [[-3.0, 3.0]] * 4, "limit_stride": 1},
}


@pytest.fixture(scope="module")
def kernel_file(served_kernel_set: ServiceProcess, tmp_path_factory: pytest.TempPathFactory) -> Path:
    """The served version's kernel-set file, downloaded (the local CLI plans on the same bytes)."""
    url = f"{served_kernel_set.base_url}/v1/kernel-sets/default/versions/1/kernel-set.npz"
    with urllib.request.urlopen(url, timeout=30) as response:  # noqa: S310 - loopback
        data = response.read()
    path = tmp_path_factory.mktemp("local") / "default-1.npz"
    path.write_bytes(data)
    return path


@pytest.fixture(scope="module")
def session(served_kernel_set: ServiceProcess) -> Iterator[zenoh.Session]:
    with zenoh.open(zenoh_config(mode="client", connect=[served_kernel_set.zenoh_endpoint])) as s:
        yield s


def http_plan(svc: ServiceProcess, doc: dict[str, Any]) -> dict[str, Any]:
    request = urllib.request.Request(f"{svc.base_url}/v1/kernel-sets/default/versions/1/plan",
                                     data=json.dumps(doc).encode(), headers={"Content-Type": "application/json"})
    with urllib.request.urlopen(request, timeout=60) as response:  # noqa: S310 - loopback
        return json.loads(response.read())  # type: ignore[no-any-return]


def zenoh_plan(session: zenoh.Session, doc: dict[str, Any]) -> dict[str, Any]:
    replies = list(session.get("fpca/v1/plan/default/1", payload=json.dumps(doc).encode(), timeout=60))
    assert replies and replies[0].ok is not None, [r.err.payload.to_bytes() for r in replies if r.err is not None]
    return json.loads(replies[0].ok.payload.to_bytes())  # type: ignore[no-any-return]


def cli_plan(kernel_file: Path, doc: dict[str, Any], tmp_path: Path) -> dict[str, Any]:
    request = tmp_path / "request.json"
    request.write_text(json.dumps(doc))
    done = subprocess.run([sys.executable, "-m", "service.cli", "plan", str(kernel_file), "--request", str(request),
                           "--json"], capture_output=True, text=True, timeout=300, cwd=PROJECT_ROOT)
    assert done.returncode == 0, done.stderr
    return json.loads(done.stdout)  # type: ignore[no-any-return]


@pytest.mark.parametrize("case", list(REQUESTS))
def test_cli_http_and_zenoh_write_the_same_plan_document(case: str, served_kernel_set: ServiceProcess,
                                                         session: zenoh.Session, kernel_file: Path, data_root: Path,
                                                         tmp_path: Path) -> None:
    doc = {**thesis_task(data_root), **REQUESTS[case]}
    over_http = http_plan(served_kernel_set, doc)
    over_zenoh = zenoh_plan(session, doc)
    local = cli_plan(kernel_file, doc, tmp_path)
    assert over_http["objective"] == doc.get("objective", "map") and over_http["max_residual"] < 1e-6
    for other in (over_zenoh, local):
        assert set(other) == set(over_http)
        for key in ARRAYS:  # bit-identical: the same floats, not just close ones
            assert np.array_equal(np.asarray(other[key]), np.asarray(over_http[key])), key
        for key in set(over_http) - set(ARRAYS) - {"solve_time_s", "kernel_set"}:
            assert other[key] == over_http[key], key
    digest = over_http["kernel_set"]["digest"]
    assert over_http["kernel_set"] == over_zenoh["kernel_set"] == {"name": "default", "version": 1, "digest": digest}
    assert local["kernel_set"] == {"name": "default-1", "digest": digest, "path": str(kernel_file)}
    assert all(isinstance(r["frame"], int) for r in over_http["residuals"])  # 37, not 37.000000000001
