"""Uploaded datasets: recordings checked to be readable, stored as content-addressed blobs, listed and shown.

An upload arrives as an :class:`~service.dataset_files.UploadFolder` (its files written to a temporary folder,
names, count and sizes checked while they were written); :meth:`Datasets.add` checks the recordings in a child
process bounded in time and memory (:func:`service.dataset_files.check_isolated`) and stores them one file at a
time. It blocks its thread for as long as the check takes: adapters call it off their event loop.
"""

from __future__ import annotations

from service.core.errors import ServiceError, not_found, require_primary
from service.dataset_files import DatasetError, UploadFolder, check_isolated
from service.faults import crash_point
from service.schemas import DatasetList, DatasetOut
from service.settings import Settings
from service.store import Store


def service_error(exc: DatasetError) -> ServiceError:
    return ServiceError(exc.status, exc.code, str(exc), field=exc.field)


class Datasets:
    def __init__(self, settings: Settings, store: Store) -> None:
        self.settings = settings
        self.store = store

    def get(self, dataset_id: str) -> DatasetOut:
        found = self.store.dataset(dataset_id)
        if found is None:
            raise not_found(f"no dataset {dataset_id!r}", field="dataset")
        return DatasetOut(**found, n_files=len(found["files"]))

    def list_all(self) -> DatasetList:
        return DatasetList(datasets=[DatasetOut(**d, n_files=len(d["files"])) for d in self.store.datasets()])

    def folder(self) -> UploadFolder:
        """A temporary folder for the files of one upload (the caller closes it)."""
        require_primary(self.settings)  # a mirror builds nothing, so a dataset uploaded there could never be used
        return UploadFolder(self.settings)

    def add(self, folder: UploadFolder) -> DatasetOut:
        """Store the recordings of ``folder`` (each checked to be a readable recording) as one dataset."""
        require_primary(self.settings)
        try:
            check_isolated(folder)
        except DatasetError as exc:
            raise service_error(exc) from None
        stored = []
        for name, path in folder.files():
            data = path.read_bytes()
            stored.append({"name": name, "size": len(data), "sha256": self.store.put_blob(data, "recording")})
            crash_point("dataset.file_stored")
        found = self.store.create_dataset(stored)
        return DatasetOut(**found, n_files=len(found["files"]))
