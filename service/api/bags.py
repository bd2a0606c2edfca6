"""MCAP bags over HTTP (:mod:`service.ros2.bags`): a stored trial as ``sensor_msgs/msg/JointState`` messages, and a
plan as its ``trajectory_msgs/msg/JointTrajectory`` with its frames as JointState; Foxglove, PlotJuggler and
``ros2 bag`` open them, and ``fpca analyze`` reads a trial's bag back as a recording."""

from __future__ import annotations

import asyncio
from typing import Annotated

import orjson
from fastapi import APIRouter, Query, Request
from fastapi.responses import Response
from starlette.concurrency import run_in_threadpool

from service.api.deps import ServiceDep, json_body, may_write, service
from service.api.errors import ERROR_RESPONSES
from service.api.ingest import DatasetArg, TrialArg
from service.api.kernel_sets import NameArg, VersionArg
from service.core.errors import invalid
from service.ros2 import bags

router = APIRouter(tags=["bags"])
MCAP = "application/octet-stream"
_MCAP_RESPONSE = {"content": {MCAP: {}}, "description": "an MCAP file (profile ros2: ros2msg schemas, CDR)"}


@router.get("/v1/datasets/{dataset}/trials/{trial}/trial.mcap", response_class=Response,
            responses={200: _MCAP_RESPONSE, 404: ERROR_RESPONSES[404], 422: ERROR_RESPONSES[422]},
            summary="a stored trial as an MCAP bag of sensor_msgs/msg/JointState on /joint_states")
def trial_bag(dataset: DatasetArg, trial: TrialArg, svc: ServiceDep) -> Response:
    row, frames = svc.ingest.stored_trial(dataset, trial)
    start = row.start
    data = bags.trial_bag(start["dof_names"], frames, start["frame_rate"], units=start["units"],
                          skeleton=start.get("skeleton"))
    return Response(data, media_type=MCAP,
                    headers={"Content-Disposition": f'attachment; filename="{row.dataset}-{row.trial}.mcap"'})


@router.post("/v1/kernel-sets/{name}/versions/{version}/plan.mcap", response_class=Response,
             openapi_extra={"requestBody": {"required": True, "content": {"application/json": {"schema": {
                 "$ref": "#/components/schemas/PlanRequestIn"}}}}},
             responses={200: _MCAP_RESPONSE, **{k: ERROR_RESPONSES[k] for k in (400, 404, 413, 422)}},
             summary="plan, and answer the plan as an MCAP bag (JointTrajectory on /fpca/joint_trajectory, its "
                     "frames as JointState on /fpca/joint_states)")
async def plan_bag(request: Request, name: NameArg, version: VersionArg,
                   joint_names: Annotated[str | None, Query(max_length=20_000, description=(
                       "the robot's joint names for the kernel set's DOF, comma-separated, in its order "
                       "(default: the DOF names)"))] = None) -> Response:
    svc = service(request)
    outcome = svc.plans.answer(name, version, await json_body(request),
                               may_write=may_write(request, svc.settings.token))
    document = outcome if isinstance(outcome, bytes) else await asyncio.wrap_future(outcome)
    names = [n.strip() for n in joint_names.split(",")] if joint_names else None
    try:
        data = await run_in_threadpool(bags.plan_bag, orjson.loads(document), names)
    except ValueError as exc:
        raise invalid(str(exc), field="joint_names") from None
    return Response(data, media_type=MCAP, headers={"Content-Disposition": f'attachment; filename="{name}-plan.mcap"'})
