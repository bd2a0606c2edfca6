"""A viewer-side process for tests: the ``rerun`` CLI connected to a live gRPC stream, saving what it receives.

    with SavingViewer(svc.live_url, tmp_path / "live.rrd") as viewer:
        ...                                   # the service logs to its live stream
    store = viewer.store()                    # after the context: a ChunkStore of what the viewer received
    df = store.reader(index="frame", contents="/ingest/d/t").to_pandas()

``rerun URL --save FILE`` (rerun-sdk 0.46) connects to the server at URL and streams every message it receives
to FILE; it also hosts a gRPC server of its own, bound here to 127.0.0.1 on a free port (its default is
0.0.0.0:9876). Stopped by SIGINT to its process group (the console script starts the real binary as a child);
the file then lacks the footer a closed recording has, so it is read with ``RrdReader(path).stream()``.
"""

from __future__ import annotations

import contextlib
import os
import signal
import subprocess
import sys
import time
import warnings
from pathlib import Path
from typing import Any

from tests.support.service_process import free_port, wait_until

RERUN = Path(sys.executable).with_name("rerun")


class SavingViewer:
    """``rerun URL --save PATH`` in its own process group."""

    def __init__(self, url: str, path: Path) -> None:
        self.url, self.path = url, Path(path)
        self.log_path = self.path.with_suffix(".log")
        self.process: subprocess.Popen[bytes] | None = None

    def start(self) -> SavingViewer:
        if not RERUN.exists():
            raise RuntimeError(f"the rerun CLI is missing at {RERUN} (rerun-sdk is a declared dependency)")
        with open(self.log_path, "wb") as log:
            self.process = subprocess.Popen(
                [str(RERUN), self.url, "--save", str(self.path), "--bind", "127.0.0.1", "--port", str(free_port())],
                stdin=subprocess.DEVNULL, stdout=log, stderr=subprocess.STDOUT, start_new_session=True,
                env={**os.environ, "RERUN_ANALYTICS": "0"})
        wait_until(lambda: "Saving incoming log stream" in self.log_path.read_text(errors="replace"), 60,
                   message="the rerun viewer saving the live stream", process=self.process)
        return self

    def stop(self, settle_s: float = 1.0) -> None:
        """Give in-flight messages ``settle_s`` to arrive, then SIGINT (the file is flushed), SIGKILL if needed."""
        if self.process is None:
            return
        time.sleep(settle_s)
        for sig, wait in ((signal.SIGINT, 15), (signal.SIGKILL, 10)):
            with contextlib.suppress(ProcessLookupError, PermissionError):
                os.killpg(self.process.pid, sig)
            with contextlib.suppress(subprocess.TimeoutExpired):
                self.process.wait(wait)
                break

    def store(self) -> Any:
        """What the viewer saved, as a ``rerun.chunk.ChunkStore``."""
        from rerun.chunk import RrdReader

        with warnings.catch_warnings():
            warnings.simplefilter("ignore")  # "no footer": expected of a stream stopped by a signal
            return RrdReader(str(self.path)).stream().collect()

    def __enter__(self) -> SavingViewer:
        return self.start()

    def __exit__(self, *_exc: object) -> None:
        self.stop()
