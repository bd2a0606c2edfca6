"""The write paths of the service, each run to its end in a child process (``python -m
tests.service.crash.writers <path> <home> <args...>``) through the same use cases the service calls; the test
sets ``FPCA_CRASH_AT`` so that the child SIGKILLs itself at one named step (``service.faults``).

    version <home> <kernel file>...   each file stored as the next version of ``default`` (KernelSets)
    dataset <home> <recording>...     one upload of these recordings (Datasets.add: checked, blobs, the row)
    ingest  <home> <frames file>      trial t1 in two batches and a third with its end (complete); trial t2
                                      in one, ended incomplete; then the dataset sealed (IngestStore, as the
                                      recorder writes them)
    mirror  <home> <kernel file> <n>  the kernel set copied as ``default@<n>``, as a mirror copies the primary's
                                      version (Replicator.copy, with the primary's replies given, not fetched)

Not a test module: the children import it.
"""

from __future__ import annotations

import sys
import tempfile
from pathlib import Path
from typing import Any

import numpy as np

from fpca.kernel_set import KernelSet
from service.core.events import Events
from service.core.kernel_sets import KernelSets
from service.core.models import Models
from service.store import Store

INGEST_DATASET = "lab"
#: how ``ingest`` cuts the frames of t1 into its batches (the rest of the frames are t2's one batch)
T1_BATCHES = (0, 12, 25, 40)


def kernel_sets(home: str) -> KernelSets:
    return KernelSets(Store(home), Models(), Events())


def write_versions(home: str, files: list[str]) -> None:
    sets = kernel_sets(home)
    for f in files:
        ks = KernelSet.from_bytes(Path(f).read_bytes(), source=f)
        sets.store_version("default", ks.to_bytes(), ks.digest, ks.summary(), {"dataset": f"crash test {f}"})


def write_dataset(home: str, files: list[str]) -> None:
    from service.core.datasets import Datasets
    from service.dataset_files import UploadFolder
    from service.settings import Settings

    settings = Settings(home=Path(home))
    with UploadFolder(settings) as folder:
        for f in files:
            with open(f, "rb") as source:
                folder.add(Path(f).name, source)
        print(Datasets(settings, kernel_sets(home).store).add(folder).id, flush=True)


def ingest_start(n_dof: int) -> dict[str, Any]:
    """The start document of the ingest trials (as the recorder stores it)."""
    return {"dof_names": [f"j{i}" for i in range(n_dof)], "units": ["rad"] * n_dof, "frame_rate": 30.0,
            "label": "normal"}


def write_ingest(home: str, frames_file: str) -> None:
    from service.ingest.storage import Batch, IngestStore

    frames = np.load(frames_file)
    storage = IngestStore(Store(home))
    start = ingest_start(frames.shape[1])
    storage.begin_trial(INGEST_DATASET, "t1", start)
    for a, b in zip(T1_BATCHES[:-2], T1_BATCHES[1:-1], strict=True):
        storage.append([Batch(INGEST_DATASET, "t1", a, frames[a:b])])
    a, b = T1_BATCHES[-2:]  # the last batch comes with the end message
    storage.end_trial(INGEST_DATASET, "t1", "complete", last=[Batch(INGEST_DATASET, "t1", a, frames[a:b])])
    storage.begin_trial(INGEST_DATASET, "t2", start)
    storage.append([Batch(INGEST_DATASET, "t2", 0, frames[T1_BATCHES[-1]:])])
    storage.end_trial(INGEST_DATASET, "t2", "incomplete", reason="the publisher stopped")
    storage.seal(INGEST_DATASET)


def write_mirror_copy(home: str, kernel_file: str, version: int) -> None:
    from service.schemas import KernelSetVersionOut
    from service.zenoh.replication import Replicator, Wanted

    data = Path(kernel_file).read_bytes()
    ks = KernelSet.from_bytes(data, source=kernel_file)
    with tempfile.TemporaryDirectory() as primary_home:  # the primary's description of its version
        primary = kernel_sets(primary_home)
        primary.create("default", ks, {"dataset": "on the primary"})
        meta = primary.show("default", 1).model_copy(update={"version": version})
        primary.store.close()

    class GivenReplies(Replicator):
        """The primary's signed replies, as given (the network part is tested in tests/service/zenoh/)."""

        def _metadata(self, wanted: Wanted) -> KernelSetVersionOut:
            return meta

        def _fetch_kernel_set(self, digest: str) -> tuple[KernelSet, bytes]:
            return ks, data

    copier = GivenReplies(kernel_sets(home), None, None)  # type: ignore[arg-type]  # never reaches Zenoh here
    print(copier.copy(Wanted("default", version, ks.digest, "primary")), flush=True)


def main(argv: list[str]) -> None:
    path, home, *args = argv
    if path == "version":
        write_versions(home, args)
    elif path == "dataset":
        write_dataset(home, args)
    elif path == "ingest":
        write_ingest(home, args[0])
    elif path == "mirror":
        write_mirror_copy(home, args[0], int(args[1]))
    else:
        raise SystemExit(f"unknown write path {path!r}")


if __name__ == "__main__":
    main(sys.argv[1:])
