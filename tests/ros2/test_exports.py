"""Exports to MCAP: the HTTP downloads (a stored trial, a plan) and ``fpca bag`` (recording, plan, trial), read back
with rosbags (not the writer's library) and as recordings."""

from __future__ import annotations

import functools
import json
import subprocess
import sys
import urllib.error
import urllib.request
from pathlib import Path
from typing import Any

import numpy as np
from rosbags.highlevel import AnyReader
from rosbags.typesys import Stores, get_typestore

from fpca.datasets.bandai import list_bandai, load_bandai
from fpca.datasets.recordings import read_recording
from fpca.io.mcap_bag import read_mcap_trial
from service.ros2 import bags
from tests.ros2.conftest import Graph
from tests.service.api.test_attacks_http import multipart
from tests.support.ingest_rig import post_json
from tests.support.paths import PROJECT_ROOT
from tests.support.requests import thesis_task
from tests.support.service_process import http_json, wait_until


def _messages(path: Path) -> dict[str, list[object]]:
    found: dict[str, list[object]] = {}
    with AnyReader([path], default_typestore=get_typestore(Stores.ROS2_JAZZY)) as reader:
        for connection, _t, raw in reader.messages():
            found.setdefault(connection.topic, []).append(reader.deserialize(raw, connection.msgtype))
    return found


def _post(url: str, doc: dict[str, object]) -> tuple[int, bytes]:
    request = urllib.request.Request(url, data=json.dumps(doc).encode(), method="POST",
                                     headers={"Content-Type": "application/json"})
    try:
        with urllib.request.urlopen(request, timeout=60) as response:  # noqa: S310 - loopback
            return response.status, response.read()
    except urllib.error.HTTPError as exc:
        return exc.code, exc.read()


def _fpca(*args: str) -> subprocess.CompletedProcess[str]:
    return subprocess.run([sys.executable, "-m", "service.cli", *args], cwd=PROJECT_ROOT, capture_output=True,
                          text=True, timeout=300, check=False)


def test_a_stored_trial_downloads_as_a_bag(graph: Graph, tmp_path: Path, data_root: Path) -> None:
    trial = load_bandai(data_root, styles=["normal"])[0]
    doc = {"trial": "t0", "start": {"dof_names": list(trial.dof_names), "units": list(trial.units),
                                    "frame_rate": trial.frame_rate, "label": "normal"},
           "frames": trial.data.tolist()}
    status, out = post_json(f"{graph.service.base_url}/v1/datasets/exports/trials", doc)
    assert status == 201, out
    with urllib.request.urlopen(f"{graph.service.base_url}/v1/datasets/exports/trials/t0/trial.mcap") as r:
        (tmp_path / "t0.mcap").write_bytes(r.read())
    states = _messages(tmp_path / "t0.mcap")[bags.TRIAL_TOPIC]
    assert np.vstack([s.position for s in states]).tobytes() == trial.data.tobytes()  # type: ignore[attr-defined]
    assert read_mcap_trial(tmp_path / "t0.mcap").frame_rate == trial.frame_rate
    cli = _fpca("bag", "trial", "exports", "t0", "--url", graph.service.base_url, "-o", str(tmp_path / "c.mcap"))
    assert cli.returncode == 0, cli.stderr
    assert (tmp_path / "c.mcap").read_bytes() == (tmp_path / "t0.mcap").read_bytes()
    missing = _fpca("bag", "trial", "exports", "nosuch", "--url", graph.service.base_url, "-o", str(tmp_path / "x"))
    assert missing.returncode != 0 and "404" in missing.stderr


