"""Ingest in process: whole trials over HTTP (JSON, CSV and BVH back), sealing, the token of a stream's start
message, and the documented binary frames encoding."""

from __future__ import annotations

import hashlib
import json
import struct
from collections.abc import Iterator
from pathlib import Path
from typing import Any

import numpy as np
import pytest
from fastapi.testclient import TestClient

from fpca.datasets.bandai import load_bandai
from fpca.io.arm import read_arm_trial
from fpca.io.glove_csv import read_glove_csv
from fpca.kernel_build import build_kernel_set
from service.app import create_app
from service.ingest.trials import ingest_motion_set
from service.schemas import decode_frames, encode_frames
from service.settings import Settings
from service.zenoh.streams import TrialStreams

AUTH = {"Authorization": "Bearer s3cret"}


@pytest.fixture(scope="module")
def client(tmp_path_factory: pytest.TempPathFactory, data_root: Path) -> Iterator[TestClient]:
    settings = Settings(home=tmp_path_factory.mktemp("home"), data=data_root, token="s3cret", rerun_live="none")
    app = create_app(settings, jobs_enabled=False, zenoh_enabled=False, build_default=False)
    with TestClient(app) as c:
        kernel_set = build_kernel_set(load_bandai(data_root, styles=["normal", "elderly"]))
        app.state.service.kernel_sets.create("default", kernel_set, {"dataset": "test"})
        yield c


@pytest.fixture(scope="module")
def raise_trial(data_root: Path) -> Any:
    path = sorted((data_root / "bandai-namco-2" / "raise-up-right-hand").glob("*_elderly_*.bvh.gz"))[0]
    return read_arm_trial(str(path), label="elderly")


def whole_trial(trial: Any, name: str) -> dict[str, Any]:
    return {"trial": name, "start": {"dof_names": list(trial.dof_names), "units": list(trial.units),
                                     "frame_rate": trial.frame_rate, "label": trial.label},
            "frames": trial.data.tolist()}


def test_a_whole_trial_is_stored_classified_and_read_back_exactly(client: TestClient, raise_trial: Any,
                                                                  tmp_path: Path) -> None:
    r = client.post("/v1/datasets/posted/trials", json=whole_trial(raise_trial, "t1"), headers=AUTH)
    assert r.status_code == 201, r.text
    assert r.headers["location"] == "/v1/datasets/posted/trials/t1"
    out = r.json()
    assert out["state"] == "complete" and out["n_frames"] == raise_trial.n_frames
    direct = client.post("/v1/kernel-sets/default/versions/latest/classify", json={"frames": raise_trial.data.tolist()})
    assert out["classification"]["class"] == direct.json()["class"]
    assert out["classification"]["distances"] == pytest.approx(direct.json()["distances"], rel=1e-12)

    doc = client.get("/v1/datasets/posted/trials/t1").json()
    assert np.array_equal(np.array(doc["frames"]), raise_trial.data)
    csv = client.get("/v1/datasets/posted/trials/t1", params={"format": "csv"})
    assert csv.status_code == 200 and csv.headers["content-type"].startswith("text/csv")
    (tmp_path / "t1.csv").write_text(csv.text)
    back = read_glove_csv(tmp_path / "t1.csv")  # an independent reader: time column t, one column per DOF
    assert back.dof_names == raise_trial.dof_names and np.array_equal(back.data, raise_trial.data)
    bvh = client.get("/v1/datasets/posted/trials/t1", params={"format": "bvh"})
    assert bvh.status_code == 422 and bvh.json()["field"] == "format"


def test_bad_whole_trials_get_4xx_naming_the_problem(client: TestClient, raise_trial: Any) -> None:
    doc = whole_trial(raise_trial, "bad")
    assert client.post("/v1/datasets/posted/trials", json=doc).status_code == 401
    ragged = {**doc, "frames": [*doc["frames"][:3], doc["frames"][3][:2]]}
    r = client.post("/v1/datasets/posted/trials", json=ragged, headers=AUTH)
    assert r.status_code == 422 and r.json()["field"] == "frames[3]"
    r = client.post("/v1/datasets/posted/trials", json={**doc, "frames": [[True] * 4] * 5}, headers=AUTH)
    assert r.status_code == 422
    client.post("/v1/datasets/posted/trials", json={**doc, "trial": "once"}, headers=AUTH)
    r = client.post("/v1/datasets/posted/trials", json={**doc, "trial": "once"}, headers=AUTH)
    assert r.status_code == 409 and "used before" in r.json()["message"]
    assert client.get("/v1/datasets/nothing-here").status_code == 404
    assert client.get("/v1/datasets/posted/trials/nothing-here").status_code == 404


