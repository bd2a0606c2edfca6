"""Worker supervision, deterministically (the fake thread workers of ``test_jobs_properties.py``; the manager's lock
held by the test orders the events): a cancel after the running job's worker has already exited neither raises
nor hands the next job to the dead worker; a job is never handed to a dead worker, it waits for the fresh one; two
builds on one lane run one after the other."""

from __future__ import annotations

import random
from pathlib import Path

from service.core.jobs import JobManager
from tests.service.core.test_jobs_properties import Harness


def _lane_worker(manager: JobManager) -> object:
    return manager._lanes["build"].process


def test_a_cancel_after_the_worker_exited_does_not_raise_and_the_next_build_runs(tmp_path: Path) -> None:
    h = Harness(tmp_path / "home", random.Random(1))
    try:
        m = h.manager
        with m._lock:  # the reader threads wait: the worker's exit is not seen before the cancel
            h.submit("a", False)
            h.submit("b", False)
            first, second = h.submitted
            assert m._lanes["build"].running == first
            dead = m._lanes["build"].process
            assert dead is not None
            dead.kill()
            assert m.cancel(first).state == "cancelled"  # before: BrokenPipeError out of cancel(), or b lost
            assert _lane_worker(m) is not dead and m._lanes["build"].running == second
        h.settle()
        assert (job := h.store.job(second)) is not None and job["state"] == "succeeded", job
        assert (job := h.store.job(first)) is not None and job["state"] == "cancelled", job
        assert set(h.store.job_versions()) == {second}
    finally:
        h.close()


def test_a_job_is_never_handed_to_a_dead_worker(tmp_path: Path) -> None:
    h = Harness(tmp_path / "home", random.Random(2))
    try:
        m = h.manager
        with m._lock:
            dead = m._lanes["build"].process
            assert dead is not None
            dead.kill()  # idle, and dead: its reader has not seen it yet
            h.submit("a", False)
            assert (job := h.store.job(h.submitted[0])) is not None and job["state"] == "queued"
        h.settle()  # the reader replaces the worker, and the fresh one takes the job
        assert (job := h.store.job(h.submitted[0])) is not None and job["state"] == "succeeded", job
        assert _lane_worker(m) is not dead
    finally:
        h.close()


def test_two_builds_on_one_lane_run_one_after_the_other(tmp_path: Path) -> None:
    h = Harness(tmp_path / "home", random.Random(3))
    try:
        runs: list[str] = []
        h.events.subscribe(lambda kind, p: runs.append(p["id"]) if kind == "job" and p["state"] == "running"
                           and p["stage"] == "starting" else None)
        with h.manager._lock:
            h.submit("a", False)
            h.submit("a", False)
            first, second = h.submitted
            assert h.manager._lanes["build"].running == first
            assert (job := h.store.job(second)) is not None and job["state"] == "queued"
        h.settle()
        assert runs == [first, second]
        made = h.store.job_versions()
        assert (made[first]["version"], made[second]["version"]) == (1, 2)
    finally:
        h.close()
