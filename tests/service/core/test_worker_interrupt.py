"""Ctrl-C in the terminal of ``fpca serve`` reaches every process of its group: the build worker ignores it (the
server stops its workers) instead of dying with a KeyboardInterrupt traceback on the user's screen."""

from __future__ import annotations

import multiprocessing
import os
import signal

from service.build_worker import worker_main


def test_the_build_worker_outlives_a_sigint_and_ends_when_its_pipe_closes() -> None:
    context = multiprocessing.get_context("spawn")
    parent, child = context.Pipe()
    worker = context.Process(target=worker_main, args=(child,), daemon=True)
    worker.start()
    child.close()
    try:
        parent.send(("build", "j-1", {}))  # a spec it cannot build: its loop answers "failed"
        assert parent.poll(120) and parent.recv()[:2] == ("failed", "j-1")  # the loop runs (signals set up)
        assert worker.pid is not None
        os.kill(worker.pid, signal.SIGINT)
        parent.send(("build", "j-2", {}))
        assert parent.poll(120) and parent.recv()[:2] == ("failed", "j-2")  # still there after Ctrl-C
    finally:
        parent.close()
        worker.join(60)
    assert worker.exitcode == 0
