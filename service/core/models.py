"""The model cache: loaded kernel sets by digest and one read-only planner per (digest, class), each built once
(concurrent first requests wait for the one build instead of building twice)."""

from __future__ import annotations

import threading
from collections.abc import Callable, Iterator
from contextlib import contextmanager

from fpca.kernel_set import KernelSet
from fpca.planning import ClassPlanner


class Models:
    def __init__(self) -> None:
        self._lock = threading.Lock()
        self._kernel_sets: dict[str, KernelSet] = {}
        self._planners: dict[tuple[str, str], ClassPlanner] = {}
        self._building: dict[object, threading.Lock] = {}

    @contextmanager
    def _once(self, key: object) -> Iterator[None]:
        with self._lock:
            lock = self._building.setdefault(key, threading.Lock())
        with lock:
            yield

    def kernel_set(self, digest: str, load: Callable[[], KernelSet]) -> KernelSet:
        """The kernel set of ``digest``, ``load()``-ed on first use."""
        found = self._kernel_sets.get(digest)
        if found is not None:
            return found
        with self._once(("ks", digest)):
            if digest not in self._kernel_sets:
                self._kernel_sets[digest] = load()
            return self._kernel_sets[digest]

    def has_kernel_set(self, digest: str) -> bool:
        """Whether the kernel set of ``digest`` is loaded."""
        return digest in self._kernel_sets

    def has_planner(self, kernel_set: KernelSet, label: str) -> bool:
        """Whether the planner of that class is built (a first plan builds it: tens of milliseconds)."""
        return (kernel_set.digest, label) in self._planners

    def planner(self, kernel_set: KernelSet, label: str) -> ClassPlanner:
        """The planner of one class of ``kernel_set`` (every objective), built on first use."""
        key = (kernel_set.digest, label)
        found = self._planners.get(key)
        if found is not None:
            return found
        with self._once(key):
            if key not in self._planners:
                self._planners[key] = ClassPlanner.of(kernel_set, label)
            return self._planners[key]
