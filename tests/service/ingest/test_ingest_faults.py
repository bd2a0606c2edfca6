"""Live ingest when streams go wrong, against a real ``fpca serve``: a publisher killed mid-trial, a silent
publisher, a service restarted mid-trial, duplicated and out-of-order ``seq``, and bad streams (frames before
start, wrong number of values, NaN, a reused trial key, an oversized message) reported on
``fpca/v1/events/errors/{dataset}/{trial}`` while a good stream beside them goes on.
"""

from __future__ import annotations

import signal
import subprocess
import sys
from collections.abc import Iterator
from pathlib import Path
from typing import Any, cast

import numpy as np
import pytest

from fpca.io.bvh import read_bvh
from service.schemas import encode_frames
from tests.support.ingest_rig import Rig, post_json
from tests.support.paths import PROJECT_ROOT
from tests.support.service_process import (
    ServiceProcess,
    http_json,
    start,
    start_with_kernel_set,
    wait_until,
)

MAX_MESSAGE = 100_000  # FPCA_MAX_BODY_BYTES of the service under test
GLOVE = {"dof_names": [f"s{i}" for i in range(3)], "units": ["rad"] * 3, "frame_rate": 100.0}


@pytest.fixture(scope="module")
def served(tmp_path_factory: pytest.TempPathFactory, data_root: Path) -> Iterator[ServiceProcess]:
    svc = start_with_kernel_set(tmp_path_factory.mktemp("fpca-home"), data_root,
                                {"FPCA_INGEST_TIMEOUT_S": "3", "FPCA_MAX_BODY_BYTES": str(MAX_MESSAGE)})
    try:
        yield svc
    finally:
        svc.stop()


@pytest.fixture(scope="module")
def raise_file(data_root: Path) -> Path:
    return sorted((data_root / "bandai-namco-2" / "raise-up-right-hand").glob("*_normal_*.bvh.gz"))[-1]


def trial_doc(svc: ServiceProcess, dataset: str, trial: str) -> dict[str, Any]:
    status, doc = http_json(f"{svc.base_url}/v1/datasets/{dataset}/trials/{trial}")
    assert status == 200, doc
    return cast("dict[str, Any]", doc)  # http_json's body: parsed JSON


def start_replay(svc: ServiceProcess, path: Path, dataset: str) -> subprocess.Popen[bytes]:
    return subprocess.Popen([sys.executable, "-m", "service.cli", "replay", str(path), "--dataset", dataset,
                             "--rate", "1", "--connect", svc.zenoh_endpoint], cwd=PROJECT_ROOT,
                            stdout=subprocess.DEVNULL, stderr=subprocess.DEVNULL, start_new_session=True)


def receiving_with_frames(svc: ServiceProcess, dataset: str, trial: str, at_least: int,
                          process: subprocess.Popen[bytes]) -> None:
    def enough() -> bool:
        status, doc = http_json(f"{svc.base_url}/v1/datasets/{dataset}/trials/{trial}")
        return status == 200 and doc["state"] == "receiving" and doc["n_frames"] >= at_least

    wait_until(enough, 60, message=f"{trial} streaming with {at_least} frames stored", process=process)


def assert_prefix_kept(doc: dict[str, Any], motion_frames: np.ndarray) -> None:
    n = doc["n_frames"]
    assert 10 <= n < len(motion_frames)
    assert np.array_equal(np.array(doc["frames"]), motion_frames[:n])


def test_publisher_killed_mid_trial_leaves_it_incomplete_with_what_arrived(
        served: ServiceProcess, raise_file: Path) -> None:
    dataset, trial = "killed", raise_file.name.removesuffix(".bvh.gz")
    publisher = start_replay(served, raise_file, dataset)
    try:
        receiving_with_frames(served, dataset, trial, 10, publisher)
        publisher.send_signal(signal.SIGKILL)
        publisher.wait(10)
        doc = wait_until(lambda: (lambda d: d if d["state"] != "receiving" else None)(
            trial_doc(served, dataset, trial)), 30, message="the killed publisher's trial ending")
    finally:
        publisher.kill()
    assert doc["state"] == "incomplete" and "liveliness" in doc["reason"]
    assert_prefix_kept(doc, read_bvh(raise_file).frames)
    status, dataset_doc = http_json(f"{served.base_url}/v1/datasets/{dataset}")
    assert (dataset_doc["n_trials"], dataset_doc["n_complete"]) == (1, 0)
    status, body = post_json(f"{served.base_url}/v1/kernel-sets/from-killed/builds", {"dataset": dataset})
    assert status == 422 and "no complete trials" in body["message"]  # not merged into a build


def test_silent_publisher_times_out_as_incomplete(served: ServiceProcess, rig: Rig) -> None:
    token = rig.session.liveliness().declare_token(f"fpca/v1/ingest/{rig.dataset}/quiet")  # alive, but silent
    rig.send("quiet", {"start": GLOVE})
    rig.send("quiet", {"seq": 0, "values": [[0.1, 0.2, 0.3], [0.4, 0.5, 0.6]]})
    event = rig.next("trials", "quiet")
    token.undeclare()
    assert event["state"] == "incomplete" and event["n_frames"] == 2 and "no message for 3 s" in event["reason"]
    assert rig.next("errors", "quiet", timeout=1)["code"] == "timeout"


