"""Build jobs tell the truth (issue 26), against a real ``fpca serve`` with its build workers and the real Bandai
raises: a cancelled running build does not take the queued one with it; a SIGKILL after the version is committed
and before the worker's ``done`` leaves the job ``succeeded`` with that version; jobs a killed service left queued
or running end after the restart; a worker that dies by itself fails only its job, and the next build runs; a
queued job cancelled never runs while the builds around it succeed, one after the other on the build lane.

The moment between a version's commit and the worker's ``done`` is made deterministic without a hook in the
service: the service runs with ``PYTHONPATH`` holding a ``sitecustomize.py`` (written by :func:`hold_done`) that,
when ``FPCA_TEST_HOLD_DONE`` is set, makes any process of the service block forever instead of sending a
``("done", ...)`` message over a ``multiprocessing`` pipe. Only build workers send ``done``: the worker sends its
kernels, the server commits the version, and the job's ``done`` never leaves. The SIGKILL lands there.
"""

from __future__ import annotations

import os
import textwrap
from pathlib import Path
from typing import Any

import httpx

from tests.support.service_process import ServiceProcess, http_json, start, wait_until

NO_DEFAULT = {"FPCA_BUILD_DEFAULT": "false"}
DATASET = "bandai-namco-2/raise-up-right-hand"
ALL_RAISES = {"dataset": DATASET, "options": {"report": False}}  # the 371: reading alone takes seconds
ACTIVE_RAISES = {"dataset": DATASET, "options": {"styles": ["active"], "report": False}}
ENDED = {"succeeded", "failed", "cancelled", "interrupted"}
TIMEOUT_S = 600.0  # shared 2-core machines


def submit(svc: ServiceProcess, name: str, body: dict[str, Any]) -> str:
    r = httpx.post(f"{svc.base_url}/v1/kernel-sets/{name}/builds", json=body, timeout=30)
    assert r.status_code == 202, r.text
    return str(r.json()["job"]["id"])


def job(svc: ServiceProcess, job_id: str) -> dict[str, Any]:
    status, body = http_json(f"{svc.base_url}/v1/jobs/{job_id}")
    assert status == 200, body
    return body  # type: ignore[no-any-return]


def ended(svc: ServiceProcess, job_id: str) -> dict[str, Any]:
    def check() -> dict[str, Any] | None:
        j = job(svc, job_id)
        return j if j["state"] in ENDED else None

    return wait_until(check, TIMEOUT_S, interval=0.1, message=f"job {job_id} ending", process=svc.process)


def reading(svc: ServiceProcess, job_id: str) -> dict[str, Any]:
    def check() -> dict[str, Any] | None:
        j = job(svc, job_id)
        return j if j["state"] == "running" and j["stage"] == "reading" else None

    return wait_until(check, TIMEOUT_S, interval=0.02, message=f"job {job_id} reading", process=svc.process)


def version_numbers(svc: ServiceProcess, name: str) -> list[int]:
    status, body = http_json(f"{svc.base_url}/v1/kernel-sets/{name}/versions")
    return [] if status == 404 else [v["version"] for v in body["versions"]]


def worker_pids(server_pid: int) -> list[int]:
    """The ``multiprocessing`` workers the server started (its children spawned with ``--multiprocessing-fork``)."""
    found = []
    for entry in Path("/proc").iterdir():
        if not entry.name.isdigit():
            continue
        try:
            stat = (entry / "stat").read_text()
            cmdline = (entry / "cmdline").read_bytes()
        except OSError:
            continue
        ppid = int(stat.rpartition(")")[2].split()[1])
        if ppid == server_pid and b"--multiprocessing-fork" in cmdline:
            found.append(int(entry.name))
    return found


def hold_done(tmp_path: Path) -> dict[str, str]:
    """The environment that makes the service's processes hold their ``done`` messages (module docstring)."""
    folder = tmp_path / "hold-done"
    folder.mkdir()
    (folder / "sitecustomize.py").write_text(textwrap.dedent("""
        import os
        if os.environ.get("FPCA_TEST_HOLD_DONE"):
            import time
            from multiprocessing import connection

            _send = connection._ConnectionBase.send

            def send(self, obj):
                if isinstance(obj, tuple) and obj and obj[0] == "done":
                    time.sleep(3600)  # killed here
                _send(self, obj)

            connection._ConnectionBase.send = send
    """))
    path = os.pathsep.join(p for p in (str(folder), os.environ.get("PYTHONPATH", "")) if p)
    return {"PYTHONPATH": path, "FPCA_TEST_HOLD_DONE": "1"}


# ------------------------------------------------------------------------------------------ cancel


def test_cancelling_a_running_build_lets_the_queued_one_succeed(tmp_path: Path, data_root: Path) -> None:
    svc = start(tmp_path / "home", data_root, NO_DEFAULT)
    try:
        first = submit(svc, "first", ALL_RAISES)
        second = submit(svc, "second", ACTIVE_RAISES)
        reading(svc, first)
        r = httpx.delete(f"{svc.base_url}/v1/jobs/{first}", timeout=30)
        assert r.status_code == 200 and r.json()["state"] == "cancelled", r.text
        after = ended(svc, second)
        assert after["state"] == "succeeded", after  # issue 26 saw: failed, "the worker died"
        assert after["result"]["name"] == "second" and after["result"]["version"] == 1
        assert version_numbers(svc, "second") == [1]
        assert job(svc, first)["state"] == "cancelled" and version_numbers(svc, "first") == []
        third = submit(svc, "second", ACTIVE_RAISES)  # the fresh worker keeps serving
        assert ended(svc, third)["state"] == "succeeded" and version_numbers(svc, "second") == [1, 2]
    finally:
        svc.stop()


