"""Recognition results as plain text: the accuracy table and the confusion matrices.

``recognition_table`` is what ``fpca analyze`` prints and docs/results.md quotes; ``confusion_text`` renders a
protocol's summed confusion matrix (``fpca analyze`` prints the seen-class one of the fPC scores).
"""

from __future__ import annotations

from collections.abc import Mapping, Sequence

from fpca.classify.protocols import KFOLD, SEEN_CLASS, UNSEEN_CLASS, ProtocolResult

_COLUMNS = ((SEEN_CLASS, "seen class"), (UNSEEN_CLASS, "unseen class"), (KFOLD, "10-fold CV"))


def recognition_table(results: Mapping[str, ProtocolResult | Sequence[ProtocolResult]]) -> str:
    """A table: one row per method/features, columns seen class, unseen class, 10-fold CV (mean +- std %).

    Parameters
    ----------
    results : dict name -> ProtocolResult or sequence of them
        Each result goes into the column of its ``protocol``; a missing protocol shows as "-". A
        cross-validation with fewer than 10 folds is marked with its fold count.
    """
    rows = [["features / method"] + [title for _, title in _COLUMNS]]
    for name, value in results.items():
        by_protocol = {r.protocol: r for r in ([value] if isinstance(value, ProtocolResult) else value)}
        row = [name]
        for protocol, _ in _COLUMNS:
            r = by_protocol.get(protocol)
            cell = "-" if r is None else f"{100 * r.accuracy_mean:.2f} ± {100 * r.accuracy_std:.2f} %"
            if r is not None and protocol == KFOLD and r.n_splits != 10:
                cell += f" ({r.n_splits}-fold)"
            row.append(cell)
        rows.append(row)
    widths = [max(len(row[j]) for row in rows) for j in range(len(rows[0]))]
    lines = ["  ".join(cell.ljust(w) for cell, w in zip(row, widths, strict=True)).rstrip() for row in rows]
    lines.insert(1, "  ".join("-" * w for w in widths))
    return "\n".join(lines)


def confusion_text(result: ProtocolResult) -> str:
    """The summed confusion matrix with numbered classes (rows true, columns as in ``confusion``)."""
    n = len(result.classes)
    columns = "class the joined group holds" if result.protocol == UNSEEN_CLASS else "predicted class"
    head = (f"{result.protocol}: rows true class, columns {columns}; summed over {result.n_splits} splits, "
            f"{int(result.confusion.sum())} predictions")
    names = [f"{i:>2} {c}" for i, c in enumerate(result.classes)]
    name_w = max(len(s) for s in names)
    cell_w = max(3, len(str(int(result.confusion.max(initial=0)))) + 1, len(str(n - 1)) + 1)
    lines = [head, " " * name_w + "".join(f"{j:>{cell_w}}" for j in range(n)) + "   acc"]
    for i in range(n):
        row = "".join(f"{int(v):>{cell_w}}" for v in result.confusion[i])
        acc = result.per_class_accuracy[result.classes[i]]
        lines.append(f"{names[i]:<{name_w}}{row}  {100 * acc:5.1f}%")
    return "\n".join(lines)
