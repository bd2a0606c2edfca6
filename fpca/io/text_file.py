"""Reading a text or JSON file with the one error of each failure: missing (DataNotFoundError), unreadable or
not UTF-8, not valid JSON (InputError naming the file and the line)."""

from __future__ import annotations

import json
from pathlib import Path
from typing import Any

from fpca.errors import DataNotFoundError, InputError


def read_text(path: str | Path) -> str:
    """The file's text (UTF-8, a byte-order mark allowed)."""
    path = Path(path)
    try:
        return path.read_text(encoding="utf-8-sig")
    except FileNotFoundError:
        raise DataNotFoundError("file not found", source=path) from None
    except (OSError, UnicodeDecodeError) as exc:
        raise InputError(f"cannot read the file as UTF-8 text ({exc})", source=path) from None


def parse_json(text: str, source: str | Path) -> Any:
    """JSON ``text``; InputError naming ``source`` and the line of the first problem."""
    try:
        return json.loads(text)
    except json.JSONDecodeError as exc:
        raise InputError(f"not valid JSON: {exc.msg}", source=source, line=exc.lineno) from None
    except RecursionError:  # [[[[... deeper than Python's stack
        raise InputError("JSON nested too deeply to read", source=source) from None


def read_json(path: str | Path) -> Any:
    """A JSON file's content."""
    return parse_json(read_text(path), path)
