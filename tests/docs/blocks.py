"""The tested code blocks of the README and the documentation site.

A block is tested when the line before its fence is ``<!-- tested: KIND (...) -->``; the test of that KIND runs
every such block of ``README.md`` and ``docs/*.md`` as written (only the base URL and the Zenoh endpoint are
substituted by the service the test started), in a temporary folder: the blocks write into ``out/``, which git
ignores, so a reader who runs them in the clone leaves nothing to commit either.
"""

from __future__ import annotations

import re
from pathlib import Path

from tests.support.paths import PROJECT_ROOT, README

DOCS = PROJECT_ROOT / "docs"


def pages() -> list[Path]:
    return [README, *sorted(DOCS.glob("*.md"))]


def marked_blocks(kind: str, language: str) -> list[tuple[str, str]]:
    """(page, code) of every block of ``kind`` in ``language``; a test of a kind with no block fails."""
    pattern = r"<!-- tested: " + re.escape(kind) + r"\b[^\n]*-->\n```" + language + r"\n(.*?)```"
    found = [(str(page.relative_to(PROJECT_ROOT)), code) for page in pages()
             for code in re.findall(pattern, page.read_text(), flags=re.S)]
    assert found, f"no tested {kind} block ({language}) in the README or docs/"
    return found


def block_ids(blocks: list[tuple[str, str]]) -> list[str]:
    return [page for page, _ in blocks]


def known_kinds() -> set[str]:
    """Every KIND a page marks as tested (a marker whose kind no test runs would be a false promise)."""
    return {kind for page in pages() for kind in re.findall(r"<!-- tested: ([a-z0-9-]+)", page.read_text())}
