"""``fpca fda``: functional PCA of the curves in one CSV file (first column time, one column per curve)."""

from __future__ import annotations

import argparse
import json
from dataclasses import dataclass
from pathlib import Path

from fpca.errors import FpcaError, InputError
from service.cli.options import non_negative, positive


@dataclass(frozen=True)
class FdaOptions:
    csv: Path
    domain: tuple[float, float]
    n_basis: int
    components: int
    order: int = 4
    lam: float | None = None
    gcv: bool = False
    grid: int = 101
    json: bool = False

    @classmethod
    def from_args(cls, ns: argparse.Namespace) -> FdaOptions:
        if ns.lam is not None and ns.gcv:
            raise InputError("give either --lam or --gcv, not both")
        return cls(csv=resolve_csv(ns.csv, ns.data), domain=(ns.domain[0], ns.domain[1]),
                   n_basis=positive(ns.n_basis, "--n-basis"),
                   components=positive(ns.components, "--components"), order=positive(ns.order, "--order"),
                   lam=None if ns.lam is None else non_negative(ns.lam, "--lam"), gcv=ns.gcv or ns.lam is None,
                   grid=positive(ns.grid, "--grid"), json=ns.json)


def resolve_csv(given: str, data: str | None) -> Path:
    """The file as given, else the same path under the data root (``fda/pinch_N.csv`` from anywhere)."""
    path = Path(given)
    if path.exists() or path.is_absolute():
        return path
    from fpca.datasets.location import data_root

    try:
        under_root = data_root(data) / path
    except FpcaError:
        return path
    return under_root if under_root.exists() else path


def register(sub: argparse._SubParsersAction[argparse.ArgumentParser]) -> None:
    f = sub.add_parser("fda", help="FPCA of curves in a CSV (first column time, one column per curve)")
    f.add_argument("csv", help="curves CSV; a path relative to the data root works too (fda/pinch_N.csv)")
    f.add_argument("--domain", nargs=2, type=float, required=True, metavar=("A", "B"),
                   help="the curves' time domain: first and last time (units of the CSV's time column)")
    f.add_argument("--n-basis", type=int, required=True, help="B-spline basis functions")
    f.add_argument("--order", type=int, default=4, help="B-spline order (default 4: cubic)")
    f.add_argument("--lam", type=float, help="roughness penalty lambda (default: chosen by GCV)")
    f.add_argument("--gcv", action="store_true", help="choose lambda by GCV (the default without --lam)")
    f.add_argument("--components", type=int, required=True, help="functional principal components to keep")
    f.add_argument("--grid", type=int, default=101, help="points of the output grid, ends included")
    f.add_argument("--data", help="data root to resolve a relative CSV path in (default: $FPCA_DATA, ...)")
    f.add_argument("--json", action="store_true", help="machine-readable output (harmonics, scores, eigenvalues)")
    f.set_defaults(run=lambda ns: run(FdaOptions.from_args(ns)))


def run(opts: FdaOptions) -> int:
    from fpca.fda_report import fda_report

    result = fda_report(opts.csv, domain=opts.domain, n_basis=opts.n_basis, order=opts.order, lam=opts.lam,
                        gcv=opts.gcv, components=opts.components, grid=opts.grid)
    if opts.json:
        print(json.dumps(result))
    else:
        ratios = ", ".join(f"{100 * r:.2f}%" for r in result["explained_variance_ratio"])
        print(f"{opts.csv}: {len(result['scores'])} curves, lambda {result['lam']:.4g}; explained variance {ratios}")
    return 0
