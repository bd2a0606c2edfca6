"""``fpca data where | verify | fetch [DATASET]``: locate the public datasets, check them, download them."""

from __future__ import annotations

import argparse
import sys
from dataclasses import dataclass
from pathlib import Path
from typing import Literal

from fpca.errors import DataNotFoundError, InputError

ALIASES = {"bandai": "bandai-namco-2", "west": "west-cyberglove"}
Action = Literal["where", "verify", "fetch"]


@dataclass(frozen=True)
class DataOptions:
    action: Action
    dataset: str | None = None  # a name of fpca.datasets.location.DATASETS (aliases resolved)
    data: Path | None = None

    @classmethod
    def from_args(cls, ns: argparse.Namespace) -> DataOptions:
        return cls(action=ns.action, dataset=None if ns.dataset is None else dataset_name(ns.dataset),
                   data=Path(ns.data) if ns.data else None)


def dataset_name(given: str) -> str:
    """The dataset's manifest name (``bandai`` and ``west`` are short for theirs); error listing the known ones."""
    from fpca.datasets.location import DATASETS

    name = ALIASES.get(given, given)
    if name not in DATASETS:
        raise InputError(f"unknown dataset {given!r}; known: {', '.join(DATASETS)} "
                         f"(or {', '.join(ALIASES)} for short)")
    return name


def register(sub: argparse._SubParsersAction[argparse.ArgumentParser]) -> None:
    g = sub.add_parser("data", help="locate, verify or fetch the public datasets")
    g.add_argument("action", choices=["where", "verify", "fetch"],
                   help="where: print the data root; verify: check every file against its SHA-256; "
                        "fetch DATASET: download it into the cache (or --data)")
    g.add_argument("dataset", nargs="?", help="bandai-namco-2 (bandai), west-cyberglove (west) or fda; "
                                              "verify: only this one (default: every dataset present)")
    g.add_argument("--data", help="data root to look in (default: $FPCA_DATA, ../shared/data, the cache); "
                                  "fetch downloads into it (default: the cache)")
    g.set_defaults(run=lambda ns: run(DataOptions.from_args(ns)))


def run(opts: DataOptions) -> int:
    if opts.action == "where":
        from fpca.datasets.location import data_root

        print(data_root(opts.data, dataset=opts.dataset))
        return 0
    if opts.action == "verify":
        return _verify(opts)
    return _fetch(opts)


def _verify(opts: DataOptions) -> int:
    """Exit status 1 when a file is missing or differs from the manifest."""
    from fpca.datasets.location import data_root, verify

    root = data_root(opts.data, dataset=opts.dataset)
    problems = verify(root, datasets=None if opts.dataset is None else [opts.dataset])
    for p in problems:
        print(f"{p.path}: {p.problem}")
    what = opts.dataset or "every dataset present"
    print(f"{what} under {root}: {len(problems)} problem(s)")
    return 1 if problems else 0


def _fetch(opts: DataOptions) -> int:
    """Download into the cache (or ``--data``), unless the data root already holds the whole dataset."""
    from fpca.datasets.location import data_root, fetch, verify

    if opts.dataset is None:
        raise InputError("name the dataset to fetch: bandai-namco-2, west-cyberglove or fda")
    try:
        root: Path | None = data_root(opts.data, dataset=opts.dataset)
    except DataNotFoundError:
        root = None
    if root is not None:
        problems = verify(root, datasets=[opts.dataset])
        if not problems:
            print(f"{opts.dataset} is already complete under {root} (every file checked against its SHA-256); "
                  "nothing to download", file=sys.stderr)
            print(root)
            return 0
        print(f"{opts.dataset} under {root}: {len(problems)} file(s) missing or different", file=sys.stderr)
    print(fetch(opts.dataset, opts.data, progress=True, log=lambda m: print(m, file=sys.stderr)))
    return 0
