"""The job state machine under random sequences of submits, cancels, worker deaths and restarts (hypothesis, seeded,
bounded): every job ends in exactly one terminal state, never leaves it, and agrees with the store's versions (a
build reads ``succeeded`` exactly when a version names it, with that version; no job has two). No change the
state table refuses is ever attempted.

The workers are fakes in threads of the test process, speaking the build worker's messages over real pipes after
short pauses (a build: progress, kernels, done; a report: report, recording, done); killing one shuts its end of
the pipe, as a dying process does. A restart abandons the manager as a SIGKILL would (it writes nothing more) and
starts a new one over the same store. The real worker processes are exercised in ``test_jobs_truth.py``.
"""

from __future__ import annotations

import hashlib
import logging
import multiprocessing as mp
import os
import random
import socket
import threading
import time
from multiprocessing.connection import Connection
from pathlib import Path
from typing import Any

import pytest
from hypothesis import HealthCheck, given, seed, settings
from hypothesis import strategies as st

from service.core.errors import ServiceError
from service.core.events import Events
from service.core.jobs import TERMINAL, JobManager, WorkerProcess
from service.core.kernel_sets import KernelSets
from service.core.models import Models
from service.schemas import BuildRequestIn
from service.store import Store


class ThreadWorker:
    """A fake build worker in a thread."""

    def __init__(self, rng: random.Random) -> None:
        self.parent, self.conn = mp.Pipe(duplex=True)
        self._rng = rng
        self._killed = threading.Event()
        self._thread = threading.Thread(target=self._run, daemon=True)
        self._thread.start()

    def _pause(self) -> None:
        time.sleep(self._rng.uniform(0.0, 0.01))

    def _messages(self, kind: str, job_id: str, spec: dict[str, Any]) -> list[tuple[Any, ...]]:
        if kind == "report":
            return [("report", job_id, {"n": 1}, {}), ("recording", job_id, f"rrd {job_id}".encode(), {}),
                    ("done", job_id, {})]
        data = f"kernels of {job_id}".encode()
        return [("progress", job_id, "reading", 0.1, {}),
                ("kernels", job_id, data, hashlib.sha256(data).hexdigest(), {"classes": []},
                 {"dataset": spec["dataset"]}, {"reading": 0.0}),
                ("done", job_id, {"reading": 0.0})]

    def _run(self) -> None:
        try:
            while not self._killed.is_set():
                kind, job_id, spec = self.conn.recv()
                for message in self._messages(kind, job_id, spec):
                    self._pause()
                    if self._killed.is_set():
                        return
                    self.conn.send(message)
        except (EOFError, OSError):
            pass
        finally:
            self._killed.set()

    def kill(self) -> None:
        if not self._killed.is_set():
            self._killed.set()
            with socket.socket(fileno=os.dup(self.conn.fileno())) as s:
                s.shutdown(socket.SHUT_RDWR)  # both ends see EOF, as when a process dies

    def join(self, timeout: float | None = None) -> None:
        self._thread.join(timeout)

    def is_alive(self) -> bool:
        return not self._killed.is_set() and self._thread.is_alive()


