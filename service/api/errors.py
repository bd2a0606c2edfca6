"""One error body everywhere: handlers' ServiceErrors, request validation, unknown routes, and the last resort."""

from __future__ import annotations

import logging

from fastapi import FastAPI, Request
from fastapi.exceptions import RequestValidationError
from fastapi.responses import Response
from starlette.exceptions import HTTPException as StarletteHTTPException
from starlette.requests import ClientDisconnect
from starlette.routing import Match

from service.core.errors import ServiceError, field_path, from_store_error, pydantic_message
from service.schemas import ErrorBody
from service.store import StoreError

log = logging.getLogger("fpca.service")
ERROR_RESPONSES: dict[int | str, dict[str, object]] = {
    status: {"model": ErrorBody, "description": description} for status, description in (
        (400, "malformed JSON"), (401, "token missing"), (403, "token wrong"), (404, "not found"),
        (409, "conflict"), (413, "too large"),
        (422, "invalid request, including requests valid by the schema that the kernel set cannot take (wrong "
              "number of values for its DOF, infeasible constraints)"))}
CODES = {400: "malformed_json", 401: "unauthorized", 403: "forbidden", 404: "not_found", 405: "method_not_allowed",
         408: "request_timeout", 409: "conflict", 413: "too_large", 415: "unsupported_media_type",
         422: "invalid_request", 503: "unavailable"}


def error_response(status: int, code: str, message: str, field: str | None = None,
                   constraint: str | None = None, headers: dict[str, str] | None = None) -> Response:
    body = ErrorBody(code=code, message=message, field=field, constraint=constraint)
    return Response(body.model_dump_json(exclude_none=True), status_code=status, media_type="application/json",
                    headers=headers)


def without_paths(request: Request, error: ServiceError) -> bytes:
    """The error's body without server paths (:meth:`ServiceError.without_paths`)."""
    service = getattr(request.app.state, "service", None)
    return error.json_bytes() if service is None else error.without_paths(service.settings).json_bytes()


def allowed_methods(request: Request) -> list[str]:
    """The methods the app's routes accept on this request's path."""
    methods: set[str] = set()
    for route in request.app.router.routes:
        match, _ = route.matches(request.scope)
        if match in (Match.PARTIAL, Match.FULL):
            methods |= set(getattr(route, "methods", None) or ())
    if "GET" in methods:
        methods.add("HEAD")
    return sorted(methods)


def install(app: FastAPI) -> None:
    @app.exception_handler(ServiceError)
    async def _service_error(request: Request, exc: ServiceError) -> Response:
        headers = {"WWW-Authenticate": "Bearer"} if exc.status == 401 else None
        return Response(without_paths(request, exc), status_code=exc.status, media_type="application/json",
                        headers=headers)

    @app.exception_handler(StoreError)
    async def _store_error(request: Request, exc: StoreError) -> Response:  # a full disk (507), a corrupt blob (500)
        error = from_store_error(exc)
        return Response(without_paths(request, error), status_code=error.status, media_type="application/json")

    @app.exception_handler(RequestValidationError)
    async def _validation(_: Request, exc: RequestValidationError) -> Response:
        first = exc.errors()[0]
        if first.get("type") == "json_invalid":
            return error_response(400, "malformed_json", f"the body is not valid JSON: {first.get('msg')}")
        path = field_path(tuple(first.get("loc", ())))
        return error_response(422, "invalid_request", f"{path}: {pydantic_message(first)}", field=path)

    @app.exception_handler(StarletteHTTPException)
    async def _http(request: Request, exc: StarletteHTTPException) -> Response:
        code = CODES.get(exc.status_code, "error")
        headers = dict(getattr(exc, "headers", None) or {})
        if exc.status_code == 405:  # every method of the path, not just those of the first route matched
            headers["Allow"] = ", ".join(allowed_methods(request))
        return error_response(exc.status_code, code, str(exc.detail), headers=headers or None)

    @app.exception_handler(ClientDisconnect)
    async def _gone(_: Request, __: ClientDisconnect) -> Response:  # the client left (or was cut off: too slow)
        return error_response(400, "malformed_body", "the client disconnected before sending the whole request")

    @app.exception_handler(Exception)
    async def _unexpected(request: Request, exc: Exception) -> Response:
        log.exception("unexpected error on %s %s", request.method, request.url.path)
        return error_response(500, "internal", f"unexpected {type(exc).__name__}; the service log has the details")
