"""Request bodies bounded while they arrive: :class:`BodyLimit`, an ASGI middleware around ``receive``.

A body is counted message by message as the server hands it over, chunked or not, and refused with 413
``too_large`` as soon as it passes its limit: the bytes beyond are never buffered, and the connection is closed
after the answer (the rest of the body is not read). A declared ``Content-Length`` over the limit is refused
before the application runs. The limit of ``POST /v1/datasets`` is the upload's (``FPCA_MAX_UPLOAD_BYTES`` plus
1 MiB for the multipart framing); every other request's is ``FPCA_MAX_BODY_BYTES``.

Any response that starts before its request's body was read to the end (a 401 or 403 of a token route, which
checks the token before it reads anything, or a 413) closes the connection, so an unread body is never parsed
as the next request and costs nothing more.

Memory: what the server holds of a refused body is at most the limit plus one message (uvicorn hands over what
arrived, pausing the socket past 64 KiB), measured in tests/service/api/test_attacks_http.py.
"""

from __future__ import annotations

from dataclasses import dataclass

from starlette.types import ASGIApp, Message, Receive, Scope, Send

from service.core.errors import ServiceError
from service.settings import Settings

UPLOAD_PATH = "/v1/datasets"
MULTIPART_SLACK = 1 << 20  # boundaries and part headers around the uploaded files' bytes
CLOSE = (b"connection", b"close")


def body_limit(settings: Settings, method: str, path: str) -> tuple[int, str | None]:
    """(bytes, the field named by a refusal) the body of ``method path`` may hold."""
    if method == "POST" and path == UPLOAD_PATH:
        return settings.max_upload_bytes + MULTIPART_SLACK, "files"
    return settings.max_body_bytes, None


def too_large(size: int | None, limit: int, field: str | None) -> ServiceError:
    what = f"request body of {size} bytes" if size is not None else "request body"
    return ServiceError(413, "too_large", f"{what} over the limit: at most {limit} bytes", field=field)


@dataclass
class _Body:
    limit: int
    field: str | None
    received: int = 0
    done: bool = False  # the last body message arrived (or the client left)
    refusal: ServiceError | None = None
    started: bool = False  # a response started


class BodyLimit:
    """Counts each request's body while it arrives; refuses it (413) past its limit (see the module doc)."""

    def __init__(self, app: ASGIApp) -> None:
        self.app = app
        self._settings: Settings | None = None

    def settings(self, scope: Scope) -> Settings:
        if self._settings is None:
            self._settings = scope["app"].state.service.settings
        return self._settings

    async def __call__(self, scope: Scope, receive: Receive, send: Send) -> None:
        if scope["type"] != "http":
            await self.app(scope, receive, send)
            return
        declared: int | None = None
        has_body = False
        for key, value in scope["headers"]:
            if key == b"content-length":
                declared = int(value) if value.isdigit() else None
                has_body = has_body or declared != 0
            elif key == b"transfer-encoding":
                has_body = True
        if not has_body:  # no body: nothing to count (GETs, DELETEs)
            await self.app(scope, receive, send)
            return
        limit, field = body_limit(self.settings(scope), scope["method"], scope["path"])
        if declared is not None and declared > limit:
            await _send_error(send, too_large(declared, limit, field))
            return
        body = _Body(limit, field)

        async def receiving() -> Message:
            message = await receive()
            if body.done:
                return message
            if message["type"] == "http.request":
                body.received += len(message.get("body", b""))
                if body.received > body.limit:
                    body.refusal = too_large(None, body.limit, body.field)
                    raise body.refusal
                body.done = not message.get("more_body", False)
            else:  # http.disconnect: nothing more will arrive
                body.done = True
            return message

        async def sending(message: Message) -> None:
            if body.refusal is not None:  # the refusal is answered here, whatever the application made of it
                if not body.started:
                    body.started = True
                    await _send_error(send, body.refusal)
                return
            if message["type"] == "http.response.start":
                body.started = True
                if not body.done:
                    message = {**message, "headers": [*message.get("headers", ()), CLOSE]}
            await send(message)

        try:
            await self.app(scope, receiving, sending)
        except ServiceError as exc:
            if exc is not body.refusal:
                raise
        if body.refusal is not None and not body.started:
            body.started = True
            await _send_error(send, body.refusal)


async def _send_error(send: Send, error: ServiceError) -> None:
    data = error.json_bytes()
    await send({"type": "http.response.start", "status": error.status,
                "headers": [(b"content-type", b"application/json"), (b"content-length", str(len(data)).encode()),
                            CLOSE]})
    await send({"type": "http.response.body", "body": data})
