"""Caches bounded in bytes: every planner's precomputations (grids, constraint structures, gains, Hessians, active
sets, warps) and whatever else registers with the same :class:`ByteBudget` share one total.

A cache bounded by entry count is not bounded in memory: one 10,000-frame grid is ~110 MB, so 64 entries could
hold 7 GB per planner. Here each entry is weighed (:func:`nbytes_of`: the arrays it holds) when it is stored,
and the budget evicts the least recently used entries of *all* its caches until the total fits. A value larger
than the whole budget is returned but not kept. :data:`PROCESS_BUDGET` is the budget of a process's planners
(``FPCA_CACHE_BYTES``; :func:`set_process_budget`): planners, loaded kernel sets and smoothers (classification).
"""

from __future__ import annotations

import dataclasses
import threading
import weakref
from collections import OrderedDict
from collections.abc import Callable, Hashable, Iterable
from typing import Generic, TypeVar

import numpy as np

V = TypeVar("V")
DEFAULT_CACHE_BYTES = 512 * 1024 * 1024
_OBJECT_BYTES = 64  # what a non-array leaf is counted as (its Python object)


def nbytes_of(value: object, _seen: set[int] | None = None) -> int:
    """Bytes held by ``value``: the buffers of the numpy arrays it holds (through dataclasses, tuples, lists,
    dicts and objects' ``__dict__``; shared arrays counted once), plus a small constant per other leaf."""
    seen = set() if _seen is None else _seen
    if id(value) in seen or isinstance(value, LRU | ByteBudget):  # a cache inside a value counts on its own
        return 0
    seen.add(id(value))
    if isinstance(value, np.ndarray):
        base = value if value.base is None or not isinstance(value.base, np.ndarray) else value.base
        if base is not value and id(base) in seen:
            return 0
        seen.add(id(base))
        return int(base.nbytes)
    if isinstance(value, str | bytes | bytearray):
        return len(value) + _OBJECT_BYTES
    if isinstance(value, tuple | list | set | frozenset):
        return _OBJECT_BYTES + sum(nbytes_of(v, seen) for v in value)
    if isinstance(value, dict):
        return _OBJECT_BYTES + sum(nbytes_of(k, seen) + nbytes_of(v, seen) for k, v in value.items())
    if dataclasses.is_dataclass(value) and not isinstance(value, type):
        return _OBJECT_BYTES + sum(nbytes_of(getattr(value, f.name), seen) for f in dataclasses.fields(value))
    attributes = getattr(value, "__dict__", None)
    if isinstance(attributes, dict):
        return _OBJECT_BYTES + sum(nbytes_of(v, seen) for v in attributes.values())
    return _OBJECT_BYTES


