"""Sampled plans on every path: the same request and seed give the same samples, bit for bit, through the Python
API, the local CLI (a request file's ``samples`` or ``--samples/--seed``), HTTP, Zenoh and both Python clients;
each sample meets the task's constraints exactly; a request without ``samples`` gets no sample keys; bad
``samples`` are 422s naming the field."""

from __future__ import annotations

import json
import subprocess
import sys
import urllib.error
import urllib.request
from pathlib import Path
from typing import Any

import numpy as np
import pytest
import zenoh

from clients import FpcaClient, FpcaZenohClient
from fpca.kernel_set import KernelSet
from fpca.planning import ClassPlanner
from fpca.planning.sampling import sample_plan
from service.core.wire import wire_plan_request
from service.schemas import PlanRequestIn
from tests.service.test_one_plan_path import http_plan, kernel_file, session, zenoh_plan  # noqa: F401
from tests.support.paths import PROJECT_ROOT
from tests.support.requests import thesis_task
from tests.support.service_process import ServiceProcess

SAMPLES = {"n": 6, "seed": 3}


def cli_plan(kernel_file: Path, doc: dict[str, Any], tmp_path: Path, *flags: str) -> dict[str, Any]:  # noqa: F811
    """``fpca plan FILE --request doc.json --json [flags]`` (the local CLI on the served version's own file)."""
    request = tmp_path / "request.json"
    request.write_text(json.dumps(doc))
    done = subprocess.run([sys.executable, "-m", "service.cli", "plan", str(kernel_file), "--request", str(request),
                           "--json", *flags], capture_output=True, text=True, timeout=300, cwd=PROJECT_ROOT)
    assert done.returncode == 0, done.stderr
    return json.loads(done.stdout)  # type: ignore[no-any-return]


def same(a: Any, b: Any) -> bool:
    return bool(np.array_equal(np.asarray(a), np.asarray(b)))


def assert_meets_task(doc: dict[str, Any], plan: dict[str, Any]) -> None:
    """Every sample passes through the task's poses (and the plan's document reports how exactly)."""
    X = np.asarray(plan["samples"])
    assert X.shape == (SAMPLES["n"], doc["n_frames"], 4)
    for c in doc["constraints"]:
        if c["kind"] == "position":
            assert np.max(np.abs(X[:, c["frame"]] - np.asarray(c["values"]))) <= 1e-9, c["name"]
    assert 0 <= plan["sample_max_residual"] <= 1e-9
    assert len({x.tobytes() for x in X}) == SAMPLES["n"]


def test_the_same_seed_gives_the_same_samples_on_every_path(served_kernel_set: ServiceProcess,
                                                            session: zenoh.Session, kernel_file: Path,  # noqa: F811
                                                            data_root: Path, tmp_path: Path) -> None:
    task = thesis_task(data_root)
    doc = {**task, "samples": SAMPLES}
    over_http = http_plan(served_kernel_set, doc)
    assert_meets_task(doc, over_http)
    plain = http_plan(served_kernel_set, task)
    assert same(plain["trajectory"], over_http["trajectory"])  # the plan itself is unchanged by its samples
    assert "samples" not in plain and "sample_max_residual" not in plain
    assert set(over_http) == set(plain) | {"samples", "sample_max_residual"}

    answers = {"zenoh": zenoh_plan(session, doc), "cli, request file": cli_plan(kernel_file, doc, tmp_path),
               "cli, --samples --seed": cli_plan(kernel_file, task, tmp_path, "--samples", "6", "--seed", "3")}
    ref = "default@1"
    with FpcaClient(served_kernel_set.base_url, timeout=60) as api:
        answers["http client"] = api.plan(ref, task, samples=6, seed=3).model_dump(by_alias=True)
        answers["http client, model"] = api.plan(ref, PlanRequestIn.model_validate(task), samples=6,
                                                 seed=3).model_dump(by_alias=True)
    with FpcaZenohClient(served_kernel_set.zenoh_endpoint, timeout=60) as robot:
        answers["zenoh client"] = robot.plan(ref, task, samples=6, seed=3).model_dump(by_alias=True)
    ks = KernelSet.load(kernel_file)
    planner = ClassPlanner.of(ks, "normal")
    request = wire_plan_request(PlanRequestIn.model_validate(task), ks)
    api_samples = sample_plan(planner, request, planner.plan(request), 6, 3)
    answers["python api"] = {"samples": api_samples.trajectories, "sample_max_residual": api_samples.max_residual,
                             "trajectory": planner.plan(request).trajectory}
    for path, answer in answers.items():
        assert same(answer["samples"], over_http["samples"]), path
        assert answer["sample_max_residual"] == over_http["sample_max_residual"], path
        assert same(answer["trajectory"], over_http["trajectory"]), path

    other = http_plan(served_kernel_set, {**task, "samples": {"n": 6, "seed": 4}})
    assert not np.allclose(other["samples"], over_http["samples"])


