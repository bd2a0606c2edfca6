"""Jobs: status, progress events (server-sent events), cancel."""

from __future__ import annotations

import asyncio
import json
from collections.abc import AsyncIterator
from typing import Annotated, Any

from fastapi import APIRouter, Depends, Path, Query, Request
from fastapi.responses import StreamingResponse

from service.api.deps import ServiceDep, require_token, service
from service.api.errors import ERROR_RESPONSES
from service.schemas import JobList, JobOut

router = APIRouter(prefix="/v1/jobs", tags=["jobs"])
JobArg = Annotated[str, Path(pattern=r"^[0-9a-f]{16}$", description="job id")]
TERMINAL = {"succeeded", "failed", "cancelled", "interrupted"}
KEEPALIVE_S = 15.0


@router.get("", response_model=JobList, summary="recent jobs (builds and reports), newest first")
def list_jobs(svc: ServiceDep, limit: Annotated[int, Query(ge=1, le=1000)] = 100) -> JobList:
    return svc.builds.list_jobs(limit)


@router.get("/{job_id}", response_model=JobOut, responses={404: ERROR_RESPONSES[404]},
            summary="a job's state, stage and progress; its result (a version) or why it failed")
def job(job_id: JobArg, svc: ServiceDep) -> JobOut:
    return svc.builds.job(job_id)


@router.delete("/{job_id}", response_model=JobOut, dependencies=[Depends(require_token)],
               responses={k: ERROR_RESPONSES[k] for k in (401, 403, 404, 409)}, summary="cancel a job")
def cancel(job_id: JobArg, svc: ServiceDep) -> JobOut:
    return svc.builds.cancel(job_id)


@router.get("/{job_id}/events", response_class=StreamingResponse, responses={
    200: {"content": {"text/event-stream": {}}, "description": "one `job` event per change, until it ends"},
    404: ERROR_RESPONSES[404]}, summary="progress as server-sent events")
async def events(request: Request, job_id: JobArg) -> StreamingResponse:
    svc = service(request)
    first = svc.builds.job(job_id)  # 404 before the stream starts
    loop = asyncio.get_running_loop()
    queue: asyncio.Queue[dict[str, Any]] = asyncio.Queue()

    def on_event(kind: str, payload: dict[str, Any]) -> None:
        if kind == "job" and payload.get("id") == job_id:
            if payload.get("error"):  # (named as GET /v1/jobs/{id} names it: no server path)
                payload = svc.builds.shown(JobOut.model_validate(payload)).model_dump(mode="json")
            loop.call_soon_threadsafe(queue.put_nowait, payload)

    unsubscribe = svc.events.subscribe(on_event)

    async def stream() -> AsyncIterator[bytes]:
        try:
            current = first.model_dump(mode="json")
            yield _sse(current)
            while current["state"] not in TERMINAL:
                try:
                    current = await asyncio.wait_for(queue.get(), KEEPALIVE_S)
                except TimeoutError:
                    if await request.is_disconnected():
                        return
                    yield b": keep-alive\n\n"
                    continue
                yield _sse(current)
        finally:
            unsubscribe()

    return StreamingResponse(stream(), media_type="text/event-stream",
                             headers={"Cache-Control": "no-cache", "X-Accel-Buffering": "no"})


def _sse(payload: dict[str, Any]) -> bytes:
    return f"event: job\ndata: {json.dumps(payload, separators=(',', ':'))}\n\n".encode()
