"""Prometheus metrics of one service process: HTTP requests and latency per route, plan solve time (any
transport), Zenoh queries by queryable and outcome, replication messages a mirror rejected (unsigned or wrongly
signed: ``fpca_replication_rejected_total{message="announcement"|"reply"}``), jobs by state. One registry per
service (tests start several in one process)."""

from __future__ import annotations

from prometheus_client import CONTENT_TYPE_LATEST, CollectorRegistry, Counter, Gauge, Histogram, generate_latest

from service.store import Store

LATENCY_BUCKETS = (0.0005, 0.001, 0.002, 0.005, 0.01, 0.02, 0.05, 0.1, 0.25, 0.5, 1.0, 2.5, 10.0)
JOB_STATES = ("queued", "running", "succeeded", "failed", "cancelled", "interrupted")
REPLICATION_MESSAGES = ("announcement", "reply")
MEDIA_TYPE = CONTENT_TYPE_LATEST


class Metrics:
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
        self.replication_rejected = Counter(
            "fpca_replication_rejected", "replication messages a mirror ignored: unsigned, or not signed with this "
            "deployment's FPCA_REPLICATION_KEY", ["message"], registry=self.registry)
        for message in REPLICATION_MESSAGES:  # 0 from the start, so a rate or an alert has a series
            self.replication_rejected.labels(message)
        self.jobs = Gauge("fpca_jobs", "build jobs by state", ["state"], registry=self.registry)

    def render(self, store: Store) -> bytes:
        """The Prometheus text exposition (``MEDIA_TYPE``), with the job counts read now."""
        counts = store.job_counts()
        for state in JOB_STATES:
            self.jobs.labels(state).set(counts.get(state, 0))
        return generate_latest(self.registry)
