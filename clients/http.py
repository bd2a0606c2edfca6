"""A typed client of the service's HTTP API (httpx, one keep-alive connection pool).

    from clients import FpcaClient

    with FpcaClient("http://127.0.0.1:8000") as api:
        plan = api.plan("default", {"class": "normal", "n_frames": 90, "frame_rate": 30, "constraints": [...]})
        print(plan.max_residual, plan.kernel_set.digest)

Every method returns the wire models of ``service.schemas``; every failure raises :class:`FpcaApiError`
(``status`` the HTTP status, ``body`` the service's error body; status 0 and code ``unavailable`` when the
service cannot be reached). Kernel sets are referenced as ``name`` (the latest version) or ``name@3``.

Several replicas: pass their base URLs (a list, or comma-separated); a call that got no answer goes to the next
one. Calls that change nothing (reads, plans, classifications) are retried by the client's
:class:`~clients.retry.RetryPolicy` when no service answered; uploads, builds and cancels are sent once.
"""

from __future__ import annotations

import json
import time
from collections.abc import Callable, Iterator, Sequence
from pathlib import Path
from typing import Any, TypeVar
from urllib.parse import quote

import httpx
from pydantic import BaseModel

from clients.errors import FpcaApiError
from clients.retry import DEFAULT_RETRY, NO_RETRY, RetryPolicy, no_answer
from clients.sampling import asking_samples
from service.schemas import (
    API_PREFIX,
    ClassifyResultOut,
    DatasetList,
    DatasetOut,
    ErrorBody,
    Health,
    JobAccepted,
    JobOut,
    KernelSetList,
    KernelSetVersionOut,
    PlanRequestIn,
    PlanResultOut,
    Ready,
    VersionList,
    parse_ref,
)

M = TypeVar("M", bound=BaseModel)
TERMINAL = frozenset({"succeeded", "failed", "cancelled", "interrupted"})
# The service sends a keep-alive comment on an idle event stream every 15 s; a read that waits longer than
# this without a byte means the connection is gone.
_EVENTS_READ_TIMEOUT_S = 40.0


def _version_path(ref: str) -> str:
    name, version = parse_ref(ref)
    return f"{API_PREFIX}/kernel-sets/{name}/versions/{'latest' if version is None else version}"


def _seg(value: str) -> str:
    """One path segment, quoted (an id never climbs to another route)."""
    return quote(value, safe="")


def _request_json(request: PlanRequestIn | BaseModel | dict[str, Any]) -> bytes:
    """A request document as sent: models by alias (``class``) with only the fields set; dicts as given (the
    service validates them, so a malformed one comes back as the service's 422 naming the field)."""
    if isinstance(request, BaseModel):
        return request.model_dump_json(by_alias=True, exclude_unset=True).encode()
    return json.dumps(request, allow_nan=False).encode()


def _frames_list(frames: Any) -> list[list[float]]:
    return frames.tolist() if hasattr(frames, "tolist") else [list(f) for f in frames]


