"""Liveness, readiness and Prometheus metrics."""

from __future__ import annotations

from fastapi import APIRouter, Request
from fastapi.responses import Response

import fpca
from service.api.deps import ServiceDep, service
from service.metrics import MEDIA_TYPE
from service.schemas import Health, Ready

router = APIRouter(tags=["health"])


@router.get("/v1/health", response_model=Health, summary="liveness")
async def health(svc: ServiceDep) -> Health:  # async: no thread-pool hop for the cheapest call
    return Health(status="ok", version=fpca.__version__, node=svc.settings.node_id)


@router.get("/v1/ready", response_model=Ready, summary="readiness: the store is open and Zenoh is up",
            responses={503: {"model": Ready, "description": "not ready"}})
def ready(svc: ServiceDep) -> Response:
    problems = []
    try:
        svc.store.names()
        store_ok = True
    except Exception as exc:  # noqa: BLE001 - readiness reports, never raises
        store_ok = False
        problems.append(f"store: {exc}")
    problems += [f"store check: {p}" for p in svc.status.store_problems]  # corrupt versions refused, others served
    zenoh_ok = svc.status.zenoh_up or not svc.settings.zenoh_enabled
    if not zenoh_ok:
        problems.append("zenoh session is not open")
    body = Ready(ready=store_ok and zenoh_ok, store=store_ok, zenoh=zenoh_ok, role=svc.settings.role,
                 detail="; ".join(problems))
    return Response(body.model_dump_json(), status_code=200 if body.ready else 503, media_type="application/json")


@router.get("/metrics", summary="Prometheus metrics", response_class=Response,
            responses={200: {"content": {"text/plain": {}}, "description": "Prometheus text format"}})
def metrics(request: Request) -> Response:
    return Response(request.app.state.metrics.render(service(request).store), media_type=MEDIA_TYPE)
