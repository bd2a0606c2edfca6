"""The clients' retry policy: retry a call that changes nothing when the service could not answer it.

A call is retried only when it is *idempotent* (sending it twice does what sending it once does: reads,
plans, classifications, blob fetches; Zenoh has nothing else) and only when no service answered it (the
connection was refused or lost, no reply came within the timeout, or the transport itself reported the
error). An answer of the service, even an error (404, 422, ...), is final: asking again would get it again.
Uploads, builds and cancels are sent once; their outcome is for the caller to look up (the job, the dataset).

Bounded: ``attempts`` in all, waiting ``backoff_s``, then twice that, ... (at most ``max_backoff_s``) between
them; each attempt is bounded by the client's own timeout. With several replicas the next attempt goes to
another one (HTTP: the next base URL; Zenoh: the router routes it to a replica that is still there).
"""

from __future__ import annotations

import time
from collections.abc import Callable
from dataclasses import dataclass
from typing import TypeVar

from clients.errors import FpcaApiError

T = TypeVar("T")


@dataclass(frozen=True)
class RetryPolicy:
    """``attempts`` tries in all (1: no retry), ``backoff_s`` x 2^k between them, capped at ``max_backoff_s``."""

    attempts: int = 4
    backoff_s: float = 0.05
    max_backoff_s: float = 1.0

    def __post_init__(self) -> None:
        if self.attempts < 1 or self.backoff_s < 0 or self.max_backoff_s < 0:
            raise ValueError(f"RetryPolicy needs attempts >= 1 and non-negative delays, got {self}")

    def delay(self, retry: int) -> float:
        """Seconds to wait before retry number ``retry`` (0 for the first retry)."""
        return min(self.max_backoff_s, self.backoff_s * 2.0 ** retry)

    def call(self, attempt: Callable[[int], T], retryable: Callable[[FpcaApiError], bool]) -> T:
        """``attempt(k)`` for k = 0, 1, ... until it returns, raises what ``retryable`` refuses, or the attempts
        are spent (the last error is raised, its message saying how many attempts were made)."""
        for k in range(self.attempts):
            try:
                return attempt(k)
            except FpcaApiError as exc:
                if not retryable(exc):
                    raise
                if k == self.attempts - 1:
                    if self.attempts > 1:
                        raise FpcaApiError(exc.status, exc.body.model_copy(
                            update={"message": f"{exc.body.message} (after {self.attempts} attempts)"})) from None
                    raise
            time.sleep(self.delay(k))
        raise AssertionError("unreachable")  # pragma: no cover - the loop returns or raises


NO_RETRY = RetryPolicy(attempts=1)
DEFAULT_RETRY = RetryPolicy()


def no_answer(exc: FpcaApiError) -> bool:
    """No service answered: the connection failed or no reply came (status 0, code ``unavailable``)."""
    return exc.status == 0 and exc.code == "unavailable"
