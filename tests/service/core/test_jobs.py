"""The job manager without worker processes: its lanes (one running job each, the rest queued) keep moving
when the store fails to record a job's outcome."""

from __future__ import annotations

from collections import deque
from pathlib import Path
from typing import Any

import pytest

from service.core.events import Events
from service.core.jobs import JobManager
from service.core.kernel_sets import KernelSets
from service.core.models import Models
from service.store import Store, StoreFull


def test_a_store_that_refuses_to_record_a_failure_does_not_stall_the_build_lane(tmp_path: Path,
                                                                               monkeypatch: pytest.MonkeyPatch) -> None:
    # a full disk while a failed build is recorded: the write fails, but the lane is freed so the next build runs
    # (before, the exception escaped the worker's reader thread and every later build stayed queued)
    store = Store(tmp_path / "home")
    try:
        manager = JobManager(store, KernelSets(store, Models(), Events()), Events())  # workers not started
        lane = manager._lanes["build"]
        first, second = (store.create_job("build", "default", {"dataset": "x"})["id"] for _ in range(2))
        manager._specs |= {first: {"name": "default"}, second: {"name": "default"}}
        lane.running, lane.queue = first, deque([second])
        started: list[str] = []
        lane.conn = type("Pipe", (), {"send": lambda _self, message: started.append(message[1])})()

        def full(job_id: str, **fields: Any) -> None:
            raise StoreFull("no space left on device")

        monkeypatch.setattr(store, "update_job", full)
        manager._on_message(lane, None, ("failed", first, {"code": "internal", "message": "boom"}))
        assert lane.running is None and not started  # freed; the second could not be marked running either
        assert list(lane.queue) == [second]  # so it waits, first in line
        monkeypatch.undo()
        manager._next("build")  # the disk has room again: the queued build starts
        assert (started == [second] and lane.running == second
                and (job := store.job(second)) is not None and job["state"] == "running")
    finally:
        store.close()


def test_a_worker_outlives_the_thread_that_asked_for_it(tmp_path: Path) -> None:
    # PR_SET_PDEATHSIG fires when the *thread* that started a process ends: a worker started from a reader thread
    # (after a crash) or a request's thread (after a cancel) died with that thread once it had set it up. Workers
    # start on the manager's own long-lived thread instead.
    import threading
    import time

    store = Store(tmp_path / "home")
    manager = JobManager(store, KernelSets(store, Models(), Events()), Events())
    try:
        lane = manager._lanes["build"]
        started: list[Any] = []

        def ask() -> None:
            manager._replace_worker(lane)
            started.append(lane.process)
            time.sleep(8.0)

        asker = threading.Thread(target=ask)
        asker.start()  # it outlives the worker's start-up (imports, then the death signal is set up)
        asker.join()
        time.sleep(1.0)
        assert started[0] is not None and started[0].is_alive()  # (started inline here: killed, -9, and replaced)
        assert lane.process is started[0]
    finally:
        manager.close()
        store.close()
