"""Caches bounded in bytes (:mod:`fpca.cache`): one budget over many caches, least recently used first,
values bigger than the budget not kept, a planner's caches within the process budget however many lengths."""

from __future__ import annotations

import threading
from pathlib import Path

import numpy as np
import pytest

from fpca.cache import LRU, PROCESS_BUDGET, ByteBudget, nbytes_of, set_process_budget
from fpca.datasets.bandai import load_bandai
from fpca.kernel_build import build_kernel_set
from fpca.planning import ClassPlanner, Constraint, PlanRequest

MB = 1024 * 1024


def block(mb: float) -> np.ndarray:
    return np.zeros(int(mb * MB) // 8)


def test_nbytes_of_counts_array_buffers_once_through_containers() -> None:
    a = block(1)
    assert nbytes_of(a) == MB
    assert MB <= nbytes_of((a, a[:10], {"x": [a]})) < MB + 1024  # a view and a repeat count nothing more


def test_one_budget_evicts_the_least_recently_used_entry_of_any_cache() -> None:
    budget = ByteBudget(3 * MB + 1024)
    first, second = LRU[np.ndarray](budget), LRU[np.ndarray](budget)
    first.get_or("a", lambda: block(1))
    second.get_or("b", lambda: block(1))
    first.get_or("c", lambda: block(1))
    first.get_or("a", lambda: block(1))  # used again: now the most recent
    second.get_or("d", lambda: block(1))  # over: "b" (second's, the oldest) goes
    assert budget.used <= budget.limit
    built: list[str] = []

    def rebuild() -> np.ndarray:
        built.append("b")
        return block(1)

    second.get_or("b", rebuild)
    assert built == ["b"]  # b was evicted and is built again
    assert budget.used <= budget.limit and len(first) + len(second) == 3


def test_a_value_bigger_than_the_budget_is_returned_but_not_kept() -> None:
    budget = ByteBudget(MB)
    cache = LRU[np.ndarray](budget)
    value = cache.get_or("big", lambda: block(2))
    assert value.nbytes == 2 * MB and len(cache) == 0 and budget.used == 0


def test_a_cache_that_goes_away_stops_counting() -> None:
    budget = ByteBudget(10 * MB)
    cache = LRU[np.ndarray](budget)
    cache.get_or("a", lambda: block(2))
    assert budget.used == 2 * MB
    del cache
    assert budget.used == 0


def test_concurrent_use_keeps_the_count_exact() -> None:
    budget = ByteBudget(4 * MB)
    caches = [LRU[np.ndarray](budget) for _ in range(3)]

    def work(seed: int) -> None:
        rng = np.random.default_rng(seed)
        for _ in range(300):
            caches[int(rng.integers(3))].get_or(int(rng.integers(12)), lambda: block(0.5))

    threads = [threading.Thread(target=work, args=(i,)) for i in range(4)]
    for t in threads:
        t.start()
    for t in threads:
        t.join()
    held = sum(nbytes_of(v) for c in caches for v in c._items.values())
    assert budget.used == held <= budget.limit


@pytest.fixture(scope="module")
def planner(data_root: Path) -> ClassPlanner:
    return ClassPlanner.of(build_kernel_set(load_bandai(data_root, styles=["normal"])), "normal")


def test_plans_of_many_lengths_stay_within_the_process_budget(planner: ClassPlanner) -> None:
    """The attack of issue 19: plans of distinct long lengths grew a count-bounded cache by 2.2 GB. With a 24 MB
    budget, 12 lengths of 600-1,700 frames (each grid 7-20 MB) hold at most the budget."""
    before = PROCESS_BUDGET.limit
    set_process_budget(24 * MB)
    try:
        for n in range(600, 1800, 100):
            start = Constraint("position", np.zeros(4), frame=0)
            planner.plan(PlanRequest(n_frames=n, constraints=(start,), frame_rate=30.0))
            assert PROCESS_BUDGET.used <= 24 * MB
        assert PROCESS_BUDGET.used > 4 * MB  # something is kept: a cache, not a pass-through
    finally:
        set_process_budget(before)
