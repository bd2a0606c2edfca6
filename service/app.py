"""One service process as an ASGI app: :func:`create_app` builds the :class:`~service.core.service.Service` from
the settings when the app starts (the lifespan), opens the Zenoh node over the same service, builds the
``default`` kernel set on first start (``/v1/ready`` answers 503 until it exists:
:class:`service.api.health.DefaultBuild`), and closes all of it when the app stops. ``fpca serve`` runs it with
uvicorn; a test gets a whole service from ``create_app(settings)``."""

from __future__ import annotations

import logging
import uuid
from collections.abc import AsyncIterator, Callable
from contextlib import asynccontextmanager

from fastapi import FastAPI

from service.api.health import DefaultBuild, log_plannable
from service.api.http import http_app
from service.core.service import Service, build_service
from service.metrics import Metrics
from service.settings import Settings
from service.zenoh.node import ZenohNode

log = logging.getLogger("fpca.service")


def create_app(settings: Settings | None = None, *, jobs_enabled: bool = True, zenoh_enabled: bool | None = None,
               build_default: bool | None = None, on_started: Callable[[Service], None] | None = None) -> FastAPI:
    """The whole service as an ASGI app. ``zenoh_enabled`` / ``build_default`` default to the settings;
    ``on_started(service)`` runs once the service is up (``fpca serve`` prints its banner then, with the ports
    really in use)."""
    settings = settings or Settings()
    if not settings.node_id:
        settings = settings.model_copy(update={"node_id": uuid.uuid4().hex[:12]})
    zenoh_on = settings.zenoh_enabled if zenoh_enabled is None else zenoh_enabled
    if not zenoh_on and settings.zenoh_enabled:  # the settings say what runs (readiness reads them)
        settings = settings.model_copy(update={"zenoh_listen": "none"})
    metrics = Metrics()

    @asynccontextmanager
    async def lifespan(app: FastAPI) -> AsyncIterator[None]:
        svc = build_service(settings, jobs_enabled=jobs_enabled, observe_plan=metrics.plan_solve.observe)
        app.state.service = svc
        node = ros2 = None
        try:
            if zenoh_on:
                node = ZenohNode(svc, metrics)
                node.open()
            if settings.ros2:  # the ROS 2 node /fpca over rmw_zenoh (FPCA_ROS2=on; docs/ros2.md)
                from service.ros2.node import Ros2Node  # rosbags' types load only when the node runs

                ros2 = app.state.ros2 = Ros2Node(svc)
                ros2.open()
            app.state.default_build = None
            if (settings.build_default if build_default is None else build_default) and svc.jobs is not None \
                    and settings.role == "primary":
                app.state.default_build = _build_default(svc)
            if on_started is not None:
                on_started(svc)
            yield
        finally:
            if ros2 is not None:
                ros2.close()
            if node is not None:
                node.close()
            svc.close()

    return http_app(lifespan, metrics)


def _build_default(svc: Service) -> DefaultBuild:
    """On first start (no ``default`` kernel set yet), build it from the default server-side dataset."""
    settings = svc.settings
    pending = DefaultBuild(settings.default_kernel_set)
    existing = svc.store.version(settings.default_kernel_set)
    if existing is not None:
        pending.done = True
        log_plannable(existing.name, existing.version, existing.digest)
        return pending  # (a build a previous run left unfinished reads interrupted by now: build again)
    svc.kernel_sets.events.subscribe(pending.on_event)  # the build's version: logged as plannable
    try:
        job = svc.builds.submit(settings.default_kernel_set, {"dataset": settings.default_dataset})
    except Exception as exc:  # noqa: BLE001 - a missing data root must not stop the service (readiness says why)
        log.warning("not building the default kernel set: %s", exc)
        pending.error = str(exc)
        return pending
    log.info("building the default kernel set from %s (job %s)", settings.default_dataset, job.id)
    pending.job = job.id
    return pending
