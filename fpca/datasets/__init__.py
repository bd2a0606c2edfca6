"""The public datasets: where they are (:mod:`~fpca.datasets.location`: find, verify, fetch into a cache)
and their loaders (:mod:`~fpca.datasets.bandai`, :mod:`~fpca.datasets.west`)."""

from fpca.datasets.bandai import list_bandai, load_bandai
from fpca.datasets.location import DATASETS, ChecksumError, data_root, fetch, verify
from fpca.datasets.west import load_west, load_west_by_subject

__all__ = [
    "DATASETS",
    "ChecksumError",
    "data_root",
    "fetch",
    "list_bandai",
    "load_bandai",
    "load_west",
    "load_west_by_subject",
    "verify",
]
