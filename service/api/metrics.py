"""Prometheus metrics: requests and latency per route, plan solve time, jobs by state."""

from __future__ import annotations

import time
from typing import Any

from fastapi.responses import Response
from prometheus_client import CONTENT_TYPE_LATEST, CollectorRegistry, Counter, Gauge, Histogram, generate_latest

LATENCY_BUCKETS = (0.0005, 0.001, 0.002, 0.005, 0.01, 0.02, 0.05, 0.1, 0.25, 0.5, 1.0, 2.5, 10.0)


class Metrics:
    """One registry per app (tests start several apps in one process)."""

    def __init__(self) -> None:
        self.registry = CollectorRegistry()
        self.requests = Counter("fpca_http_requests", "HTTP requests", ["method", "route", "status"],
                                registry=self.registry)
        self.latency = Histogram("fpca_http_request_seconds", "HTTP request latency", ["method", "route"],
                                 buckets=LATENCY_BUCKETS, registry=self.registry)
        self.plan_solve = Histogram("fpca_plan_solve_seconds", "planner solve time (any transport)",
                                    buckets=LATENCY_BUCKETS, registry=self.registry)
        self.zenoh_queries = Counter("fpca_zenoh_queries", "Zenoh queries answered", ["queryable", "outcome"],
                                     registry=self.registry)
        self.jobs = Gauge("fpca_jobs", "build jobs by state", ["state"], registry=self.registry)

    def render(self, store: Any) -> Response:
        counts = store.job_counts()
        for state in ("queued", "running", "succeeded", "failed", "cancelled", "interrupted"):
            self.jobs.labels(state).set(counts.get(state, 0))
        return Response(generate_latest(self.registry), media_type=CONTENT_TYPE_LATEST)


class MetricsMiddleware:
    """Pure ASGI (no per-request task like BaseHTTPMiddleware): counts and times every HTTP request."""

    def __init__(self, app: Any, metrics: Metrics) -> None:
        self.app, self.metrics = app, metrics

    async def __call__(self, scope: dict[str, Any], receive: Any, send: Any) -> None:
        if scope["type"] != "http":
            await self.app(scope, receive, send)
            return
        start = time.perf_counter()
        status = [500]

        async def sending(message: dict[str, Any]) -> None:
            if message["type"] == "http.response.start":
                status[0] = message["status"]
            await send(message)

        try:
            await self.app(scope, receive, sending)
        finally:
            route = getattr(scope.get("route"), "path", "unmatched")
            method = scope.get("method", "")
            self.metrics.requests.labels(method, route, str(status[0])).inc()
            self.metrics.latency.labels(method, route).observe(time.perf_counter() - start)
