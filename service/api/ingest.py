"""Ingest datasets over HTTP: a trial's frames (JSON, CSV or BVH), a whole trial in one request, sealing.

``GET /v1/datasets/{dataset}`` answers for ingest datasets too (the route in :mod:`service.api.datasets`
asks the recorder when the id is no upload). The streams themselves arrive over Zenoh
(:mod:`service.ingest`).
"""

from __future__ import annotations

from typing import Annotated, Literal

from fastapi import APIRouter, Depends, Path, Query, Request
from fastapi.responses import Response
from starlette.concurrency import run_in_threadpool

from service.api.deps import ServiceDep, json_body, require_token, service
from service.api.errors import ERROR_RESPONSES
from service.core.errors import not_found, require_primary
from service.schemas import NAME_PATTERN, IngestDatasetOut, TrialFramesOut, TrialOut

router = APIRouter(prefix="/v1/datasets", tags=["ingest"])
DatasetArg = Annotated[str, Path(pattern=NAME_PATTERN, description="an ingest dataset's name (or sealed id)")]
TrialArg = Annotated[str, Path(pattern=NAME_PATTERN, description="the trial's name")]


@router.get("/{dataset}/trials/{trial}", response_model=TrialFramesOut, responses={
    200: {"content": {"text/csv": {}, "text/plain": {}}, "description": "json (default), csv, or bvh"},
    404: ERROR_RESPONSES[404], 422: ERROR_RESPONSES[422]},
    summary="a trial's frames as received: json, csv (a time column t, then one column per DOF) or bvh")
def trial(dataset: DatasetArg, trial: TrialArg, svc: ServiceDep,
          format: Literal["json", "csv", "bvh"] = Query("json", description="bvh needs a skeleton")) -> Response:
    body, media = svc.ingest.trial_document(dataset, trial, format)
    return Response(body, media_type=media)


@router.post("/{dataset}/trials", status_code=201, response_model=TrialOut, dependencies=[Depends(require_token)],
             openapi_extra={"requestBody": {"required": True, "content": {"application/json": {"schema": {
                 "$ref": "#/components/schemas/IngestTrialIn"}}}}},
             responses={k: ERROR_RESPONSES[k] for k in (400, 401, 403, 409, 413, 422)},
             summary="a whole trial in one request (the stream's start document and its frames); classified")
async def post_trial(request: Request, dataset: DatasetArg) -> Response:
    """The token first (a dependency), then the role, then the body: read (bounded), parsed and stored off the
    event loop."""
    svc = service(request)
    require_primary(svc.settings)  # trials are stored where builds run
    body = await json_body(request)
    out = await run_in_threadpool(svc.ingest.post_trial, dataset, body)
    return Response(out.model_dump_json(by_alias=True), status_code=201, media_type="application/json",
                    headers={"Location": f"/v1/datasets/{dataset}/trials/{out.trial}"})


@router.post("/{dataset}/seal", response_model=IngestDatasetOut, dependencies=[Depends(require_token)],
             responses={k: ERROR_RESPONSES[k] for k in (401, 403, 404, 409)},
             summary="freeze an ingest dataset: no new trials; content-addressed id and digest of its complete trials")
def seal(dataset: DatasetArg, svc: ServiceDep) -> IngestDatasetOut:
    require_primary(svc.settings)
    if svc.ingest.storage.dataset(dataset) is None:
        raise not_found(f"no ingest dataset {dataset!r}", field="dataset")
    return svc.ingest.seal(dataset)