def test_sealing_freezes_the_dataset_under_the_digest_of_its_complete_trials(client: TestClient,
                                                                            raise_trial: Any) -> None:
    for name in ("a", "b"):
        assert client.post("/v1/datasets/to-seal/trials", json=whole_trial(raise_trial, name),
                           headers=AUTH).status_code == 201
    sealed = client.post("/v1/datasets/to-seal/seal", headers=AUTH).json()
    start = {"dof_names": list(raise_trial.dof_names), "units": list(raise_trial.units),
             "frame_rate": raise_trial.frame_rate, "label": "elderly"}
    per_trial = hashlib.sha256(json.dumps(start, sort_keys=True).encode() + raise_trial.data.astype("<f8").tobytes())
    expected = hashlib.sha256(json.dumps([["a", per_trial.hexdigest()], ["b", per_trial.hexdigest()]]).encode())
    assert sealed["sealed"] and sealed["digest"] == expected.hexdigest()
    assert sealed["id"] == f"ds-{expected.hexdigest()[:16]}"
    assert client.get(f"/v1/datasets/{sealed['id']}").json()["name"] == "to-seal"
    r = client.post("/v1/datasets/to-seal/trials", json=whole_trial(raise_trial, "c"), headers=AUTH)
    assert r.status_code == 409 and "sealed" in r.json()["message"]

    # what a build of the sealed id reads: the complete trials, as the analysis reads them
    source = client.app.state.service.ingest.build_source(sealed["id"])  # type: ignore[attr-defined]
    assert source is not None and source["digest"] == sealed["digest"]
    motion_set = ingest_motion_set(source, None)
    assert len(motion_set) == 2 and motion_set.classes == ("elderly",)
    assert np.array_equal(motion_set[0].data, raise_trial.data)


def test_a_twin_of_a_sealed_dataset_is_refused_with_a_conflict(client: TestClient, raise_trial: Any) -> None:
    """The same complete trials give the same id: the second seal names the first (it was a 500 IntegrityError),
    and two empty datasets are twins too."""
    for dataset in ("twin-a", "twin-b"):
        assert client.post(f"/v1/datasets/{dataset}/trials", json=whole_trial(raise_trial, "only"),
                           headers=AUTH).status_code == 201
    first = client.post("/v1/datasets/twin-a/seal", headers=AUTH)
    assert first.status_code == 200
    second = client.post("/v1/datasets/twin-b/seal", headers=AUTH)
    assert second.status_code == 409, second.text
    body = second.json()
    assert body["code"] == "conflict" and body["field"] == "dataset"
    assert "'twin-a'" in body["message"] and first.json()["id"] in body["message"]
    assert client.get("/v1/datasets/twin-b").json()["sealed"] is False  # nothing half-written
    assert client.post("/v1/datasets/twin-a/seal", headers=AUTH).status_code == 200  # sealing again: a no-op


def test_a_stream_start_must_carry_the_token(client: TestClient) -> None:
    recorder = client.app.state.service.ingest  # type: ignore[attr-defined]
    events: list[tuple[str, dict[str, Any]]] = []
    remove = recorder.add_sink(lambda key, payload: events.append((key, json.loads(payload))))
    streams = TrialStreams(recorder, timeout_s=10, max_message_bytes=10_000)
    start = {"dof_names": ["a", "b"], "units": ["rad", "rad"], "frame_rate": 50.0}
    try:
        streams.message("tok", "none", json.dumps({"start": start}).encode(), False, 0.0)
        streams.message("tok", "wrong", json.dumps({"start": {**start, "token": "guess"}}).encode(), False, 0.0)
        streams.message("tok", "right", json.dumps({"start": {**start, "token": "s3cret"}}).encode(), False, 0.0)
    finally:
        remove()
    codes = {key: body["code"] for key, body in events}
    assert codes == {"fpca/v1/events/errors/tok/none": "unauthorized", "fpca/v1/events/errors/tok/wrong": "forbidden"}
    assert list(streams.open) == [("tok", "right")]
    assert "token" not in recorder.storage.trial("tok", "right").start
    streams.close("test over")


