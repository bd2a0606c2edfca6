"""What routes depend on: the service, the bearer token of mutating calls, bounded JSON bodies."""

from __future__ import annotations

import hmac
from typing import Annotated

from fastapi import Depends, Request

from service.core.errors import ServiceError
from service.core.service import Service


def service(request: Request) -> Service:
    svc: Service = request.app.state.service
    return svc


ServiceDep = Annotated[Service, Depends(service)]


def require_token(request: Request) -> None:
    """Mutating calls need ``Authorization: Bearer <FPCA_TOKEN>`` when a token is configured."""
    token = service(request).settings.token
    if not token:
        return
    header = request.headers.get("authorization", "")
    scheme, _, given = header.partition(" ")
    if not header or scheme.lower() != "bearer" or not given:
        raise ServiceError(401, "unauthorized", "this call needs 'Authorization: Bearer <token>'")
    if not hmac.compare_digest(given.strip(), token):
        raise ServiceError(403, "forbidden", "the bearer token is not the service's")


async def json_body(request: Request) -> bytes:
    """The raw JSON body, at most the configured size (413), for the handlers to validate strictly."""
    limit = service(request).settings.max_body_bytes
    declared = request.headers.get("content-length")
    if declared is not None and declared.isdigit() and int(declared) > limit:
        raise ServiceError(413, "too_large", f"request body of {declared} bytes; at most {limit}")
    body = await request.body()
    if len(body) > limit:
        raise ServiceError(413, "too_large", f"request body of {len(body)} bytes; at most {limit}")
    if not body:
        raise ServiceError(400, "malformed_json", "the body is empty: send a JSON document")
    return body
