"""A plan over Zenoh with ``"record": true`` stores a recording, a write: a Zenoh query carries no bearer token, so
with ``FPCA_TOKEN`` set it is a 401 naming ``record`` and nothing is stored (as over HTTP without the header);
without a token it is stored as before. In process: two services over one kernel set, each with its own Zenoh
node on a loopback port, asked by a Zenoh client session."""

from __future__ import annotations

import json
from collections.abc import Iterator
from pathlib import Path
from typing import Any

import pytest
import zenoh

from fpca.datasets.bandai import load_bandai
from fpca.kernel_build import build_kernel_set
from fpca.kernel_set import KernelSet
from service.core.service import Service, build_service
from service.metrics import Metrics
from service.settings import Settings
from service.zenoh.node import ZenohNode
from service.zenoh_config import zenoh_config
from tests.support.service_process import free_port

REQUEST: dict[str, Any] = {"class": "normal", "n_frames": 60, "frame_rate": 30.0, "record": True, "constraints": [
    {"kind": "position", "frame": 0, "values": [0.07, -0.66, -1.19, 0.37], "name": "start"}]}


@pytest.fixture(scope="module")
def kernel_set(data_root: Path) -> KernelSet:
    return build_kernel_set(load_bandai(data_root, styles=["normal", "elderly"]))


def _serve(home: Path, kernel_set: KernelSet, token: str | None) -> Iterator[tuple[Service, str]]:
    endpoint = f"tcp/127.0.0.1:{free_port()}"
    svc = build_service(Settings(home=home, token=token, rerun_live="none", zenoh_listen=endpoint, node_id=home.name),
                        jobs_enabled=False, live_enabled=False)
    svc.kernel_sets.create("default", kernel_set, {"dataset": "test"})
    node = ZenohNode(svc, Metrics())
    try:
        node.open()
        yield svc, endpoint
    finally:
        node.close()
        svc.close()


@pytest.fixture
def with_token(tmp_path: Path, kernel_set: KernelSet) -> Iterator[tuple[Service, str]]:
    yield from _serve(tmp_path / "token", kernel_set, "s3cret")


@pytest.fixture
def without_token(tmp_path: Path, kernel_set: KernelSet) -> Iterator[tuple[Service, str]]:
    yield from _serve(tmp_path / "open", kernel_set, None)


def ask(endpoint: str, request: dict[str, Any]) -> tuple[list[dict[str, Any]], list[dict[str, Any]]]:
    """(good replies, error replies) of one plan query, parsed."""
    with zenoh.open(zenoh_config(mode="client", connect=[endpoint])) as session:
        replies = list(session.get("fpca/v1/plan/default/latest", payload=json.dumps(request).encode(), timeout=60))
    return ([json.loads(r.ok.payload.to_bytes()) for r in replies if r.ok is not None],
            [json.loads(r.err.payload.to_bytes()) for r in replies if r.err is not None])


def recordings(svc: Service) -> int:
    return int(svc.store._db().execute("SELECT COUNT(*) FROM blobs WHERE kind = 'recording'").fetchone()[0])


def test_a_zenoh_plan_with_record_true_is_refused_when_the_service_has_a_token(
        with_token: tuple[Service, str]) -> None:
    svc, endpoint = with_token
    ok, errors = ask(endpoint, REQUEST)
    assert ok == [] and len(errors) == 1, errors
    assert (errors[0]["status"], errors[0]["code"], errors[0]["field"]) == (401, "unauthorized", "record")
    assert recordings(svc) == 0
    ok, errors = ask(endpoint, {**REQUEST, "record": False})  # a plan that writes nothing needs no token
    assert errors == [] and len(ok) == 1 and ok[0].get("recording") is None
    assert recordings(svc) == 0


def test_a_zenoh_plan_with_record_true_is_stored_when_the_service_has_no_token(
        without_token: tuple[Service, str]) -> None:
    svc, endpoint = without_token
    ok, errors = ask(endpoint, REQUEST)
    assert errors == [] and len(ok) == 1, errors
    assert ok[0]["recording"].startswith("/v1/recordings/")
    assert recordings(svc) == 1
