"""A graceful stop (``JobManager.close``, as at SIGTERM) with one build running and one queued, over the fake
thread workers of ``test_jobs_properties.py`` (the manager's lock held by the test orders the events): both read
``interrupted`` at once, each saying whether it ran, the workers' pipes are closed, and the next start leaves
them so (a job left ``queued`` by a stop would never run nor end)."""

from __future__ import annotations

import random
from pathlib import Path

from service.core.jobs import INTERRUPTED_QUEUED, INTERRUPTED_RUNNING
from tests.service.core.test_jobs_properties import Harness


def test_a_stop_interrupts_the_running_and_the_queued_build_and_a_restart_keeps_them_so(tmp_path: Path) -> None:
    h = Harness(tmp_path / "home", random.Random(7))
    try:
        m = h.manager
        with m._lock:  # the worker's messages wait: the first build is still running at the stop
            h.submit("a", False)
            h.submit("b", False)
            running, queued = h.submitted
            lane = m._lanes["build"]
            assert lane.running == running and list(lane.queue) == [queued]
            conn = lane.conn
            assert conn is not None
            m.close()
            assert conn.closed  # the pipe to the killed worker is closed, not left open
            assert lane.process is None and lane.running is None and not lane.queue
        ran, waited = h.store.job(running), h.store.job(queued)
        assert ran is not None and ran["state"] == "interrupted" and ran["error"] == INTERRUPTED_RUNNING, ran
        assert waited is not None and waited["state"] == "interrupted" and waited["error"] == INTERRUPTED_QUEUED, waited
        h.manager = h._manager()  # the next start: nothing left active to reconcile
        assert h.store.active_jobs() == []
        assert [h.store.job(j)["state"] for j in h.submitted] == ["interrupted", "interrupted"]
        assert h.store.job_versions() == {}
    finally:
        h.close()
