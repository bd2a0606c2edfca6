"""Kernel sets: list, versions, show, download, the build's recording; plan and classify against a version.

Plans are the hot path: :data:`PLAN_ROUTE` serves them as a plain Starlette route, ahead of the documented
FastAPI route (which describes it in the OpenAPI document and answers the same way): no dependency solving,
no response model, the plan document written as the use case returns it (bench/bench_service.py).
"""

from __future__ import annotations

import asyncio
import re
from typing import Annotated

from fastapi import APIRouter, Depends, Path, Request
from fastapi.responses import Response
from starlette.concurrency import run_in_threadpool
from starlette.routing import Route

from service.api.deps import ServiceDep, json_body, may_write, require_token, service
from service.api.errors import ERROR_RESPONSES
from service.core.errors import ServiceError
from service.schemas import (
    KERNEL_SET_NAME_PATTERN,
    ClassifyResultOut,
    JobAccepted,
    JobRef,
    KernelSetList,
    KernelSetVersionOut,
    PlanResultOut,
    VersionList,
)

router = APIRouter(prefix="/v1/kernel-sets", tags=["kernel sets"])
VERSION_PATTERN = r"^([0-9]{1,9}|latest)$"
NameArg = Annotated[str, Path(pattern=KERNEL_SET_NAME_PATTERN, description="kernel set name: lower-case letters, "
                                                                         "digits, `.`, `_`, `-`; a letter or digit "
                                                                         "first; at most 64")]
VersionArg = Annotated[str, Path(pattern=VERSION_PATTERN, description="a version number or `latest`")]
JSON = "application/json"
_PATH_PARAMS = (("name", re.compile(KERNEL_SET_NAME_PATTERN)), ("version", re.compile(VERSION_PATTERN)))


def _body(model: str) -> dict[str, object]:
    return {"requestBody": {"required": True, "content": {JSON: {"schema": {"$ref": f"#/components/schemas/{model}"}}}}}


@router.get("", response_model=KernelSetList, summary="every kernel set and its latest version")
def list_kernel_sets(svc: ServiceDep) -> KernelSetList:
    return svc.kernel_sets.list_all()


@router.get("/{name}/versions", response_model=VersionList, responses={404: ERROR_RESPONSES[404]},
            summary="every version of a kernel set, oldest first, with its digest")
def versions(name: NameArg, svc: ServiceDep) -> VersionList:
    return svc.kernel_sets.versions(name)


@router.get("/{name}/versions/{version}", response_model=KernelSetVersionOut,
            responses={404: ERROR_RESPONSES[404]}, summary="a version: digest, classes, DOF, provenance, report")
def show(name: NameArg, version: VersionArg, svc: ServiceDep) -> KernelSetVersionOut:
    return svc.kernel_sets.show(name, version)


@router.get("/{name}/versions/{version}/kernel-set.npz", response_class=Response,
            responses={200: {"content": {"application/octet-stream": {}}}, 404: ERROR_RESPONSES[404]},
            summary="the kernel set file (fpca.kernel_set.KernelSet.from_bytes reads it)")
def download(name: NameArg, version: VersionArg, svc: ServiceDep) -> Response:
    row, data = svc.kernel_sets.blob(name, version)
    return Response(data, media_type="application/octet-stream", headers={
        "Content-Disposition": f'attachment; filename="{row.name}-{row.version}.npz"', "X-Fpca-Digest": row.digest})


@router.get("/{name}/versions/{version}/analysis.rrd", response_class=Response,
            responses={200: {"content": {"application/octet-stream": {}}}, 404: ERROR_RESPONSES[404]},
            summary="the build's Rerun recording (attached when the report is done)")
def analysis_recording(name: NameArg, version: VersionArg,
                       svc: ServiceDep) -> Response:
    return Response(svc.kernel_sets.artifact(name, version, "analysis.rrd"), media_type="application/octet-stream")


@router.post("/{name}/versions/{version}/plan", response_class=Response, openapi_extra=_body("PlanRequestIn"),
             responses={200: {"model": PlanResultOut, "description": "the plan"}, 400: ERROR_RESPONSES[400],
                        404: ERROR_RESPONSES[404], 413: ERROR_RESPONSES[413], 422: ERROR_RESPONSES[422]},
             summary="plan a humanlike trajectory")
async def plan(request: Request, name: NameArg, version: VersionArg) -> Response:
    return await _plan(request, name, version)


async def _plan(request: Request, name: str, version: str) -> Response:
    """``record: true`` writes a recording to the store: it needs the token when one is configured (checked
    only then: a header lookup and a constant-time comparison)."""
    svc = service(request)
    writes = may_write(request, svc.settings.token)
    outcome = svc.plans.answer(name, version, await json_body(request), may_write=writes)
    data = outcome if isinstance(outcome, bytes) else await asyncio.wrap_future(outcome)
    return Response(data, media_type=JSON)


async def _plan_route(request: Request) -> Response:
    """``POST /v1/kernel-sets/{name}/versions/{version}/plan`` without FastAPI's per-request machinery; the path
    parameters are checked as the documented route checks them (422 naming ``path.name`` / ``path.version``)."""
    request.scope["route"] = PLAN_ROUTE  # the metrics' route label
    params = request.path_params
    for key, pattern in _PATH_PARAMS:
        if not pattern.fullmatch(params[key]):
            raise ServiceError(422, "invalid_request", f"path.{key}: String should match pattern "
                                                       f"'{pattern.pattern}'", field=f"path.{key}")
    return await _plan(request, params["name"], params["version"])


PLAN_ROUTE = Route("/v1/kernel-sets/{name}/versions/{version}/plan", _plan_route, methods=["POST"],
                   include_in_schema=False)


@router.post("/{name}/versions/{version}/classify", response_model=ClassifyResultOut,
             openapi_extra=_body("ClassifyRequestIn"),
             responses={400: ERROR_RESPONSES[400], 404: ERROR_RESPONSES[404], 413: ERROR_RESPONSES[413],
                        422: ERROR_RESPONSES[422]}, summary="the class of one trial")
async def classify(request: Request, name: NameArg, version: VersionArg) -> Response:
    svc = service(request)
    body = await json_body(request)
    result = await asyncio.wrap_future(svc.classify_lane.submit(svc.classifications.classify, name, version, body))
    return Response(result.model_dump_json(by_alias=True), media_type=JSON)


@router.post("/{name}/builds", status_code=202, response_model=JobAccepted, openapi_extra=_body("BuildRequestIn"),
             dependencies=[Depends(require_token)],
             responses={k: ERROR_RESPONSES[k] for k in (400, 401, 403, 404, 409, 413, 422)},
             summary="build a new version from a dataset (a job)")
async def build(request: Request, name: NameArg) -> Response:
    svc = service(request)
    job = await run_in_threadpool(svc.builds.submit, name, await json_body(request))  # (it lists the dataset)
    url = f"/v1/jobs/{job.id}"
    body = JobAccepted(job=JobRef(id=job.id, url=url))
    return Response(body.model_dump_json(), status_code=202, media_type=JSON, headers={"Location": url})
