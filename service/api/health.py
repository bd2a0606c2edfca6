"""Liveness, readiness and Prometheus metrics.

Ready means the service can do what it was started to do: its store opens, Zenoh is up (when enabled), and, in
a primary that builds the ``default`` kernel set on first start, that version exists (until then ``default``
cannot be planned: 503, the detail naming the build's job and stage, or why it failed).
"""

from __future__ import annotations

import logging
from dataclasses import dataclass
from typing import Any

from fastapi import APIRouter, Request
from fastapi.responses import Response

import fpca
from service.api.deps import ServiceDep, service
from service.core.errors import ServiceError
from service.core.service import Service
from service.metrics import MEDIA_TYPE
from service.schemas import Health, Ready

log = logging.getLogger("fpca.service")
router = APIRouter(tags=["health"])
METRICS_EXAMPLE = ("# TYPE fpca_plan_solve_seconds histogram\nfpca_plan_solve_seconds_bucket{le=\"0.001\"} 40.0\n"
                   "fpca_plan_solve_seconds_count 42.0\n")


@dataclass
class DefaultBuild:
    """The ``default`` kernel set this process builds on first start (``app.state.default_build``): ``job`` its
    build, ``error`` why none could be submitted; ``done`` once the version exists."""

    name: str
    job: str | None = None
    error: str | None = None
    done: bool = False

    def on_event(self, kind: str, payload: dict[str, Any]) -> None:
        """An event listener (``Events.subscribe``): the version of ``name`` arriving makes it plannable, which
        is logged once (``kernel set 'default' is plannable: version 1, digest 3f0c9a52d1e8``)."""
        if kind == "version" and payload.get("name") == self.name and not self.done:
            self.done = True
            log_plannable(self.name, payload.get("version"), str(payload.get("digest", "")))

    def problem(self, svc: Service) -> str | None:
        """Why ``default`` cannot be planned yet, or None once its version exists."""
        if self.done or svc.store.version(self.name) is not None:
            self.done = True
            return None
        if self.error is not None:
            return f"kernel set {self.name!r} could not be built: {self.error}"
        if self.job is None:
            return f"kernel set {self.name!r} does not exist yet"
        try:
            job = svc.builds.job(self.job)  # (its error as clients see it: no server path)
        except ServiceError:
            return f"kernel set {self.name!r} does not exist yet (its build job {self.job} is gone)"
        if job.state in ("queued", "running"):
            return f"building kernel set {self.name!r} (job {job.id}: {job.state}, {job.stage}, {job.progress:.0%})"
        error = f": {job.error.message}" if job.error is not None else ""
        return f"kernel set {self.name!r} was not built: job {job.id} {job.state}{error}"


def log_plannable(name: str, version: object, digest: str) -> None:
    """The line an operator waits for: from now on plans of ``name`` are answered (and ``/v1/ready`` no longer
    waits for it)."""
    log.info("kernel set %r is plannable: version %s, digest %s", name, version, digest[:12])


@router.get("/v1/health", response_model=Health, summary="liveness")
async def health(svc: ServiceDep) -> Health:  # async: no thread-pool hop for the cheapest call
    return Health(status="ok", version=fpca.__version__, node=svc.settings.node_id)


@router.get("/v1/ready", response_model=Ready,
            summary="readiness: the store is open, Zenoh is up, and the default kernel set can be planned",
            responses={503: {"model": Ready, "description": "not ready"}})
def ready(request: Request, svc: ServiceDep) -> Response:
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
    pending: DefaultBuild | None = getattr(request.app.state, "default_build", None)
    default = pending.problem(svc) if pending is not None and store_ok else None
    if default is not None:
        problems.append(default)
    body = Ready(ready=store_ok and zenoh_ok and default is None, store=store_ok, zenoh=zenoh_ok,
                 role=svc.settings.role, detail="; ".join(problems))
    return Response(body.model_dump_json(), status_code=200 if body.ready else 503, media_type="application/json")


@router.get("/metrics", summary="counters and histograms in the Prometheus text format", response_class=Response,
            responses={200: {"content": {"text/plain": {"example": METRICS_EXAMPLE}},
                             "description": "Prometheus text format"}})
def metrics(request: Request) -> Response:
    return Response(request.app.state.metrics.render(service(request).store), media_type=MEDIA_TYPE)
