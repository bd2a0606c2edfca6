"""Live ingest end to end against a real ``fpca serve``: 10 real Bandai raises of three styles replayed over
Zenoh by ``fpca replay`` (another process) at 4x their frame rate (30 fps -> 120 fps, to keep the test short;
the publisher paces every frame), stored bit-identical and in order, classified as each ends, built into a
kernel set, and watched by a viewer-side process that saves the service's live Rerun stream.
"""

from __future__ import annotations

import json
import queue
import subprocess
import sys
import urllib.request
from pathlib import Path
from types import SimpleNamespace
from typing import Any, cast

import numpy as np
import pytest
import zenoh

from fpca.io.arm import read_arm_trial
from fpca.io.bvh import parse_bvh, read_bvh
from service.zenoh_config import zenoh_config
from tests.support.ingest_rig import post_json
from tests.support.live_viewer import SavingViewer
from tests.support.paths import PROJECT_ROOT
from tests.support.service_process import (
    ServiceProcess,
    http_json,
    wait_until,
)

STYLES = (("normal", 4), ("elderly", 3), ("active", 3))
DATASET = "lab-e2e"


@pytest.fixture(scope="module")
def served(served_kernel_set: ServiceProcess) -> ServiceProcess:
    """A live service over a store with default@1 (the shared fixture of tests/conftest.py)."""
    return served_kernel_set


@pytest.fixture(scope="module")
def raises(data_root: Path) -> list[Path]:
    folder = data_root / "bandai-namco-2" / "raise-up-right-hand"
    files = [f for style, n in STYLES for f in sorted(folder.glob(f"*_{style}_*.bvh.gz"))[:n]]
    assert len(files) == 10
    return files


def trial_name(path: Path) -> str:
    return path.name.removesuffix(".bvh.gz")


def test_replayed_trials_are_stored_bit_identical_classified_built_and_seen_live(
        served: ServiceProcess, raises: list[Path], tmp_path: Path) -> None:
    events: queue.Queue[dict[str, Any]] = queue.Queue()
    session = zenoh.open(zenoh_config(mode="client", connect=[served.zenoh_endpoint]))
    viewer = SavingViewer(served.live_url, tmp_path / "live.rrd").start()
    try:
        session.declare_subscriber(f"fpca/v1/events/trials/{DATASET}/*",
                                   lambda s: events.put(json.loads(s.payload.to_bytes())))
        watcher = subprocess.Popen(
            [sys.executable, "-m", "clients.examples.watch_classifications", "--connect", served.zenoh_endpoint,
             "--dataset", DATASET, "--count", str(len(raises))], cwd=PROJECT_ROOT, stdout=subprocess.PIPE, text=True)
        assert watcher.stdout is not None and watcher.stdout.readline().startswith("watching")  # subscribed
        replay = subprocess.run(
            [sys.executable, "-m", "service.cli", "replay", *map(str, raises), "--dataset", DATASET, "--rate", "4",
             "--connect", served.zenoh_endpoint, "--wait", "60"],
            cwd=PROJECT_ROOT, capture_output=True, text=True, timeout=300)
        assert replay.returncode == 0, replay.stdout + replay.stderr + served.log()[-3000:]
        got: dict[str, dict[str, Any]] = {}  # trial name -> its last event
        while len(got) < len(raises):
            event = events.get(timeout=60)
            got[event["trial"]] = event
        printed, _ = watcher.communicate(timeout=60)
    finally:
        viewer.stop()
        session.close()
        watcher.kill()

    # every trial complete, every frame as the file has it, in order (JSON and BVH downloads)
    for path in raises:
        motion = read_bvh(path)
        event = got[trial_name(path)]
        assert event["state"] == "complete" and event["n_frames"] == motion.n_frames
        status, doc = http_json(f"{served.base_url}/v1/datasets/{DATASET}/trials/{trial_name(path)}")
        assert status == 200 and doc["state"] == "complete"
        assert np.array_equal(np.array(doc["frames"]), motion.frames)
        assert doc["label"] == path.name.split("_")[-2]
        with urllib.request.urlopen(f"{served.base_url}/v1/datasets/{DATASET}/trials/{trial_name(path)}"
                                    "?format=bvh", timeout=30) as response:  # noqa: S310 - loopback
            assert np.array_equal(parse_bvh(response.read().decode()).frames, motion.frames)

        # the classification is what the classify route says of the file's own arm DOF (read independently)
        status, direct = post_json(f"{served.base_url}/v1/kernel-sets/default/versions/1/classify",
                                   {"frames": read_arm_trial(str(path)).data.tolist()})
        assert status == 200, direct
        c = event["classification"]
        assert c["class"] == direct["class"] and c["outlier"] == direct["outlier"]
        assert c["distances"] == pytest.approx(direct["distances"], rel=1e-9)
        assert c["kernel_set"]["name"] == "default" and c["kernel_set"]["version"] == 1

    # the example subscriber printed each trial's class (the one the event carries)
    lines = printed.splitlines()
    assert len(lines) == len(raises), printed
    for path in raises:
        line = next(x for x in lines if x.startswith(f"{DATASET}/{trial_name(path)}: complete"))
        assert f"class {got[trial_name(path)]['classification']['class']}" in line

    status, dataset = http_json(f"{served.base_url}/v1/datasets/{DATASET}")
    assert status == 200 and dataset["kind"] == "ingest"
    assert (dataset["n_trials"], dataset["n_complete"]) == (10, 10)
    assert dataset["n_frames"] == sum(read_bvh(p).n_frames for p in raises)

    # the dataset builds into a kernel set like any other
    status, accepted = post_json(f"{served.base_url}/v1/kernel-sets/live-raises/builds", {"dataset": DATASET})
    assert status == 202, accepted
    job_url = f"{served.base_url}{accepted['job']['url']}"
    job = wait_until(lambda: (lambda j: j if j["state"] not in ("queued", "running") else None)(http_json(job_url)[1]),
                     300, interval=0.5, message="the build of the ingest dataset", process=served.process)
    assert job["state"] == "succeeded", job
    status, version = http_json(f"{served.base_url}/v1/kernel-sets/live-raises/versions/latest")
    assert status == 200
    assert version["provenance"]["n_trials"] == 10 and version["provenance"]["dataset"] == DATASET
    assert sorted(c["class"] for c in version["classes"]) == ["active", "elderly", "normal"]

    # the viewer-side process received every frame on the trial's entity
    store = viewer.store()
    for path in raises:
        entity = f"/ingest/{DATASET}/{trial_name(path)}/values"
        df = store.reader(index="frame", contents=entity).to_pandas()
        values = np.stack(df[f"{entity}:Scalars:scalars"].dropna().to_numpy())
        assert np.array_equal(df["frame"].to_numpy()[-len(values):], np.arange(len(values)))
        assert np.array_equal(values, read_bvh(path).frames)
    assert f"/ingest/{DATASET}/{trial_name(raises[0])}/skeleton" in store.schema().entity_paths()


