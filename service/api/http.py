"""The FastAPI application of the HTTP API: routers, error handlers, metrics middleware and the OpenAPI
document, around a lifespan that provides ``app.state.service`` (:mod:`service.app`)."""

from __future__ import annotations

from collections.abc import Callable
from contextlib import AbstractAsyncContextManager
from typing import Any

from fastapi import FastAPI
from fastapi.openapi.utils import get_openapi

import fpca
from service.api import bags, datasets, errors, health, ingest, jobs, kernel_sets
from service.api.docs import add_examples, install_docs
from service.api.limits import BodyLimit
from service.api.links import add_links
from service.api.metrics import MetricsMiddleware
from service.metrics import Metrics
from service.schemas import BuildRequestIn, ClassifyRequestIn, IngestTrialIn, PlanRequestIn

Lifespan = Callable[[FastAPI], AbstractAsyncContextManager[None]]
BODY_MODELS = (PlanRequestIn, ClassifyRequestIn, BuildRequestIn, IngestTrialIn)


def http_app(lifespan: Lifespan, metrics: Metrics) -> FastAPI:
    """The HTTP API as an ASGI app; ``lifespan`` sets ``app.state.service`` while the app runs."""
    app = FastAPI(title="fpca motion kernels", version=fpca.__version__, lifespan=lifespan, docs_url=None,
                  redoc_url=None,
                  description="Humanlike motion kernels as a service: versioned kernel sets, build jobs, plans and "
                              "classification. The same operations are on Zenoh (`fpca/v1/...`).")
    errors.install(app)
    install_docs(app)  # /docs and /redoc from local assets: they work without internet
    app.router.routes.append(kernel_sets.PLAN_ROUTE)  # the hot path first (its documented twin follows)
    for module in (health, kernel_sets, jobs, datasets, ingest, bags):
        app.include_router(module.router)
    app.state.metrics = metrics
    app.add_middleware(BodyLimit)  # bodies counted while they arrive (inside the metrics: 413s are counted)
    app.add_middleware(MetricsMiddleware, metrics=metrics)
    app.openapi = lambda: _openapi(app)  # type: ignore[method-assign]
    return app


def _openapi(app: FastAPI) -> dict[str, Any]:
    """FastAPI's schema plus the request bodies that routes read raw (validated strictly by the use cases)."""
    if app.openapi_schema:
        return app.openapi_schema
    schema = get_openapi(title=app.title, version=app.version, description=app.description, routes=app.routes)
    components = schema.setdefault("components", {}).setdefault("schemas", {})
    for model in BODY_MODELS:
        body = model.model_json_schema(ref_template="#/components/schemas/{model}", by_alias=True)
        for name, definition in body.pop("$defs", {}).items():
            components.setdefault(name, definition)
        components[model.__name__] = body
    add_links(schema)
    add_examples(schema)
    app.openapi_schema = schema
    return schema



