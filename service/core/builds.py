"""Builds and their jobs: accept a build of a new version from a dataset (uploaded, ingested or server-side),
show, list and cancel jobs."""

from __future__ import annotations

from typing import Any

from fpca.datasets.location import data_root
from fpca.errors import FpcaError
from service.core.errors import Document, ServiceError, invalid, not_found, parse, require_primary
from service.core.ingest import Recorder
from service.core.jobs import JobManager
from service.core.wire import job_out
from service.dataset_files import DatasetError, check_server_side, is_server_side
from service.schemas import NAME_RE, BuildRequestIn, JobList, JobOut
from service.settings import Settings
from service.store import Store


class Builds:
    """``jobs`` is None in a process without build workers (then a build is a 503)."""

    def __init__(self, settings: Settings, store: Store, jobs: JobManager | None, ingest: Recorder) -> None:
        self.settings = settings
        self.store = store
        self.jobs = jobs
        self.ingest = ingest

    def job(self, job_id: str) -> JobOut:
        found = self.store.job(job_id)
        if found is None:
            raise not_found(f"no job {job_id!r}", field="job")
        return job_out(found)

    def list_jobs(self, limit: int = 100) -> JobList:
        return JobList(jobs=[job_out(j) for j in self.store.jobs(limit)])

    def submit(self, name: str, body: Document | BuildRequestIn) -> JobOut:
        """Queue a build of a new version of ``name``; the job's URL tells its progress."""
        require_primary(self.settings)
        if not NAME_RE.match(name):
            raise invalid(f"kernel set names match [A-Za-z0-9._-]+, got {name!r}", field="name")
        request = parse(BuildRequestIn, body)
        spec: dict[str, Any] = {"data_root": str(self.settings.data) if self.settings.data else None, "files": None}
        if is_server_side(request.dataset):
            self._check_server_side(request.dataset)
        elif (ingest := self.ingest.build_source(request.dataset)) is not None:
            spec["ingest"] = ingest  # an ingest dataset's complete trials (or a sealed one's)
        else:
            found = self.store.dataset(request.dataset)
            if found is None:
                raise not_found(f"no dataset {request.dataset!r}: upload recordings to /v1/datasets first, or "
                                "name a server-side one (bandai-namco-2/<motion>, west)", field="dataset")
            spec["files"] = [{**f, "path": str(self.store.blob_path(f["sha256"]))} for f in found["files"]]
        if self.jobs is None:
            raise ServiceError(503, "unavailable", "builds are not available in this process")
        return self.jobs.submit(name, request, spec)

    def _check_server_side(self, dataset: str) -> None:
        try:
            check_server_side(dataset)
        except DatasetError as exc:
            raise ServiceError(exc.status, exc.code, str(exc), field=exc.field) from None
        folder = "west-cyberglove" if dataset.startswith("west") else "bandai-namco-2"
        try:
            data_root(self.settings.data, dataset=folder)
        except FpcaError as exc:
            raise not_found(f"server-side dataset {dataset!r} is not on this server: {exc}", field="dataset") from None

    def cancel(self, job_id: str) -> JobOut:
        if self.jobs is None:
            raise not_found(f"no job {job_id!r}", field="job")
        return self.jobs.cancel(job_id)
