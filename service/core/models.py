"""The model cache: loaded kernel sets by digest and one read-only planner per (digest, class), each built once
(concurrent first requests wait for the one build instead of building twice), all counted against the process's
cache budget (``FPCA_CACHE_BYTES``, :mod:`fpca.cache`) with the planners' own caches: the least recently
used goes first, and is loaded or built again when next asked for."""

from __future__ import annotations

import threading
from collections.abc import Callable, Iterator
from contextlib import contextmanager

from fpca.cache import LRU, ByteBudget
from fpca.kernel_set import KernelSet
from fpca.planning import ClassPlanner


class Models:
    def __init__(self, budget: ByteBudget | None = None) -> None:
        self._lock = threading.Lock()
        self._kernel_sets: LRU[KernelSet] = LRU(budget)
        self._planners: LRU[ClassPlanner] = LRU(budget)
        self._building: dict[object, threading.Lock] = {}

    @contextmanager
    def _once(self, key: object) -> Iterator[None]:
        with self._lock:
            lock = self._building.setdefault(key, threading.Lock())
        with lock:
            yield

    def kernel_set(self, digest: str, load: Callable[[], KernelSet]) -> KernelSet:
        """The kernel set of ``digest``, ``load()``-ed on first use (and again after it was evicted)."""
        if digest in self._kernel_sets:
            return self._kernel_sets.get_or(digest, load)
        with self._once(("ks", digest)):
            return self._kernel_sets.get_or(digest, load)

    def has_kernel_set(self, digest: str) -> bool:
        """Whether the kernel set of ``digest`` is loaded."""
        return digest in self._kernel_sets

    def has_planner(self, kernel_set: KernelSet, label: str) -> bool:
        """Whether the planner of that class is built (a first plan builds it: tens of milliseconds)."""
        return (kernel_set.digest, label) in self._planners

    def planner(self, kernel_set: KernelSet, label: str) -> ClassPlanner:
        """The planner of one class of ``kernel_set`` (every objective), built on first use."""
        key = (kernel_set.digest, label)
        build = lambda: ClassPlanner.of(kernel_set, label)  # noqa: E731
        if key in self._planners:
            return self._planners.get_or(key, build)
        with self._once(key):
            return self._planners.get_or(key, build)