class ByteBudget:
    """One total of bytes for many caches, evicting the least recently used entry of any of them first.

    Thread-safe. ``limit`` bytes (>= 0; 0 keeps nothing)."""

    def __init__(self, limit: int = DEFAULT_CACHE_BYTES) -> None:
        self._lock = threading.Lock()
        self._entries: OrderedDict[tuple[int, Hashable], int] = OrderedDict()  # (cache id, key) -> bytes
        self._caches: dict[int, weakref.WeakMethod[Callable[[Hashable], None]]] = {}  # cache id -> its drop(key)
        self._used = 0
        self._dead: list[int] = []  # caches gone (appended by their finalizers, which must not take the lock)
        self.limit = limit

    @property
    def used(self) -> int:
        """Bytes held now."""
        with self._lock:
            self._reap()
            return self._used

    def set_limit(self, limit: int) -> None:
        """Change the total (bytes); evicts at once if what is held is more."""
        if limit < 0:
            raise ValueError(f"a cache budget of {limit} bytes: give 0 or more")
        with self._lock:
            self._reap()
            self.limit = limit
            evicted = self._evict_over(0)
        self._drop_all(evicted)

    def register(self, cache_id: int, drop: Callable[[Hashable], None]) -> None:
        """A cache's ``drop(key)`` (a bound method: held weakly, so the budget keeps no cache alive)."""
        ref = weakref.WeakMethod(drop)  # outside the lock: allocating may collect garbage, and run forget
        with self._lock:
            self._reap()
            self._caches[cache_id] = ref

    def forget(self, cache_id: int) -> None:
        """A cache went away: its entries stop counting (at the next use of the budget). Called by finalizers,
        which may run during any allocation, also while this thread holds the lock: so it only appends."""
        self._dead.append(cache_id)

    def _reap(self) -> None:
        """(lock held) Uncount the entries of the caches that went away."""
        while self._dead:
            cache_id = self._dead.pop()
            self._caches.pop(cache_id, None)
            for entry in [e for e in self._entries if e[0] == cache_id]:
                self._used -= self._entries.pop(entry)

    def admit(self, cache_id: int, key: Hashable, size: int) -> bool:
        """Count a new entry of ``size`` bytes, evicting others to make room; False (nothing counted) when it
        alone is more than the limit."""
        if size > self.limit:
            return False
        with self._lock:
            self._reap()
            self._used -= self._entries.pop((cache_id, key), 0)
            evicted = self._evict_over(size)
            self._entries[(cache_id, key)] = size
            self._used += size
        self._drop_all(evicted)
        return True

    def touch(self, cache_id: int, key: Hashable) -> None:
        with self._lock:
            if (cache_id, key) in self._entries:
                self._entries.move_to_end((cache_id, key))

    def _evict_over(self, incoming: int) -> list[tuple[Callable[[Hashable], None], Hashable]]:
        """(lock held) Uncount the oldest entries until ``incoming`` more bytes fit; their drops, to call after."""
        evicted = []
        while self._entries and self._used + incoming > self.limit:
            (cache_id, key), size = self._entries.popitem(last=False)
            self._used -= size
            ref = self._caches.get(cache_id)
            drop = None if ref is None else ref()
            if drop is not None:
                evicted.append((drop, key))
        return evicted

    @staticmethod
    def _drop_all(evicted: Iterable[tuple[Callable[[Hashable], None], Hashable]]) -> None:
        for drop, key in evicted:
            drop(key)


PROCESS_BUDGET = ByteBudget()


def set_process_budget(limit: int) -> None:
    """The total (bytes) of this process's planner caches (the service sets it from ``FPCA_CACHE_BYTES``)."""
    PROCESS_BUDGET.set_limit(limit)


class LRU(Generic[V]):
    """A thread-safe cache of immutable values built on first use, counted in bytes against a budget.

    The lock guards the dictionary only: building a value runs outside it, so lookups of other keys never wait
    for a build. Two threads missing the same key both build it; the first value stored wins and both return
    that one. Builds must be pure functions of the key. ``size_of`` weighs a value (default :func:`nbytes_of`).
    """

    def __init__(self, budget: ByteBudget | None = None, size_of: Callable[[V], int] = nbytes_of) -> None:
        self._items: dict[Hashable, V] = {}
        self._lock = threading.Lock()
        self._budget = PROCESS_BUDGET if budget is None else budget
        self._size_of = size_of
        self._budget.register(id(self), self._drop)
        weakref.finalize(self, self._budget.forget, id(self))

    def __len__(self) -> int:
        return len(self._items)

    def __contains__(self, key: Hashable) -> bool:
        return key in self._items

    def get_or(self, key: Hashable, build: Callable[[], V]) -> V:
        with self._lock:
            if key in self._items:
                found = self._items[key]
                self._budget.touch(id(self), key)
                return found
        built = build()
        with self._lock:
            if key in self._items:
                return self._items[key]
            self._items[key] = built
        # counted after it is stored (outside the lock: evicting may drop entries of this cache, or this one)
        if not self._budget.admit(id(self), key, self._size_of(built)):
            self._drop(key)  # bigger than the whole budget: used once, not kept
        return built

    def _drop(self, key: Hashable) -> None:
        with self._lock:
            self._items.pop(key, None)
