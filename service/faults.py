"""Named crash points for the crash-consistency tests (``tests/service/crash/``).

A write path calls ``crash_point("blob.before_rename")`` between two of its steps. When the environment
variable ``FPCA_CRASH_AT`` names that point (read once, when this module is imported), the process SIGKILLs
itself there: no ``finally``, no ``atexit``, no flush, exactly as a power cut or the OOM killer would leave it
(its build workers die with it, by ``PR_SET_PDEATHSIG``). Unset, a crash point is one comparison with ``None``.

``FPCA_CRASH_AT=name#n`` crashes at the n-th time the point is reached (1 is the first), e.g. the second
frame batch of an ingest stream. The points and the test of each are listed in docs/RELIABILITY.md
("Crash consistency: every write path, interrupted at every step").
"""

from __future__ import annotations

import logging
import os
import signal
import threading

_SPEC = os.environ.get("FPCA_CRASH_AT") or None
_NAME, _, _NTH = (_SPEC or "").partition("#")
_REMAINING = [int(_NTH) if _NTH else 1]
_LOCK = threading.Lock()
if _SPEC is not None:
    logging.getLogger("fpca.faults").warning("FPCA_CRASH_AT=%s: this process kills itself there (a test hook; "
                                             "never set it in a deployment)", _SPEC)


def crash_point(name: str) -> None:
    """SIGKILL this process here when ``FPCA_CRASH_AT`` names ``name`` (at its n-th pass with ``name#n``)."""
    if _SPEC is None or name != _NAME:
        return
    with _LOCK:
        _REMAINING[0] -= 1
        if _REMAINING[0] > 0:
            return
    os.kill(os.getpid(), signal.SIGKILL)