class FpcaClient:
    """The HTTP API. ``token`` is sent as ``Authorization: Bearer`` (needed for uploads, builds and cancel when
    the service has ``FPCA_TOKEN``). ``timeout`` (s) bounds connecting and each read; builds are jobs, so no
    call waits for one except :meth:`wait`. ``base_url``: one URL, or several replicas' (a list or comma
    separated), tried in turn when one does not answer; ``retry`` bounds the retries of idempotent calls. Use as
    a context manager, or call :meth:`close`."""

    def __init__(self, base_url: str | Sequence[str] = "http://127.0.0.1:8000", token: str | None = None,
                 timeout: float = 30.0, *, transport: httpx.BaseTransport | None = None,
                 retry: RetryPolicy = DEFAULT_RETRY) -> None:
        urls = base_url.split(",") if isinstance(base_url, str) else list(base_url)
        self.base_urls = [u.strip().rstrip("/") for u in urls if u.strip()]
        if not self.base_urls:
            raise ValueError("FpcaClient needs a base URL")
        self.timeout = timeout
        self.retry = retry
        headers = {"Accept": "application/json", "User-Agent": "fpca-clients"}
        if token:
            headers["Authorization"] = f"Bearer {token}"
        self._clients = [httpx.Client(base_url=u, headers=headers, timeout=timeout, transport=transport)
                         for u in self.base_urls]
        self._current = 0
        self.retried = 0  # attempts beyond the first, over the client's life (benchmarks and tests read it)

    @property
    def base_url(self) -> str:
        """The replica the next call goes to."""
        return self.base_urls[self._current]

    @property
    def _http(self) -> httpx.Client:
        return self._clients[self._current]

    # ------------------------------------------------------------------ lifecycle
    def close(self) -> None:
        for client in self._clients:
            client.close()

    def __enter__(self) -> FpcaClient:
        return self

    def __exit__(self, *_exc: object) -> None:
        self.close()

    def __repr__(self) -> str:
        return f"FpcaClient({self.base_url!r})"

    # ------------------------------------------------------------------ plumbing
    def _unreachable(self, exc: httpx.TransportError, path: str) -> FpcaApiError:
        what = "no answer within the timeout" if isinstance(exc, httpx.TimeoutException) else "cannot connect"
        return FpcaApiError.unavailable(f"the fpca service at {self.base_url}{path} is unavailable ({what}: "
                                        f"{type(exc).__name__}: {exc or 'no detail'}); is `fpca serve` running "
                                        f"there?")

    def _send(self, method: str, path: str, *, idempotent: bool = False, ok: tuple[int, ...] = (),
              **kwargs: Any) -> httpx.Response:
        """One call; an ``idempotent`` one is retried (on the next replica) while no service answers it.
        Statuses >= 400 raise FpcaApiError unless listed in ``ok``."""

        def attempt(k: int) -> httpx.Response:
            if k:
                self.retried += 1
                self._current = (self._current + 1) % len(self._clients)  # try another replica
            try:
                return self._http.request(method, path, **kwargs)
            except httpx.TransportError as exc:
                raise self._unreachable(exc, path) from None

        response = (self.retry if idempotent else NO_RETRY).call(attempt, no_answer)
        if response.status_code >= 400 and response.status_code not in ok:
            raise FpcaApiError.from_payload(response.status_code, response.content)
        return response

    def _get(self, model: type[M], path: str) -> M:
        return model.model_validate_json(self._send("GET", path, idempotent=True).content)

    def _post_json(self, path: str, body: bytes, *, idempotent: bool = False) -> httpx.Response:
        return self._send("POST", path, content=body, headers={"Content-Type": "application/json"},
                          idempotent=idempotent)

    # ------------------------------------------------------------------ health
    def health(self) -> Health:
        return self._get(Health, f"{API_PREFIX}/health")

    def ready(self) -> Ready:
        """Readiness; a service that is up but not ready (503) still answers with its ``Ready`` body."""
        response = self._send("GET", f"{API_PREFIX}/ready", idempotent=True, ok=(503,))
        return Ready.model_validate_json(response.content)

    # ------------------------------------------------------------------ kernel sets
    def kernel_sets(self) -> KernelSetList:
        return self._get(KernelSetList, f"{API_PREFIX}/kernel-sets")

    def versions(self, name: str) -> VersionList:
        name, _ = parse_ref(name)
        return self._get(VersionList, f"{API_PREFIX}/kernel-sets/{name}/versions")

    def version(self, ref: str) -> KernelSetVersionOut:
        """A version's metadata: digest, classes, DOF, provenance, report, attached artifacts."""
        return self._get(KernelSetVersionOut, _version_path(ref))

    def download(self, ref: str) -> bytes:
        """The kernel set file (``fpca.kernel_set.KernelSet.from_bytes`` reads it)."""
        return self._send("GET", f"{_version_path(ref)}/kernel-set.npz", idempotent=True).content

    def analysis_recording(self, ref: str) -> bytes:
        """The build's Rerun recording (404 ``not_found`` until the build's report is done)."""
        return self._send("GET", f"{_version_path(ref)}/analysis.rrd", idempotent=True).content

    def recording(self, url_or_sha: str) -> bytes:
        """A plan's Rerun recording: the ``recording`` of a plan asked with ``"record": true``."""
        path = url_or_sha if url_or_sha.startswith("/") else f"{API_PREFIX}/recordings/{url_or_sha}"
        return self._send("GET", path, idempotent=True).content

    # ------------------------------------------------------------------ plan and classify
    def plan(self, ref: str, request: PlanRequestIn | dict[str, Any], *, samples: int | None = None,
             seed: int = 0) -> PlanResultOut:
        """Plan against ``ref`` (``name`` or ``name@version``); ``samples``: also draw that many sampled plans
        with ``seed`` (the result's ``samples`` and ``sample_max_residual``)."""
        body = _request_json(asking_samples(request, samples, seed))
        response = self._post_json(f"{_version_path(ref)}/plan", body, idempotent=True)
        return PlanResultOut.model_validate_json(response.content)

    def classify(self, ref: str, frames: Any, units: str = "rad") -> ClassifyResultOut:
        """The class of one trial: ``frames`` (n_frames x n_dof, a nested list or an array) in the kernel set's
        DOF order."""
        body = json.dumps({"frames": _frames_list(frames), "units": units}, allow_nan=False).encode()
        response = self._post_json(f"{_version_path(ref)}/classify", body, idempotent=True)
        return ClassifyResultOut.model_validate_json(response.content)

    # ------------------------------------------------------------------ datasets
    def upload(self, paths: Sequence[str | Path]) -> DatasetOut:
        """Upload recordings (.bvh, .bvh.gz, glove .csv, .mat) as one dataset; its ``id`` names it in builds."""
        files = [("files", (Path(p).name, Path(p).read_bytes(), "application/octet-stream")) for p in paths]
        response = self._send("POST", f"{API_PREFIX}/datasets", files=files)
        return DatasetOut.model_validate_json(response.content)

    def datasets(self) -> DatasetList:
        return self._get(DatasetList, f"{API_PREFIX}/datasets")

    def dataset(self, dataset_id: str) -> DatasetOut:
        return self._get(DatasetOut, f"{API_PREFIX}/datasets/{_seg(dataset_id)}")

    # ------------------------------------------------------------------ builds and jobs
    def build(self, name: str, dataset: str, **options: Any) -> JobOut:
        """Start a build of a new version of ``name`` from ``dataset`` (an uploaded dataset id or a server-side
        ``bandai-namco-2/raise-up-right-hand``); ``options`` are ``BuildOptions`` (``styles=["normal"]``,
        ``report=False``, ...). Returns the job as queued; :meth:`wait` follows it."""
        body = json.dumps({"dataset": dataset, "options": options}).encode()
        accepted = JobAccepted.model_validate_json(self._post_json(f"{API_PREFIX}/kernel-sets/{_seg(name)}/builds",
                                                                   body).content)
        return self.job(accepted.job.id)

    def job(self, job_id: str) -> JobOut:
        return self._get(JobOut, f"{API_PREFIX}/jobs/{_seg(job_id)}")

    def cancel(self, job_id: str) -> JobOut:
        """Cancel a queued or running job (409 ``conflict`` when it has already ended)."""
        return JobOut.model_validate_json(self._send("DELETE", f"{API_PREFIX}/jobs/{_seg(job_id)}").content)

    def events(self, job_id: str, read_timeout: float = _EVENTS_READ_TIMEOUT_S) -> Iterator[JobOut]:
        """The job's state, then each change, from its server-sent event stream; ends after a terminal state
        (or when the service closes the stream)."""
        path = f"{API_PREFIX}/jobs/{_seg(job_id)}/events"
        timeout = httpx.Timeout(self.timeout, read=read_timeout)
        try:
            with self._http.stream("GET", path, timeout=timeout, headers={"Accept": "text/event-stream"}) as response:
                if response.status_code >= 400:
                    raise FpcaApiError.from_payload(response.status_code, response.read())
                event, data = "message", list[str]()
                for line in response.iter_lines():
                    if not line:  # a blank line ends an event
                        if data and event == "job":
                            job = JobOut.model_validate_json("\n".join(data))
                            yield job
                            if job.state in TERMINAL:
                                return
                        event, data = "message", []
                    elif line.startswith(":"):  # a comment (keep-alive)
                        continue
                    else:
                        key, _, value = line.partition(":")
                        value = value.removeprefix(" ")
                        if key == "event":
                            event = value
                        elif key == "data":
                            data.append(value)
        except httpx.TransportError as exc:
            raise self._unreachable(exc, path) from None

    def wait(self, job_id: str, on_progress: Callable[[JobOut], None] | None = None,
             timeout: float | None = 600.0) -> JobOut:
        """Follow the job until it ends and return its last state (``succeeded``, ``failed``, ``cancelled`` or
        ``interrupted``: check ``.state`` and ``.error``). ``on_progress`` sees every state on the way. While the
        service cannot be reached (it is restarting: its jobs that were running then read ``interrupted``), it
        keeps looking. Raises :class:`FpcaApiError` (code ``timeout``, status 0) when the job has not ended after
        ``timeout`` s; a 404 or another answer of the service is raised as it came."""
        deadline = None if timeout is None else time.monotonic() + timeout
        while True:
            remaining = None if deadline is None else deadline - time.monotonic()
            if remaining is not None and remaining <= 0:
                raise FpcaApiError(0, _timeout_body(job_id, timeout))
            read = _EVENTS_READ_TIMEOUT_S if remaining is None else max(0.05, min(_EVENTS_READ_TIMEOUT_S, remaining))
            last: JobOut | None = None
            try:
                for last in self.events(job_id, read_timeout=read):
                    if on_progress is not None:
                        on_progress(last)
                    if last.state in TERMINAL:
                        return last
                    if deadline is not None and time.monotonic() >= deadline:
                        raise FpcaApiError(0, _timeout_body(job_id, timeout))
            except FpcaApiError as exc:
                if exc.status != 0 or exc.code != "unavailable":
                    raise
                # the stream broke or stayed silent, or the service is down (restarting): look once, then follow
                # again; a service that is not back yet is looked at again until the deadline
                try:
                    last = self.job(job_id)
                except FpcaApiError as down:
                    if down.status != 0 or down.code != "unavailable":
                        raise
                    last = None
                if last is not None and last.state in TERMINAL:
                    if on_progress is not None:
                        on_progress(last)
                    return last
                time.sleep(0.2 if deadline is None else max(0.0, min(0.2, deadline - time.monotonic())))
                continue
            # the stream ended before a terminal state (the service restarted, a proxy cut it): look and follow
            if last is None or last.state not in TERMINAL:
                time.sleep(0.2)


def _timeout_body(job_id: str, timeout: float | None) -> ErrorBody:
    return ErrorBody(code="timeout", message=f"job {job_id} has not ended after {timeout} s", field="job")
