"""Scale-out on loopback: a Zenoh router, a primary A and two mirrors B and C (``fpca serve`` processes that
join the router as Zenoh clients, each with its own store and the deployment's ``FPCA_REPLICATION_KEY``).

- B and C start empty and catch up: they hold A's ``default@1`` with A's number and digest.
- A version built on A is planned against on B and C (over HTTP, replica by replica) within
  ``PROPAGATION_BOUND_S``; the measured time is printed. Builds and uploads on a mirror are 409s naming A. The
  replicas' own signed messages are never counted as rejected (``fpca_replication_rejected_total`` stays 0).
- A is SIGKILLed while clients send plans (Zenoh through the router, and HTTP with the three base URLs): the
  clients' retry policy loses no request out of N; N, failures, retries and the latency spike are printed. The
  kill comes at request counts, not at a time: each sender stops at its count until A is dead, so requests
  come before and after the kill on both transports however fast or slow the machine is.
"""

from __future__ import annotations

import statistics
import threading
import time
from collections.abc import Iterator
from dataclasses import dataclass, field
from functools import partial
from pathlib import Path
from typing import Any

import httpx
import pytest

from clients import FpcaApiError, FpcaClient, FpcaZenohClient
from clients.retry import RetryPolicy
from tests.support.requests import thesis_task
from tests.support.service_process import ServiceProcess, http_json, metric_value, wait_until
from tests.support.zenoh_cluster import Router, running_replicas, versions

PROPAGATION_BOUND_S = 60.0  # stated bound; the measured time is printed (a few hundred ms here)
N_ZENOH = 600
N_HTTP = 300
KILL_AFTER = 150  # Zenoh requests sent before A is killed
HTTP_KILL_AFTER = 100  # HTTP requests sent before A is killed (by count, never by time: the machine may be slow)


@dataclass
class Cluster:
    router: Router
    a: ServiceProcess
    b: ServiceProcess
    c: ServiceProcess
    request: dict[str, Any] = field(default_factory=dict)

    @property
    def replicas(self) -> tuple[ServiceProcess, ...]:
        return self.a, self.b, self.c


@pytest.fixture(scope="module")
def cluster(tmp_path_factory: pytest.TempPathFactory, data_root: Path) -> Iterator[Cluster]:
    with running_replicas(tmp_path_factory.mktemp("replicas"), data_root, mirrors=2) as (router, (a, b, c)):
        yield Cluster(router, a, b, c, thesis_task(data_root))


def test_mirrors_catch_up_on_start_with_the_primarys_numbers_and_digests(cluster: Cluster) -> None:
    expected = versions(cluster.a)
    assert [v["version"] for v in expected] == [1]
    for mirror in (cluster.b, cluster.c):
        def caught_up(m: ServiceProcess = mirror) -> list[dict[str, Any]] | None:
            return versions(m) if versions(m) == expected else None

        got = wait_until(caught_up, 120, message=f"{mirror.base_url} holding default@1")
        assert got == expected
        status, ready = http_json(f"{mirror.base_url}/v1/ready")
        assert status == 200 and ready["role"] == "mirror"


def test_builds_and_uploads_on_a_mirror_are_409_naming_the_primary(cluster: Cluster) -> None:
    r = httpx.post(f"{cluster.b.base_url}/v1/kernel-sets/default/builds", timeout=30,
                   json={"dataset": "bandai-namco-2/raise-up-right-hand"})
    assert r.status_code == 409, r.text
    assert r.json()["code"] == "conflict" and cluster.a.base_url in r.json()["message"]
    r = httpx.post(f"{cluster.c.base_url}/v1/datasets", timeout=30,
                   files=[("files", ("x.csv", b"t,a\n0,1\n", "text/csv"))])
    assert r.status_code == 409 and cluster.a.base_url in r.json()["message"]


def plan_on(svc: ServiceProcess, ref_version: int, request: dict[str, Any]) -> dict[str, Any] | None:
    r = httpx.post(f"{svc.base_url}/v1/kernel-sets/default/versions/{ref_version}/plan", json=request, timeout=30)
    return r.json() if r.status_code == 200 else None


