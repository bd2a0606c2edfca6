"""Kernel sets: list, versions, show, download, the build's recording; plan and classify against a version."""

from __future__ import annotations

import asyncio
from typing import Annotated

from fastapi import APIRouter, Depends, Path, Request
from fastapi.responses import Response

from service.api.deps import ServiceDep, json_body, require_token
from service.api.errors import ERROR_RESPONSES
from service.handlers import Service
from service.schemas import (
    NAME_PATTERN,
    ClassifyResultOut,
    JobAccepted,
    JobRef,
    KernelSetList,
    KernelSetVersionOut,
    PlanResultOut,
    VersionList,
)

router = APIRouter(prefix="/v1/kernel-sets", tags=["kernel sets"])
NameArg = Annotated[str, Path(pattern=NAME_PATTERN, description="kernel set name")]
VersionArg = Annotated[str, Path(pattern=r"^([0-9]{1,9}|latest)$", description="a version number or `latest`")]
JSON = "application/json"


def _body(model: str) -> dict[str, object]:
    return {"requestBody": {"required": True, "content": {JSON: {"schema": {"$ref": f"#/components/schemas/{model}"}}}}}


@router.get("", response_model=KernelSetList, summary="every kernel set and its latest version")
def list_kernel_sets(svc: ServiceDep) -> KernelSetList:
    return svc.list_kernel_sets()


@router.get("/{name}/versions", response_model=VersionList, responses={404: ERROR_RESPONSES[404]})
def versions(name: NameArg, svc: ServiceDep) -> VersionList:
    return svc.versions(name)


@router.get("/{name}/versions/{version}", response_model=KernelSetVersionOut,
            responses={404: ERROR_RESPONSES[404]}, summary="a version: digest, classes, DOF, provenance, report")
def show(name: NameArg, version: VersionArg, svc: ServiceDep) -> KernelSetVersionOut:
    return svc.show(name, version)


@router.get("/{name}/versions/{version}/kernel-set.npz", response_class=Response,
            responses={200: {"content": {"application/octet-stream": {}}}, 404: ERROR_RESPONSES[404]},
            summary="the kernel set file (fpca.kernel_set.KernelSet.from_bytes reads it)")
def download(name: NameArg, version: VersionArg, svc: ServiceDep) -> Response:
    row, data = svc.kernel_set_bytes(name, version)
    return Response(data, media_type="application/octet-stream", headers={
        "Content-Disposition": f'attachment; filename="{row.name}-{row.version}.npz"', "X-Fpca-Digest": row.digest})


@router.get("/{name}/versions/{version}/analysis.rrd", response_class=Response,
            responses={200: {"content": {"application/octet-stream": {}}}, 404: ERROR_RESPONSES[404]},
            summary="the build's Rerun recording (attached when the report is done)")
def analysis_recording(name: NameArg, version: VersionArg,
                       svc: ServiceDep) -> Response:
    return Response(svc.artifact_bytes(name, version, "analysis.rrd"), media_type="application/octet-stream")


@router.post("/{name}/versions/{version}/plan", response_class=Response, openapi_extra=_body("PlanRequestIn"),
             responses={200: {"model": PlanResultOut, "description": "the plan"}, 400: ERROR_RESPONSES[400],
                        404: ERROR_RESPONSES[404], 413: ERROR_RESPONSES[413], 422: ERROR_RESPONSES[422]},
             summary="plan a humanlike trajectory")
async def plan(request: Request, name: NameArg, version: VersionArg) -> Response:
    svc: Service = request.app.state.service
    body = await json_body(request)
    data = await asyncio.wrap_future(svc.on_lane(svc.plan, name, version, body))
    return Response(data, media_type=JSON)


@router.post("/{name}/versions/{version}/classify", response_model=ClassifyResultOut,
             openapi_extra=_body("ClassifyRequestIn"),
             responses={400: ERROR_RESPONSES[400], 404: ERROR_RESPONSES[404], 413: ERROR_RESPONSES[413],
                        422: ERROR_RESPONSES[422]}, summary="the class of one trial")
async def classify(request: Request, name: NameArg, version: VersionArg) -> Response:
    svc: Service = request.app.state.service
    body = await json_body(request)
    result = await asyncio.wrap_future(svc.on_lane(svc.classify, name, version, body))
    return Response(result.model_dump_json(by_alias=True), media_type=JSON)


@router.post("/{name}/builds", status_code=202, response_model=JobAccepted, openapi_extra=_body("BuildRequestIn"),
             dependencies=[Depends(require_token)],
             responses={k: ERROR_RESPONSES[k] for k in (400, 401, 403, 404, 409, 413, 422)},
             summary="build a new version from a dataset (a job)")
async def build(request: Request, name: NameArg) -> Response:
    svc: Service = request.app.state.service
    job = svc.submit_build(name, await json_body(request))
    url = f"/v1/jobs/{job.id}"
    body = JobAccepted(job=JobRef(id=job.id, url=url))
    return Response(body.model_dump_json(), status_code=202, media_type=JSON, headers={"Location": url})
