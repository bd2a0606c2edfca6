"""The compute lane: one computation at a time (plans, whichever transport asked; classifications have a lane of
their own, so that a long one never holds the plans').

Two threads computing at once (the HTTP loop and a Zenoh callback) would share one GIL and each wait out the
other's switch interval: a Zenoh plan took 3x an HTTP one under mixed load (bench_load). So every computation
holds the lane's lock. A cheap one whose caller finds the lane free runs at once on the caller's thread
(:meth:`ComputeLane.inline`: no hand-off to another thread, the hot path of a plan); anything else queues for
the lane's thread in arrival order (:meth:`ComputeLane.submit`).
"""

from __future__ import annotations

import threading
from collections.abc import Callable
from concurrent.futures import Future, ThreadPoolExecutor
from typing import Final, TypeVar

T = TypeVar("T")


class Busy:
    """What :meth:`ComputeLane.inline` returns when the lane is computing something else."""


BUSY: Final = Busy()


class ComputeLane:
    def __init__(self) -> None:
        self._lock = threading.Lock()
        self._pool = ThreadPoolExecutor(max_workers=1, thread_name_prefix="fpca-compute")

    def submit(self, fn: Callable[..., T], *args: object) -> Future[T]:
        """Run ``fn(*args)`` on the lane's thread, after what is queued before it."""
        return self._pool.submit(self._locked, fn, *args)

    def inline(self, fn: Callable[..., T], *args: object) -> T | Busy:
        """``fn(*args)`` now, on this thread, if the lane is free; else :data:`BUSY` (nothing ran)."""
        if not self._lock.acquire(blocking=False):
            return BUSY
        try:
            return fn(*args)
        finally:
            self._lock.release()

    def _locked(self, fn: Callable[..., T], *args: object) -> T:
        with self._lock:
            return fn(*args)

    def close(self) -> None:
        """Finish the queued computations and stop the lane."""
        self._pool.shutdown(wait=True, cancel_futures=False)
