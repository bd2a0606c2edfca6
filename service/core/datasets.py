"""Uploaded datasets: recordings checked to be readable, stored as content-addressed blobs, listed and shown."""

from __future__ import annotations

from service.core.errors import ServiceError, not_found, require_primary
from service.dataset_files import DatasetError, check_upload
from service.schemas import DatasetList, DatasetOut
from service.settings import Settings
from service.store import Store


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

    def add(self, files: list[tuple[str, bytes]]) -> DatasetOut:
        """Store uploaded recordings ``(file name, bytes)`` (each checked to be a readable recording) as one
        dataset."""
        require_primary(self.settings)  # a mirror builds nothing, so a dataset uploaded there could never be used
        try:
            records = check_upload(files, self.settings)
        except DatasetError as exc:
            raise ServiceError(exc.status, exc.code, str(exc), field=exc.field) from None
        stored = [{"name": name, "size": len(data), "sha256": self.store.put_blob(data, "recording")}
                  for name, data in records]
        found = self.store.create_dataset(stored)
        return DatasetOut(**found, n_files=len(found["files"]))