class Harness:
    """Managers over one store, one after the other (a restart abandons the current one)."""

    def __init__(self, home: Path, rng: random.Random) -> None:
        self.store = Store(home)
        self.events = Events()
        self.rng = rng
        self.workers: list[ThreadWorker] = []
        self.submitted: list[str] = []
        self.states: dict[str, list[str]] = {}
        self.events.subscribe(self._seen)
        self.manager = self._manager()

    def _seen(self, kind: str, payload: dict[str, Any]) -> None:
        if kind == "job":
            states = self.states.setdefault(payload["id"], [])
            if not states or states[-1] != payload["state"]:
                states.append(payload["state"])

    def _spawn(self, _name: str) -> tuple[WorkerProcess, Connection]:
        worker = ThreadWorker(random.Random(self.rng.random()))
        self.workers.append(worker)
        return worker, worker.parent

    def _manager(self) -> JobManager:
        manager = JobManager(self.store, KernelSets(self.store, Models(), self.events), self.events, spawn=self._spawn)
        manager.start()
        return manager

    def submit(self, name: str, report: bool) -> None:
        request = BuildRequestIn.model_validate({"dataset": "fake", "options": {"report": report}})
        self.submitted.append(self.manager.submit(name, request, {"files": None}).id)

    def cancel(self, index: int) -> None:
        if self.submitted:
            try:
                self.manager.cancel(self.submitted[index % len(self.submitted)])
            except ServiceError as exc:
                assert exc.status == 409  # it had ended

    def die(self, kind: str) -> None:
        process = self.manager._lanes[kind].process
        if process is not None:
            process.kill()

    def restart(self) -> None:
        """SIGKILL: the old manager writes nothing more (its lanes closed under its lock, workers killed)."""
        old = self.manager
        with old._lock:
            for lane in old._lanes.values():
                lane.closed = True
                process, lane.process, lane.conn = lane.process, None, None
                if process is not None:
                    process.kill()
        old._starter.shutdown(wait=False)
        self.manager = self._manager()

    def settle(self, timeout: float = 60.0) -> None:
        deadline = time.monotonic() + timeout
        while self.store.active_jobs():
            assert time.monotonic() < deadline, f"jobs still active: {self.store.active_jobs()}"
            time.sleep(0.02)

    def close(self) -> None:
        self.manager.close()
        for worker in self.workers:
            worker.kill()
        self.store.close()


OPS = st.one_of(
    st.tuples(st.just("submit"), st.sampled_from(["a", "b"]), st.booleans()),
    st.tuples(st.just("cancel"), st.integers(0, 20)),
    st.tuples(st.just("die"), st.sampled_from(["build", "report"])),
    st.tuples(st.just("restart")),
    st.tuples(st.just("pause"), st.sampled_from([0.0, 0.005, 0.02])),
)


@seed(26)
@settings(max_examples=40, deadline=None, derandomize=False, database=None,
          suppress_health_check=[HealthCheck.function_scoped_fixture, HealthCheck.too_slow])
@given(ops=st.lists(OPS, min_size=1, max_size=14), timing=st.integers(0, 2**32 - 1))
def test_every_job_ends_in_one_terminal_state_that_agrees_with_the_store(
        ops: list[tuple[Any, ...]], timing: int, tmp_path_factory: pytest.TempPathFactory,
        caplog: pytest.LogCaptureFixture) -> None:
    caplog.clear()
    h = Harness(tmp_path_factory.mktemp("jobs") / "home", random.Random(timing))
    try:
        with caplog.at_level(logging.ERROR, logger="service.core.jobs"):
            for op in ops:
                if op[0] == "submit":
                    h.submit(op[1], op[2])
                elif op[0] == "cancel":
                    h.cancel(op[1])
                elif op[0] == "die":
                    h.die(op[1])
                elif op[0] == "restart":
                    h.restart()
                else:
                    time.sleep(op[1])
            h.settle()
            refused = [r.getMessage() for r in caplog.records if "may not move" in r.getMessage()]
        assert not refused, refused
        jobs = {j["id"]: j for j in h.store.jobs(1000)}
        made = h.store.job_versions()
        versions = [(n, v.version) for n in h.store.names() for v in h.store.versions(n)]
        assert len(versions) == len(made)  # every version names its job, and no job made two
        for job_id, job in jobs.items():
            assert job["state"] in TERMINAL, job
            seen = h.states.get(job_id, [])
            terminal = [s for s in seen if s in TERMINAL]
            assert len(terminal) <= 1 and (not terminal or seen[-1] == terminal[0]), seen  # never left
            if terminal:
                assert terminal[0] == job["state"]
            if job["kind"] == "build":
                assert (job["state"] == "succeeded") == (job_id in made), (job, made.get(job_id))
                if job_id in made:
                    assert job["result"] == made[job_id] and job["error"] is None
            else:  # a report of a stored version: it attached both artifacts when it succeeded
                ref = job["result"]
                assert ref is not None and h.store.version(ref["name"], ref["version"]) is not None
                if job["state"] == "succeeded":
                    assert set(h.store.artifacts(ref["name"], ref["version"])) == {"report", "analysis.rrd"}
        assert set(h.submitted) <= set(jobs)
    finally:
        h.close()