STREAM_START = {"dof_names": ["a", "b"], "units": ["rad", "rad"], "frame_rate": 50.0, "token": "s3cret"}


def streamed(client: TestClient, dataset: str, trial: str, messages: list[dict[str, Any]],
             close: str | None = None) -> tuple[list[dict[str, Any]], Any]:
    """The error events of a start then ``messages`` on one trial key (handled by a TrialStreams as the Zenoh
    node's worker does), and the trial's stored row afterwards (after ``close(close)`` when given)."""
    recorder = client.app.state.service.ingest  # type: ignore[attr-defined]
    events: list[tuple[str, dict[str, Any]]] = []
    remove = recorder.add_sink(lambda key, payload: events.append((key, json.loads(payload))))
    streams = TrialStreams(recorder, timeout_s=10, max_message_bytes=10_000)
    try:
        for doc in [{"start": STREAM_START}, *messages]:
            streams.message(dataset, trial, json.dumps(doc).encode(), False, 0.0)
        if close is not None:
            streams.close(close)
            assert streams.open == {}
    finally:
        remove()
    errors = [body for key, body in events if key == f"fpca/v1/events/errors/{dataset}/{trial}"]
    return errors, recorder.storage.trial(dataset, trial)


@pytest.mark.parametrize(("trial", "message", "field", "says"), [
    # a frames message missing a field is named as such, not as an unknown message
    ("no-seq", {"values": [0.1, 0.2]}, "values", "a frames message has exactly seq and values, got ['values']"),
    ("no-values", {"seq": 0}, "values", "a frames message has exactly seq and values, got ['seq']"),
    ("seq-negative", {"seq": -1, "values": [0.1, 0.2]}, "seq", "seq must be a whole number from 0 to 2^63 - 1, "
                                                               "got -1"),
    ("seq-2-63", {"seq": 2**63, "values": [0.1, 0.2]}, "seq", "seq must be a whole number from 0 to 2^63 - 1, "
                                                              "got a whole number beyond 2^63 - 1"),
    ("row-not-a-list", {"seq": 0, "values": [[], 5]}, "values[1]", "frame seq 1: None values where frame seq 0 "
                                                                   "has 0"),
])
def test_a_bad_frames_message_is_reported_naming_its_field_and_stops_the_trial(
        client: TestClient, trial: str, message: dict[str, Any], field: str, says: str) -> None:
    errors, row = streamed(client, "bad-frames", trial, [message])
    assert [(e["code"], e["field"], e["message"]) for e in errors] == [("invalid_request", field, says)]
    assert (row.state, row.reason, row.n_frames) == ("incomplete", says, 0)


def test_a_stopping_node_ends_its_open_trials_incomplete_with_the_frames_that_arrived(client: TestClient) -> None:
    errors, row = streamed(client, "stopping", "open", [{"seq": 0, "values": [[0.1, 0.2], [0.3, 0.4]]}],
                           close="the node stops")
    assert errors == []
    assert (row.state, row.reason, row.n_frames) == ("incomplete", "the node stops", 2)


def test_binary_frames_have_the_documented_layout() -> None:
    frames = np.array([[0.1, -2.5, np.pi], [1e-300, 3.0, -0.0]])
    by_hand = b"FPF1" + struct.pack("<IIIQ", 2, 3, 0, 41) + struct.pack("<6d", *frames.reshape(-1))
    assert encode_frames(41, frames) == by_hand
    seq, back = decode_frames(by_hand)
    assert seq == 41 and back.tobytes() == frames.tobytes()
    for bad, why in ((by_hand[:-1], "expected"), (b"XXXX" + by_hand[4:], "magic"), (by_hand[:10], "header")):
        with pytest.raises(ValueError, match=why):
            decode_frames(bad)