def test_duplicated_seq_is_dropped_and_reported_out_of_order_stops_the_trial(served: ServiceProcess,
                                                                           rig: Rig) -> None:
    rig.send("dup", {"start": GLOVE})
    rig.send("dup", {"seq": 0, "values": [1.0, 2.0, 3.0]})
    rig.send("dup", {"seq": 1, "values": [4.0, 5.0, 6.0]})
    rig.send("dup", {"seq": 1, "values": [4.0, 5.0, 6.0]})
    rig.send("dup", encode_frames(2, np.array([[7.0, 8.0, 9.0], [10.0, 11.0, 12.0]])), binary=True)
    rig.send("dup", {"end": True})
    error = rig.next("errors", "dup")
    assert error["code"] == "duplicate_seq" and error["field"] == "seq" and "seq 1" in error["message"]
    ended = rig.next("trials", "dup")
    assert ended["state"] == "complete" and ended["n_frames"] == 4
    assert trial_doc(served, rig.dataset, "dup")["frames"] == [[1, 2, 3], [4, 5, 6], [7, 8, 9], [10, 11, 12]]

    rig.send("gap", {"start": GLOVE})
    rig.send("gap", {"seq": 0, "values": [1.0, 2.0, 3.0]})
    rig.send("gap", {"seq": 2, "values": [7.0, 8.0, 9.0]})
    rig.send("gap", {"seq": 1, "values": [4.0, 5.0, 6.0]})
    error = rig.next("errors", "gap")
    assert error["code"] == "out_of_order" and "seq 2, expected 1" in error["message"]
    ended = rig.next("trials", "gap")
    assert ended["state"] == "incomplete" and ended["n_frames"] == 1 and "expected 1" in ended["reason"]


def test_bad_streams_are_reported_and_a_good_stream_beside_them_goes_on(served: ServiceProcess,
                                                                       rig: Rig) -> None:
    rig.send("good", {"start": GLOVE})
    rig.send("good", {"seq": 0, "values": [0.0, 0.0, 0.0]})

    rig.send("early", {"seq": 0, "values": [1.0, 2.0, 3.0]})
    assert rig.next("errors", "early")["code"] == "no_start"

    rig.send("wide", {"start": GLOVE})
    rig.send("wide", {"seq": 0, "values": [1.0, 2.0, 3.0, 4.0]})
    error = rig.next("errors", "wide")
    assert error["code"] == "invalid_request" and "4 values for 3 dof_names" in error["message"]
    assert rig.next("trials", "wide")["state"] == "incomplete"

    rig.send("nan", {"start": GLOVE})
    rig.send("nan", b'{"seq": 0, "values": [1.0, NaN, 3.0]}')
    error = rig.next("errors", "nan")
    assert error["code"] == "invalid_request" and "non-finite value nan" in error["message"]
    rig.send("nan-binary", {"start": GLOVE})
    rig.send("nan-binary", encode_frames(0, np.array([[1.0, 2.0, np.inf]])), binary=True)
    assert "non-finite value inf" in rig.next("errors", "nan-binary")["message"]

    rig.send("big", {"start": GLOVE})
    rig.send("big", encode_frames(0, np.zeros((MAX_MESSAGE // 24 + 1, 3))), binary=True)
    error = rig.next("errors", "big")
    assert error["code"] == "too_large" and f"at most {MAX_MESSAGE}" in error["message"]
    assert rig.next("trials", "big")["state"] == "incomplete"

    rig.send("good", {"seq": 1, "values": [1.0, 1.0, 1.0]})
    rig.send("good", {"end": True})
    assert rig.next("trials", "good")["state"] == "complete"
    rig.send("good", {"start": GLOVE})  # the key again
    error = rig.next("errors", "good")
    assert error["code"] == "conflict" and "used before" in error["message"]

    rig.send("bad-start", {"start": {**GLOVE, "units": ["rad"]}})
    assert "1 units for 3 dof_names" in rig.next("errors", "bad-start")["message"]

    assert trial_doc(served, rig.dataset, "good")["frames"] == [[0, 0, 0], [1, 1, 1]]
    status, doc = http_json(f"{served.base_url}/v1/datasets/{rig.dataset}")
    states = {t["trial"]: t["state"] for t in doc["trials"]}
    assert states == {"good": "complete", "wide": "incomplete", "nan": "incomplete", "nan-binary": "incomplete",
                      "big": "incomplete"}


def test_service_restarted_mid_trial_keeps_the_trial_incomplete(tmp_path: Path, data_root: Path,
                                                                raise_file: Path) -> None:
    dataset, trial = "restarted", raise_file.name.removesuffix(".bvh.gz")
    svc = start(tmp_path / "home", data_root, {"FPCA_BUILD_DEFAULT": "false"})
    publisher = start_replay(svc, raise_file, dataset)
    try:
        receiving_with_frames(svc, dataset, trial, 10, publisher)
        svc.kill()  # SIGKILL: no graceful shutdown
    finally:
        publisher.kill()
        publisher.wait(10)
    again = start(tmp_path / "home", data_root, {"FPCA_BUILD_DEFAULT": "false"})
    try:
        doc = trial_doc(again, dataset, trial)
    finally:
        again.stop()
    assert doc["state"] == "incomplete" and "service stopped" in doc["reason"]
    assert_prefix_kept(doc, read_bvh(raise_file).frames)