def test_a_plan_downloads_as_a_bag_of_the_http_plan(graph: Graph, tmp_path: Path, data_root: Path) -> None:
    request = thesis_task(data_root)
    base = f"{graph.service.base_url}/v1/kernel-sets/default/versions/latest"
    status, plan = post_json(f"{base}/plan", request)
    assert status == 200
    status, data = _post(f"{base}/plan.mcap?joint_names=a,b,c,d", request)
    assert status == 200, data
    (tmp_path / "p.mcap").write_bytes(data)
    found = _messages(tmp_path / "p.mcap")
    (trajectory,) = found[bags.PLAN_TOPIC]
    positions = np.array([p.positions for p in trajectory.points])  # type: ignore[attr-defined]
    assert positions.tobytes() == np.asarray(plan["trajectory"]).tobytes()
    assert list(trajectory.joint_names) == ["a", "b", "c", "d"]  # type: ignore[attr-defined]
    status, data = _post(f"{base}/plan.mcap?joint_names=a,b", request)
    assert status == 422 and json.loads(data)["field"] == "joint_names"
    (tmp_path / "plan.json").write_text(json.dumps(plan))
    cli = _fpca("bag", "plan", str(tmp_path / "plan.json"), "-o", str(tmp_path / "cli.mcap"))
    assert cli.returncode == 0, cli.stderr
    (cli_trajectory,) = _messages(tmp_path / "cli.mcap")[bags.PLAN_TOPIC]
    assert list(cli_trajectory.joint_names) == plan["dof_names"]  # type: ignore[attr-defined]


def test_fpca_bag_recording_writes_a_bag_fpca_reads_as_the_bvh(tmp_path: Path, data_root: Path) -> None:
    source = list_bandai(data_root)[0].path
    cli = _fpca("bag", "recording", str(source), "-o", str(tmp_path / "r.mcap"))
    assert cli.returncode == 0, cli.stderr
    (bvh,) = read_recording(source, "x")
    got = read_mcap_trial(tmp_path / "r.mcap", label="x")
    assert got.data.tobytes() == bvh.data.tobytes() and got.frame_rate == bvh.frame_rate
    bad = _fpca("bag", "recording", str(tmp_path / "nosuch.bvh"), "-o", str(tmp_path / "y.mcap"))
    assert bad.returncode != 0 and "no such file" in bad.stderr


def _finished(job_url: str) -> dict[str, Any] | None:
    job: dict[str, Any] = http_json(job_url)[1]
    return job if job["state"] not in ("queued", "running") else None


def test_uploaded_bags_build_the_kernels_of_their_bvh_files(graph: Graph, tmp_path: Path, data_root: Path) -> None:
    """Motion-capture bags of real raises uploaded as a dataset (checked as any upload) build a kernel set whose
    digest is that of the same BVH files uploaded."""
    listed = list_bandai(data_root)
    files = [f for style in ("normal", "elderly") for f in [f for f in listed if f.style == style][:6]]
    digests = []
    for kind in ("bag", "bvh"):
        parts = [((f.path.name.split(".bvh")[0] + ".mcap" if kind == "bag" else f.path.name).encode(),
                  bags.recording_bag(f.path) if kind == "bag" else f.path.read_bytes()) for f in files]
        body, content_type = multipart(parts)
        request = urllib.request.Request(f"{graph.service.base_url}/v1/datasets", data=body, method="POST",
                                         headers={"Content-Type": content_type})
        with urllib.request.urlopen(request, timeout=300) as r:  # noqa: S310 - loopback
            dataset = json.loads(r.read())
        status, accepted = post_json(f"{graph.service.base_url}/v1/kernel-sets/from-{kind}/builds",
                                     {"dataset": dataset["id"]})
        assert status == 202, accepted
        job_url = f"{graph.service.base_url}{accepted['job']['url']}"
        job = wait_until(functools.partial(_finished, job_url), 600, interval=0.5,
                         message=f"the build of the {kind} upload")
        assert job["state"] == "succeeded", job
        status, version = http_json(f"{graph.service.base_url}/v1/kernel-sets/from-{kind}/versions/latest")
        assert status == 200 and version["provenance"]["n_trials"] == len(files)
        assert sorted(c["class"] for c in version["classes"]) == ["elderly", "normal"]
        digests.append(version["digest"])
    assert digests[0] == digests[1]
