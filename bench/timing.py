"""Shared timing helper of the benchmarks: median wall time of whole calls."""

from __future__ import annotations

import statistics
import time
from collections.abc import Callable


def median_seconds(call: Callable[[], object], repeats: int, warmup: bool = True) -> float:
    """Median wall time (s) of ``repeats`` calls, after one untimed warm-up call."""
    if warmup:
        call()
    runs = []
    for _ in range(max(1, repeats)):
        start = time.perf_counter()
        call()
        runs.append(time.perf_counter() - start)
    return statistics.median(runs)
