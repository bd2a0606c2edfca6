"""Build jobs, interrupted at every step of their state's write path, on a real ``fpca serve`` that SIGKILLs
itself at the named point (``FPCA_CRASH_AT``): the job's row written ``queued``, its move to ``running`` (before
the worker is told), and the build's version transaction (the version and the job's ``succeeded`` together).

After the restart no job is left ``queued`` or ``running`` (nothing would ever run or end them): each reads
``interrupted``, saying whether it ran, and no version appears; the store check is clean. A crash after the
version's commit and before the worker's ``done`` is ``tests/service/core/test_jobs_truth.py::
test_a_kill_between_the_commit_and_done_leaves_the_job_succeeded_with_its_version``."""

from __future__ import annotations

import contextlib
from pathlib import Path
from typing import Any

import httpx
import pytest

from tests.support.service_process import http_json, start_live, store_check, wait_until

DATASET = "bandai-namco-2/raise-up-right-hand"
#: a small real build (the 'active' raises, no report): it must run to its version's transaction
ACTIVE_RAISES = {"dataset": DATASET, "options": {"styles": ["active"], "report": False}}
NO_DEFAULT = {"FPCA_BUILD_DEFAULT": "false"}


def jobs_after_restart(home: Path, data_root: Path, point: str) -> list[dict[str, Any]]:
    """Start the service with ``FPCA_CRASH_AT=point``, ask for one build, wait for the service to kill itself,
    restart it without the crash point: its jobs (and it must have no version of ``crashed``)."""
    svc = start_live(home, data_root, {**NO_DEFAULT, "FPCA_CRASH_AT": point})
    try:
        with contextlib.suppress(httpx.HTTPError):  # the service may die before it answers
            httpx.post(f"{svc.base_url}/v1/kernel-sets/crashed/builds", json=ACTIVE_RAISES, timeout=600)
        wait_until(lambda: not svc.alive(), 600, interval=0.1, message=f"the service killing itself at {point}")
        assert svc.process.returncode == -9, (svc.process.returncode, svc.log_tail())
    finally:
        svc.kill()
    svc = start_live(home, data_root, NO_DEFAULT)
    try:
        status, body = http_json(f"{svc.base_url}/v1/jobs")
        assert status == 200, body
        assert http_json(f"{svc.base_url}/v1/kernel-sets/crashed/versions")[0] == 404  # no version of it
        return list(body["jobs"])
    finally:
        svc.stop()
        done = store_check(home)
        assert done.returncode == 0, done.stdout


@pytest.mark.parametrize(("point", "says"), [("job.build.queued", "before this job ran"),
                                             ("job.build.running", "while this job ran"),
                                             ("version.in_transaction", "while this job ran")])
def test_a_job_interrupted_at_any_step_reads_interrupted_after_the_restart(tmp_path: Path, data_root: Path,
                                                                           point: str, says: str) -> None:
    [job] = jobs_after_restart(tmp_path / "home", data_root, point)
    assert job["state"] == "interrupted", job  # never left queued or running forever
    assert says in job["error"]["message"], job
    assert job["result"] is None
