"""What routes depend on: the service, the bearer token of mutating calls, bounded JSON bodies.

Token routes check the token before they read their body (:func:`require_token` is a dependency of the route,
and no route lets FastAPI read a body before its dependencies: they read it themselves with :func:`json_body`
or as a form). The token is compared as bytes in constant time (a header is latin-1 text, the token UTF-8), so
a token with characters outside ASCII is a 403, never a TypeError.
"""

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


def _bearer(request: Request) -> str | None:
    """The token of ``Authorization: Bearer <token>``, or None without one."""
    scheme, _, given = request.headers.get("authorization", "").partition(" ")
    given = given.strip()
    return given if scheme.lower() == "bearer" and given else None


def _matches(given: str, token: str) -> bool:
    # a header arrives as bytes and is read as latin-1: these are the bytes the client sent
    return hmac.compare_digest(given.encode("latin-1", "replace"), token.encode())


def require_token(request: Request) -> None:
    """Mutating calls need ``Authorization: Bearer <FPCA_TOKEN>`` when a token is configured."""
    token = service(request).settings.token
    if not token:
        return
    given = _bearer(request)
    if given is None:
        raise ServiceError(401, "unauthorized", "this call needs 'Authorization: Bearer <token>'")
    if not _matches(given, token):
        raise ServiceError(403, "forbidden", "the bearer token is not the service's")


def may_write(request: Request, token: str | None) -> bool:
    """Whether the caller may write to the store (a plan's ``record: true``): no token is configured, or the
    request shows it. Without a token configured this reads no header."""
    if not token:
        return True
    given = _bearer(request)
    return given is not None and _matches(given, token)


async def json_body(request: Request) -> bytes:
    """The raw JSON body, at most the configured size (413; :class:`service.api.limits.BodyLimit` refuses it
    while it arrives), for the handlers to validate strictly."""
    limit = service(request).settings.max_body_bytes
    body = await request.body()
    if len(body) > limit:  # (the middleware refused it already; kept for an app mounted without it)
        raise ServiceError(413, "too_large", f"request body of {len(body)} bytes; at most {limit}")
    if not body:
        raise ServiceError(400, "malformed_json", "the body is empty: send a JSON document")
    return body
