"""The app factory: settings -> store, handlers, build jobs, the Zenoh node, routers; opened and closed by the
lifespan, so a test gets a whole service from ``create_app(settings)``."""

from __future__ import annotations

import logging
import uuid
from collections.abc import AsyncIterator
from contextlib import asynccontextmanager
from typing import Any

from fastapi import FastAPI
from fastapi.openapi.utils import get_openapi

import fpca
from service.api import datasets, errors, health, ingest, jobs, kernel_sets
from service.api.metrics import Metrics, MetricsMiddleware
from service.handlers import Service
from service.schemas import BuildRequestIn, ClassifyRequestIn, PlanRequestIn
from service.settings import Settings
from service.store import Store

log = logging.getLogger("fpca.service")
BODY_MODELS = (PlanRequestIn, ClassifyRequestIn, BuildRequestIn)


def create_app(settings: Settings | None = None, *, jobs_enabled: bool = True, zenoh_enabled: bool | None = None,
               build_default: bool | None = None) -> FastAPI:
    """The whole service as an ASGI app. ``zenoh_enabled`` / ``build_default`` default to the settings."""
    settings = settings or Settings()
    if not settings.node_id:
        settings = settings.model_copy(update={"node_id": uuid.uuid4().hex[:12]})

    @asynccontextmanager
    async def lifespan(app: FastAPI) -> AsyncIterator[None]:
        store = Store(settings.home)
        problems = store.check()
        for problem in problems:
            log.error("store check: %s", problem)
        svc = Service(settings, store)
        svc.store_problems = problems
        svc.on_plan = app.state.metrics.plan_solve.observe
        app.state.service = svc
        manager = None
        node = None
        try:
            from service.live import open_live

            svc.live = open_live(settings.rerun_live)
            if jobs_enabled:
                from service.jobs import JobManager

                manager = JobManager(svc)
                interrupted = manager.start()
                if interrupted:
                    log.warning("%d job(s) of a previous run were interrupted", interrupted)
            if settings.zenoh_enabled if zenoh_enabled is None else zenoh_enabled:
                from service.zenoh_node import ZenohNode

                node = ZenohNode(svc, app.state.metrics)
                node.open()
            if (settings.build_default if build_default is None else build_default) and manager is not None:
                _build_default(svc)
            yield
        finally:
            if node is not None:
                node.close()
            if manager is not None:
                manager.close()
            if svc.live is not None:
                svc.live.close()
            svc.close()
            store.close()

    app = FastAPI(title="fpca motion kernels", version=fpca.__version__, lifespan=lifespan,
                  description="Humanlike motion kernels as a service: versioned kernel sets, build jobs, plans and "
                              "classification. The same operations are on Zenoh (`fpca/v1/...`).")
    errors.install(app)
    for module in (health, kernel_sets, jobs, datasets):
        app.include_router(module.router)
    app.include_router(ingest.router)
    app.state.metrics = Metrics()
    app.add_middleware(MetricsMiddleware, metrics=app.state.metrics)
    app.openapi = lambda: _openapi(app)  # type: ignore[method-assign]
    return app


def _build_default(svc: Service) -> None:
    """On first start (no ``default`` kernel set yet), build it from the default server-side dataset."""
    settings = svc.settings
    if svc.store.version(settings.default_kernel_set) is not None:
        return  # (a build a previous run left unfinished reads interrupted by now: build again)
    try:
        job = svc.submit_build(settings.default_kernel_set, {"dataset": settings.default_dataset})
    except Exception as exc:  # noqa: BLE001 - a missing data root must not stop the service
        log.warning("not building the default kernel set: %s", exc)
        return
    log.info("building the default kernel set from %s (job %s)", settings.default_dataset, job.id)


def _openapi(app: FastAPI) -> dict[str, Any]:
    """FastAPI's schema plus the request bodies that routes read raw (validated strictly by the handlers)."""
    if app.openapi_schema:
        return app.openapi_schema
    schema = get_openapi(title=app.title, version=app.version, description=app.description, routes=app.routes)
    components = schema.setdefault("components", {}).setdefault("schemas", {})
    for model in BODY_MODELS:
        body = model.model_json_schema(ref_template="#/components/schemas/{model}", by_alias=True)
        for name, definition in body.pop("$defs", {}).items():
            components.setdefault(name, definition)
        components[model.__name__] = body
    from service.api.links import add_links

    add_links(schema)
    app.openapi_schema = schema
    return schema
