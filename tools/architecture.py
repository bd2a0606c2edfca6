"""The architecture picture, drawn from the code: the import graph of fpca, service and clients (grimp), grouped by
the layers of import-linter's contract in pyproject.toml, as a Mermaid flowchart.

    python tools/architecture.py          # print the diagram
    python tools/architecture.py --write  # put it into docs/ARCHITECTURE.md (between the markers)

``tests/test_architecture.py`` checks that the document holds the diagram of today's code.
"""

from __future__ import annotations

import argparse
import re
import sys
import tomllib
from collections import Counter
from pathlib import Path
from typing import Any

import grimp

ROOT = Path(__file__).resolve().parents[1]
DOC = ROOT / "docs" / "ARCHITECTURE.md"
BEGIN, END = "<!-- architecture:begin (tools/architecture.py writes this) -->", "<!-- architecture:end -->"


def config() -> dict[str, Any]:
    return tomllib.loads((ROOT / "pyproject.toml").read_text())["tool"]["importlinter"]  # type: ignore[no-any-return]


def layer_contracts() -> list[tuple[str, list[list[str]]]]:
    """(name, layers top first, each the modules it holds, container prefix included) of every layers contract."""
    out = []
    for contract in config()["contracts"]:
        if contract["type"] != "layers":
            continue
        prefixes = contract.get("containers") or [""]
        stack = [[f"{prefix}.{m.strip()}" if prefix else m.strip() for prefix in prefixes
                  for m in re.split(r"[|:]", layer)] for layer in contract["layers"]]
        out.append((contract["name"], stack))
    return out


def group_of(module: str, groups: list[str]) -> str | None:
    """The longest group that is ``module`` or contains it."""
    found = [g for g in groups if module == g or module.startswith(g + ".")]
    return max(found, key=len) if found else None


def edges(graph: grimp.ImportGraph, stack: list[list[str]]) -> Counter[tuple[str, str]]:
    """Imports between the layers' groups: (importer, imported) -> number of module-level imports."""
    groups = [g for layer in stack for g in layer]
    counts: Counter[tuple[str, str]] = Counter()
    for importer in graph.modules:
        a = group_of(importer, groups)
        for imported in graph.find_modules_directly_imported_by(importer):
            b = group_of(imported, groups)
            if a is not None and b is not None and a != b:
                counts[(a, b)] += 1
    return counts


def mermaid() -> str:
    """One flowchart per layers contract: the layers as boxes, top first, and the imports between them."""
    graph = grimp.build_graph(*config()["root_packages"], exclude_type_checking_imports=False)
    return "\n\n".join(_flowchart(name, stack, edges(graph, stack)) for name, stack in layer_contracts())


def _flowchart(name: str, stack: list[list[str]], counts: Counter[tuple[str, str]]) -> str:
    node = {g: g.replace(".", "_") for layer in stack for g in layer}
    lines = [f"**{name}** (an arrow is an import; its number, how many modules import across it)", "",
             "```mermaid", "flowchart TD"]
    for i, layer in enumerate(stack, 1):
        lines.append(f'  subgraph layer{i} ["layer {i}"]')
        lines += [f'    {node[g]}["{g.replace(".", "/")}"]' for g in layer]
        lines.append("  end")
    for (a, b), n in sorted(counts.items()):
        lines.append(f"  {node[a]} -->|{n}| {node[b]}")
    lines.append("```")
    return "\n".join(lines)


def document_with(diagram: str, text: str) -> str:
    start, end = text.index(BEGIN) + len(BEGIN), text.index(END)
    return text[:start] + "\n" + diagram + "\n" + text[end:]


def main(argv: list[str] | None = None) -> int:
    p = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    p.add_argument("--write", action="store_true", help="write the diagram into docs/ARCHITECTURE.md")
    args = p.parse_args(argv)
    diagram = mermaid()
    if args.write:
        DOC.write_text(document_with(diagram, DOC.read_text()))
    else:
        print(diagram)
    return 0


if __name__ == "__main__":
    sys.exit(main())