def test_samples_meet_joint_limits_on_every_frame(served_kernel_set: ServiceProcess, data_root: Path) -> None:
    task = thesis_task(data_root)
    X = np.asarray(task["constraints"][0]["values"])
    limits = [[float(x) - 0.6, float(x) + 0.6] for x in X]  # around the start pose: the raise must bend to stay in
    for c in task["constraints"]:
        if c["kind"] == "position":
            limits = [[min(lo, v), max(hi, v)] for (lo, hi), v in zip(limits, c["values"], strict=True)]
    doc = {**task, "joint_limits": limits, "limit_stride": 1, "samples": SAMPLES}
    plan = http_plan(served_kernel_set, doc)
    assert_meets_task(doc, plan)
    S = np.asarray(plan["samples"])
    lo, hi = np.asarray(limits).T
    assert np.all(lo - 1e-9 <= S) and np.all(hi + 1e-9 >= S)


@pytest.mark.parametrize(("samples", "field"), [({"n": 0}, "samples.n"), ({"n": 101}, "samples.n"),
                                                ({"n": True}, "samples.n"), ({"n": 2, "seed": -1}, "samples.seed"),
                                                ({"n": 2, "seed": "1"}, "samples.seed"), ({"seed": 1}, "samples.n"),
                                                ({"n": 2, "every": 1}, "samples.every")])
def test_bad_samples_are_422_naming_the_field(served_kernel_set: ServiceProcess, data_root: Path,
                                              samples: dict[str, Any], field: str) -> None:
    body = json.dumps({**thesis_task(data_root), "samples": samples}).encode()
    request = urllib.request.Request(f"{served_kernel_set.base_url}/v1/kernel-sets/default/versions/1/plan",
                                     data=body, headers={"Content-Type": "application/json"})
    with pytest.raises(urllib.error.HTTPError) as caught:
        urllib.request.urlopen(request, timeout=60)  # noqa: S310 - loopback
    assert caught.value.code == 422
    error = json.loads(caught.value.read())
    assert error["code"] == "invalid_request" and error["field"] == field, error


def test_a_recorded_plan_shows_its_samples_as_a_fan(served_kernel_set: ServiceProcess, data_root: Path,
                                                    tmp_path: Path) -> None:
    """``"record": true`` with samples: the stored recording has, in each joint's position plot, the plan and
    one entity of n sample curves, equal to the document's samples."""
    import datafusion  # noqa: F401  (rerun-sdk[catalog]: RrdReader reads the .rrd back)
    import rerun as rr
    from rerun.chunk import RrdReader

    from tests.service.recording.test_recording import frame_series

    plan = http_plan(served_kernel_set, {**thesis_task(data_root), "samples": SAMPLES, "record": True})
    with urllib.request.urlopen(f"{served_kernel_set.base_url}{plan['recording']}", timeout=60) as response:  # noqa: S310
        (tmp_path / "plan.rrd").write_bytes(response.read())
    reader = RrdReader(tmp_path / "plan.rrd")
    base = f"/plan/{rr.escape_entity_path_part('default@1/normal')}/position"
    paths = set(reader.store().schema().entity_paths())
    store = reader.store().stream().collect()
    X = np.asarray(plan["samples"])
    for j, dof in enumerate(plan["dof_names"]):
        part = rr.escape_entity_path_part(dof)
        assert {f"{base}/{part}/plan", f"{base}/{part}/samples"} <= paths
        assert np.array_equal(frame_series(store, f"{base}/{part}/samples"), X[:, :, j].T)
