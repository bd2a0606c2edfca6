"""Datasets: upload recordings (multipart, field `files`), list, show; and stored recordings by hash."""

from __future__ import annotations

from typing import Annotated

from fastapi import APIRouter, Depends, Path, Request
from fastapi.responses import Response
from starlette.concurrency import run_in_threadpool
from starlette.datastructures import UploadFile

from service.api.deps import ServiceDep, require_token, service
from service.api.errors import ERROR_RESPONSES
from service.core.datasets import service_error
from service.core.errors import ServiceError
from service.dataset_files import DatasetError, UploadFolder
from service.schemas import DatasetList, DatasetOut, IngestDatasetOut
from service.store import StoreError

router = APIRouter(tags=["datasets"])
UPLOAD_BODY = {"requestBody": {"required": True, "content": {"multipart/form-data": {"schema": {
    "type": "object", "required": ["files"],
    "properties": {"files": {"type": "array", "items": {"type": "string", "format": "binary"}}}}}}}}


@router.post("/v1/datasets", status_code=201, response_model=DatasetOut, openapi_extra=UPLOAD_BODY,
             dependencies=[Depends(require_token)],
             responses={k: ERROR_RESPONSES[k] for k in (400, 401, 403, 413, 422)},
             summary="upload recordings (.bvh, .bvh.gz, glove .csv, .mat) as one dataset")
async def upload(request: Request) -> Response:
    """The token is checked before the body is read (a dependency), the body is bounded while it arrives
    (:class:`service.api.limits.BodyLimit`), its files are written to a temporary folder off the event loop
    (names, count and sizes checked as they are written), and the recordings are checked in a child process
    bounded in time and memory (:meth:`service.core.datasets.Datasets.add`), off the event loop too."""
    svc = service(request)
    limits = svc.settings
    if not request.headers.get("content-type", "").startswith("multipart/form-data"):
        raise ServiceError(422, "invalid_request", "send the recordings as multipart/form-data, field 'files'",
                           field="files")
    folder = svc.datasets.folder()  # (a mirror refuses before the body is read)
    try:
        try:
            form = await request.form(max_files=limits.max_upload_files + 1, max_fields=100)
        except ServiceError:
            raise
        except Exception as exc:  # noqa: BLE001 - starlette raises several types for bad multipart bodies
            status = 413 if "Too many" in str(exc) else 400
            raise ServiceError(status, "too_large" if status == 413 else "malformed_body",
                               f"the multipart body cannot be read: {exc}", field="files") from None
        try:
            unknown = sorted(set(form.keys()) - {"files"})
            if unknown:
                raise ServiceError(422, "invalid_request", f"unknown form field(s) {unknown}; send 'files'",
                                   field=unknown[0])
            items = form.getlist("files")
            if not all(isinstance(item, UploadFile) for item in items):
                raise ServiceError(422, "invalid_request", "field 'files' must hold files, not text", field="files")
            await run_in_threadpool(_write, folder, [item for item in items if isinstance(item, UploadFile)])
        finally:
            await form.close()
        dataset = await run_in_threadpool(svc.datasets.add, folder)
    finally:
        await run_in_threadpool(folder.close)
    return Response(dataset.model_dump_json(), status_code=201, media_type="application/json",
                    headers={"Location": f"/v1/datasets/{dataset.id}"})


def _write(folder: UploadFolder, items: list[UploadFile]) -> None:
    """Each uploaded file into ``folder`` (checked as it is written), its spooled copy closed at once."""
    try:
        for item in items:
            try:
                folder.add(item.filename or "", item.file)
            finally:
                item.file.close()
    except DatasetError as exc:
        raise service_error(exc) from None


@router.get("/v1/datasets", response_model=DatasetList, summary="uploaded datasets and their files")
def list_datasets(svc: ServiceDep) -> DatasetList:
    return svc.datasets.list_all()


@router.get("/v1/datasets/{dataset_id}", response_model=DatasetOut | IngestDatasetOut,
            responses={404: ERROR_RESPONSES[404]}, summary="an uploaded dataset, or an ingest dataset (its trials)")
def dataset(dataset_id: Annotated[str, Path(pattern=r"^[A-Za-z0-9._-]{1,100}$")],
            svc: ServiceDep) -> DatasetOut | IngestDatasetOut:
    found = None if svc.store.dataset(dataset_id) is not None else svc.ingest.dataset_out(dataset_id)
    return found if found is not None else svc.datasets.get(dataset_id)


@router.get("/v1/recordings/{sha}", response_class=Response, responses={
    200: {"content": {"application/octet-stream": {}}}, 404: ERROR_RESPONSES[404]},
    summary="a stored Rerun recording (of a plan asked with record: true)")
def recording(sha: Annotated[str, Path(pattern=r"^[0-9a-f]{64}$")], svc: ServiceDep) -> Response:
    try:
        data = svc.store.get_blob(sha)
    except StoreError:
        raise ServiceError(404, "not_found", f"no recording {sha[:12]}", field="sha") from None
    return Response(data, media_type="application/octet-stream")
