"""Builds and their jobs: accept a build of a new version from a dataset (uploaded, ingested or server-side),
show, list and cancel jobs.

A build is refused when it is asked, not when its job runs: a kernel-set name outside
``[a-z0-9][a-z0-9._-]{0,63}`` (422, field ``name``), a dataset or motion this server does not have (404,
field ``dataset``), a style none of the dataset's recordings has (422, field ``options.styles``). Errors name the
dataset, motion, style or field as the client wrote them, never a path on the server.
"""

from __future__ import annotations

from collections.abc import Sequence
from pathlib import Path
from typing import Any

from fpca.datasets.bandai import list_bandai
from fpca.datasets.location import data_root
from fpca.datasets.recordings import label_for
from fpca.errors import DataNotFoundError, FpcaError, InputError
from service.core.errors import Document, ServiceError, invalid, not_found, parse, require_primary
from service.core.ingest import Recorder
from service.core.jobs import JobManager
from service.core.kernel_sets import check_kernel_set_name
from service.core.wire import job_out
from service.dataset_files import DatasetError, check_server_side, is_server_side, scrub_paths, server_folder
from service.schemas import BuildRequestIn, JobList, JobOut
from service.settings import Settings
from service.store import Store

UNLABELLED = "unlabelled"  # the class of an ingest trial sent without a label (service.ingest.trials)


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
        return self.shown(job_out(found))

    def list_jobs(self, limit: int = 100) -> JobList:
        return JobList(jobs=[self.shown(job_out(j)) for j in self.store.jobs(limit)])

    def shown(self, job: JobOut) -> JobOut:
        """``job`` as clients see it: an error names the store and the data root by their settings (a full disk
        while storing the result names the store's folder), never by their paths."""
        if job.error is None or "/" not in job.error.message:
            return job
        message = scrub_paths(job.error.message, [(self.settings.home, "FPCA_HOME"), (self.settings.data, "FPCA_DATA")])
        return job.model_copy(update={"error": job.error.model_copy(update={"message": message})})

    def submit(self, name: str, body: Document | BuildRequestIn) -> JobOut:
        """Queue a build of a new version of ``name``; the job's URL tells its progress."""
        require_primary(self.settings)
        check_kernel_set_name(name)
        request = parse(BuildRequestIn, body)
        styles = request.options.styles
        spec: dict[str, Any] = {"data_root": str(self.settings.data) if self.settings.data else None, "files": None}
        if is_server_side(request.dataset):
            self._check_server_side(request.dataset, request.options.motion, styles)
        elif (ingest := self.ingest.build_source(request.dataset)) is not None:
            _check_styles(styles, {row.start.get("label") or UNLABELLED for row, _ in ingest["trials"]},
                          f"ingest dataset {request.dataset!r}")
            spec["ingest"] = ingest  # an ingest dataset's complete trials (or a sealed one's)
        else:
            found = self.store.dataset(request.dataset)
            if found is None:
                raise not_found(f"no dataset {request.dataset!r}: upload recordings to /v1/datasets first, or "
                                "name a server-side one (bandai-namco-2/<motion>, west)", field="dataset")
            names = [f["name"] for f in found["files"]]
            if not any(n.lower().endswith(".mat") for n in names):  # (a .mat file's classes are in the file)
                _check_styles(styles, {label_for(Path(n), Path(".")) for n in names},
                              f"dataset {request.dataset!r}")
            spec["files"] = [{**f, "path": str(self.store.blob_path(f["sha256"]))} for f in found["files"]]
        if self.jobs is None:
            raise ServiceError(503, "unavailable", "builds are not available in this process")
        return self.jobs.submit(name, request, spec)

    def _check_server_side(self, dataset: str, motion: str, styles: Sequence[str] | None) -> None:
        """The server-side dataset exists here, with that motion and those styles (404 / 422 otherwise)."""
        sub = dataset.partition("/")[2] or motion
        try:
            check_server_side(dataset, sub)
        except DatasetError as exc:
            raise ServiceError(exc.status, exc.code, str(exc), field=exc.field) from None
        folder = server_folder(dataset)
        try:
            root = data_root(self.settings.data, dataset=folder)
        except FpcaError:
            raise not_found(f"server-side dataset {dataset!r} is not on this server (no {folder} folder under its "
                            "data root, FPCA_DATA)", field="dataset") from None
        if folder != "bandai-namco-2":
            from fpca.io.west_mat import WEST_OBJECTS

            _check_styles(styles, set(WEST_OBJECTS), f"server-side dataset {dataset!r}")
            return
        try:
            files = list_bandai(root, sub, None)
        except DataNotFoundError:
            raise not_found(f"server-side dataset {dataset!r} has no motion {sub!r}", field="dataset") from None
        except InputError as exc:
            raise invalid(f"server-side dataset {dataset!r}: {exc.reason}", field="dataset") from None
        if not files:
            raise not_found(f"server-side dataset {dataset!r} has no recordings of {sub!r}", field="dataset")
        _check_styles(styles, {f.style for f in files}, f"{folder}/{sub}")

    def cancel(self, job_id: str) -> JobOut:
        if self.jobs is None:
            raise not_found(f"no job {job_id!r}", field="job")
        return self.shown(self.jobs.cancel(job_id))


def _check_styles(styles: Sequence[str] | None, known: set[str], what: str) -> None:
    """422 naming ``options.styles`` when a style asked for is not among the dataset's classes."""
    unknown = sorted(set(styles or ()) - known)
    if unknown:
        raise invalid(f"{what} has no recordings of style(s) {unknown} (it has {sorted(known)})",
                      field="options.styles")