def test_a_replayed_message_goes_when_its_last_frame_is_due(monkeypatch: pytest.MonkeyPatch) -> None:
    """Pacing on a fake clock (no Zenoh, no waiting): at 10 Hz x rate 2 with 3 frames a message, the messages of
    frames 0-2, 3-5, 6 go at 0.10, 0.25 and 0.30 s (frame k is due at k / 20 s), each sent as it is due."""
    from clients import replay

    clock = [1000.0]
    sent: list[tuple[float, bytes]] = []
    waits: list[float] = []

    def sleep(seconds: float) -> None:
        waits.append(seconds)
        clock[0] += seconds

    publisher = SimpleNamespace(put=lambda payload, encoding: sent.append((clock[0] - 1000.0, payload)),
                                undeclare=lambda: None)
    session = SimpleNamespace(liveliness=lambda: SimpleNamespace(declare_token=lambda key: publisher),
                              declare_publisher=lambda key, **options: publisher)
    monkeypatch.setattr(replay, "monotonic", lambda: clock[0])  # this module's clock only
    monkeypatch.setattr(replay, "sleep", sleep)
    replayer = object.__new__(replay.Replayer)
    replayer.session = cast(Any, session)
    trial = replay.ReplayTrial("t", np.arange(14.0).reshape(7, 2), ("a", "b"), ("rad", "rad"), 10.0)
    done = replayer.replay(trial, "paced", rate=2.0, frames_per_message=3)
    frames_at = [(round(t, 9), json.loads(p)) for t, p in sent]
    assert [t for t, doc in frames_at if "seq" in doc] == [0.1, 0.25, 0.3]
    assert [doc["seq"] for _, doc in frames_at if "seq" in doc] == [0, 3, 6]
    assert done.n_frames == 7 and "end" in frames_at[-1][1] and len(waits) == 3
