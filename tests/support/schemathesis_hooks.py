"""Schemathesis hooks (SCHEMATHESIS_HOOKS=tests.support.schemathesis_hooks, the project root on the path) for
tests/service/api/test_schemathesis.py.

Generated multipart bodies are random bytes under the field's name, which the service rightly refuses (422: not
a recording). So that stateful sequences reach a build and a plan, every third positive upload (a generated body
that is valid by the schema) carries real recordings instead: six Bandai raises (three normal, three elderly)
from ``$FPCA_DATA``. Negative cases (no body, wrong types) and the other uploads stay as generated.
"""

from __future__ import annotations

import itertools
from pathlib import Path
from typing import Any

import schemathesis

from fpca.datasets.bandai import list_bandai
from fpca.datasets.location import data_root

_FILES = [f.path for style in ("normal", "elderly") for f in list_bandai(data_root(), styles=[style])[:3]]
_uploads = itertools.count()


def _real_files() -> list[tuple[str, tuple[str, bytes, str]]]:
    return [("files", (p.name, Path(p).read_bytes(), "application/gzip")) for p in _FILES]


@schemathesis.hook
def before_call(context: Any, case: Any, kwargs: dict[str, Any]) -> None:
    if case.operation.path != "/v1/datasets" or case.method.upper() != "POST" or not isinstance(case.body, dict):
        return
    meta = getattr(case, "_meta", None)
    if meta is not None and meta.generation.mode.is_negative:
        return
    if next(_uploads) % 3 == 0:
        kwargs["files"] = _real_files()