def test_a_queued_build_cancelled_never_runs_and_the_builds_around_it_run_in_turn(tmp_path: Path,
                                                                                 data_root: Path) -> None:
    svc = start(tmp_path / "home", data_root, NO_DEFAULT)
    try:
        first = submit(svc, "pair", ALL_RAISES)
        never = submit(svc, "never", ACTIVE_RAISES)
        last = submit(svc, "pair", ACTIVE_RAISES)
        reading(svc, first)
        assert job(svc, never)["state"] == "queued" and job(svc, last)["state"] == "queued"  # one at a time
        r = httpx.delete(f"{svc.base_url}/v1/jobs/{never}", timeout=30)
        assert r.status_code == 200 and r.json()["state"] == "cancelled", r.text
        assert job(svc, first)["state"] == "running"  # cancelling a queued job leaves the running one alone
        a, c = ended(svc, first), ended(svc, last)
        assert a["state"] == c["state"] == "succeeded", (a, c)
        assert (a["result"]["version"], c["result"]["version"]) == (1, 2)
        assert c["created_at"] <= a["updated_at"] <= c["updated_at"]
        cancelled = job(svc, never)
        assert cancelled["state"] == "cancelled" and cancelled["stage"] == "queued" and cancelled["progress"] == 0
        assert version_numbers(svc, "never") == [] and version_numbers(svc, "pair") == [1, 2]
        r = httpx.delete(f"{svc.base_url}/v1/jobs/{never}", timeout=30)
        assert r.status_code == 409 and r.json()["code"] == "conflict"
    finally:
        svc.stop()


# ------------------------------------------------------------------------------------------ kills


def test_a_kill_between_the_commit_and_done_leaves_the_job_succeeded_with_its_version(tmp_path: Path,
                                                                                       data_root: Path) -> None:
    home = tmp_path / "home"
    svc = start(home, data_root, {**NO_DEFAULT, **hold_done(tmp_path)})
    try:
        job_id = submit(svc, "held", ACTIVE_RAISES)
        wait_until(lambda: version_numbers(svc, "held") == [1], TIMEOUT_S, interval=0.05,
                   message="the version committed", process=svc.process)
        held = job(svc, job_id)
        assert held["result"]["version"] == 1
    finally:
        svc.kill()  # the worker is blocked before its ``done``
    svc = start(home, data_root, NO_DEFAULT)
    try:
        after = job(svc, job_id)
        assert after["state"] == "succeeded", after  # was: interrupted, "submit the build again"
        assert after["error"] is None and after["result"] == held["result"]
        status, version = http_json(f"{svc.base_url}/v1/kernel-sets/held/versions/1")
        assert status == 200 and version["provenance"]["job"] == job_id
        assert version_numbers(svc, "held") == [1]  # nothing to build again: no duplicate
    finally:
        svc.stop()


def test_jobs_a_killed_service_left_queued_or_running_end_after_the_restart(tmp_path: Path, data_root: Path) -> None:
    home = tmp_path / "home"
    svc = start(home, data_root, NO_DEFAULT)
    try:
        running = submit(svc, "first", ALL_RAISES)
        queued = submit(svc, "second", ACTIVE_RAISES)
        reading(svc, running)
        assert job(svc, queued)["state"] == "queued"
    finally:
        svc.kill()
    svc = start(home, data_root, NO_DEFAULT)
    try:
        was_running, was_queued = job(svc, running), job(svc, queued)
        assert was_running["state"] == was_queued["state"] == "interrupted", (was_running, was_queued)
        assert "while this job ran" in was_running["error"]["message"]
        assert "before this job ran" in was_queued["error"]["message"]  # it never ran: it says so
        assert version_numbers(svc, "first") == version_numbers(svc, "second") == []
        again = submit(svc, "second", ACTIVE_RAISES)  # the lane is free after the restart
        assert ended(svc, again)["state"] == "succeeded"
    finally:
        svc.stop()


def test_a_worker_that_dies_by_itself_fails_its_job_and_the_next_build_runs(tmp_path: Path, data_root: Path) -> None:
    svc = start(tmp_path / "home", data_root, NO_DEFAULT)
    try:
        doomed = submit(svc, "doomed", ALL_RAISES)
        reading(svc, doomed)
        pids = worker_pids(svc.process.pid)
        assert pids, "no build worker found"
        for pid in pids:  # the build worker (and the idle report worker: it is replaced as well)
            os.kill(pid, 9)
        failed = ended(svc, doomed)
        assert failed["state"] == "failed" and "worker died" in failed["error"]["message"], failed
        assert version_numbers(svc, "doomed") == []
        after = submit(svc, "after", ACTIVE_RAISES)
        done = ended(svc, after)
        assert done["state"] == "succeeded", done  # its fresh worker takes it
        assert svc.alive()
    finally:
        svc.stop()