def test_a_version_built_on_the_primary_is_planned_against_on_both_mirrors(cluster: Cluster) -> None:
    with FpcaClient(cluster.a.base_url, timeout=60) as api:
        job = api.build("default", "bandai-namco-2/raise-up-right-hand", styles=["normal"], report=False)
        done = api.wait(job.id, timeout=900)
    assert done.state == "succeeded", done
    assert done.result is not None and done.result.version == 2
    built = time.monotonic()  # the version is stored on A by now (the job ends after the commit)
    times = {}
    for mirror in (cluster.b, cluster.c):
        plan = wait_until(partial(plan_on, mirror, 2, cluster.request), PROPAGATION_BOUND_S, interval=0.02,
                          message=f"a plan against default@2 on {mirror.base_url}")
        times[mirror.base_url] = time.monotonic() - built
        assert plan["kernel_set"] == {"name": "default", "version": 2, "digest": done.result.digest}
    on_a = plan_on(cluster.a, 2, cluster.request)
    assert on_a is not None
    for mirror in (cluster.b, cluster.c):  # the same kernels give the same plan, to the last bit
        assert plan_on(mirror, 2, cluster.request)["trajectory"] == on_a["trajectory"]  # type: ignore[index]
    for mirror in (cluster.b, cluster.c):  # A's and the other mirror's signed messages: none rejected
        for message in ("announcement", "reply"):
            assert metric_value(mirror, "fpca_replication_rejected_total", {"message": message}) == 0.0, message
    print(f"\nversion built on A planned against on B after {times[cluster.b.base_url]:.3f} s, on C after "
          f"{times[cluster.c.base_url]:.3f} s (bound {PROPAGATION_BOUND_S} s)")


@dataclass
class Traffic:
    latencies: list[float] = field(default_factory=list)
    failures: list[str] = field(default_factory=list)
    retried: int = 0
    kill_at: int | None = None  # index of the first request sent after the kill


def _send(n: int, plan: Any, traffic: Traffic, on_request: Any = None) -> None:
    for i in range(n):
        if on_request is not None:
            on_request(i)
        start = time.perf_counter()
        try:
            result = plan()
            assert result.kernel_set.version == 1
        except (FpcaApiError, AssertionError) as exc:
            traffic.failures.append(f"request {i}: {exc}")
        traffic.latencies.append(time.perf_counter() - start)


def _summary(name: str, traffic: Traffic, n: int) -> str:
    lat = sorted(traffic.latencies)
    worst = max(range(len(traffic.latencies)), key=traffic.latencies.__getitem__)
    return (f"{name}: N={n}, failures={len(traffic.failures)}, retried={traffic.retried}, median "
            f"{1000 * statistics.median(lat):.1f} ms, p99 {1000 * lat[int(0.99 * (len(lat) - 1))]:.1f} ms, spike "
            f"{1000 * lat[-1]:.0f} ms (request {worst}; the kill came before request {traffic.kill_at})")


def test_killing_the_primary_mid_traffic_loses_no_request(cluster: Cluster) -> None:
    """Last in the module: A stays dead."""
    policy = RetryPolicy(attempts=5, backoff_s=0.05, max_backoff_s=0.5)
    zenoh_traffic, http_traffic = Traffic(), Traffic()
    killed = threading.Event()
    with FpcaZenohClient(cluster.router.endpoint, mode="client", timeout=2.0, retry=policy) as robot, \
            FpcaClient([s.base_url for s in cluster.replicas], timeout=5.0, retry=policy) as api:
        robot.plan("default@1", cluster.request)  # warm: every replica's planner is built by the first plans
        for svc in cluster.replicas:
            assert plan_on(svc, 1, cluster.request) is not None

        counted = {"zenoh": threading.Event(), "http": threading.Event()}

        def at_count(transport: str, count: int, traffic: Traffic) -> Any:
            def on_request(i: int) -> None:  # before request i: at the count, wait for A's death
                if i == count:
                    counted[transport].set()
                    assert killed.wait(600), "A was not killed"
                    traffic.kill_at = i
            return on_request

        def kill_a() -> None:  # once both transports reached their counts
            for reached in counted.values():
                reached.wait(600)
            cluster.a.kill()  # SIGKILL to A's process group
            killed.set()

        killer = threading.Thread(target=kill_a, daemon=True)
        killer.start()
        http = threading.Thread(target=_send, args=(N_HTTP, lambda: api.plan("default@1", cluster.request),
                                                    http_traffic, at_count("http", HTTP_KILL_AFTER, http_traffic)),
                                daemon=True)
        http.start()
        _send(N_ZENOH, lambda: robot.plan("default@1", cluster.request), zenoh_traffic,
              at_count("zenoh", KILL_AFTER, zenoh_traffic))
        http.join(timeout=600)
        killer.join(timeout=60)
        zenoh_traffic.retried, http_traffic.retried = robot.retried, api.retried
    assert killed.is_set() and not cluster.a.alive()
    assert not http.is_alive()
    print("\n" + _summary("zenoh via the router", zenoh_traffic, N_ZENOH))
    print(_summary("http over [A, B, C]", http_traffic, N_HTTP))
    assert zenoh_traffic.failures == [] and len(zenoh_traffic.latencies) == N_ZENOH
    assert http_traffic.failures == [] and len(http_traffic.latencies) == N_HTTP
    assert (zenoh_traffic.kill_at, http_traffic.kill_at) == (KILL_AFTER, HTTP_KILL_AFTER)  # A died mid-traffic
    assert http_traffic.retried >= 1  # the HTTP client started on A: it must have moved to a mirror
