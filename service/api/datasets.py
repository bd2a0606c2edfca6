"""Datasets: upload recordings (multipart, field `files`), list, show; and stored recordings by hash."""

from __future__ import annotations

from typing import Annotated

from fastapi import APIRouter, Depends, Path, Request
from fastapi.responses import Response
from starlette.datastructures import UploadFile

from service.api.deps import ServiceDep, require_token, service
from service.api.errors import ERROR_RESPONSES
from service.core.errors import ServiceError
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
    svc = service(request)
    limits = svc.settings
    declared = request.headers.get("content-length")
    if declared is not None and declared.isdigit() and int(declared) > limits.max_upload_bytes + 1024 * 1024:
        raise ServiceError(413, "too_large", f"upload of {declared} bytes; at most {limits.max_upload_bytes}",
                           field="files")
    if not request.headers.get("content-type", "").startswith("multipart/form-data"):
        raise ServiceError(422, "invalid_request", "send the recordings as multipart/form-data, field 'files'",
                           field="files")
    try:
        form = await request.form(max_files=limits.max_upload_files + 1, max_fields=100)
    except Exception as exc:  # noqa: BLE001 - starlette raises several types for bad multipart bodies
        status = 413 if "Too many" in str(exc) else 400
        raise ServiceError(status, "too_large" if status == 413 else "malformed_body",
                           f"the multipart body cannot be read: {exc}", field="files") from None
    files: list[tuple[str, bytes]] = []
    try:
        for item in form.getlist("files"):
            if not isinstance(item, UploadFile):
                raise ServiceError(422, "invalid_request", "field 'files' must hold files, not text", field="files")
            data = await item.read(limits.max_upload_file_bytes + 1)
            files.append((item.filename or "", data))
    finally:
        await form.close()
    unknown = sorted(set(form.keys()) - {"files"})
    if unknown:
        raise ServiceError(422, "invalid_request", f"unknown form field(s) {unknown}; send 'files'", field=unknown[0])
    dataset = svc.datasets.add(files)
    return Response(dataset.model_dump_json(), status_code=201, media_type="application/json",
                    headers={"Location": f"/v1/datasets/{dataset.id}"})


@router.get("/v1/datasets", response_model=DatasetList)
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
