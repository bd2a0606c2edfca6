"""The one exception of both clients: the service's error body, with the HTTP status it had (or would have had)."""

from __future__ import annotations

import contextlib
import json
from typing import Any

from service.schemas import ErrorBody

# The slug when the service's own error body is missing or unreadable (a proxy's HTML page, a truncated body).
_CODES = {400: "malformed_json", 401: "unauthorized", 403: "forbidden", 404: "not_found", 405: "method_not_allowed",
          409: "conflict", 413: "too_large", 415: "unsupported_media_type", 422: "invalid_request",
          503: "unavailable"}


class FpcaApiError(Exception):
    """A failed call: ``status`` is the HTTP status (0 when the service could not be reached), ``body`` the
    service's error body (``code``, ``message``, ``field``, ``constraint``)."""

    def __init__(self, status: int, body: ErrorBody) -> None:
        self.status = status
        self.body = body
        where = f" [{body.field}]" if body.field else ""
        super().__init__(f"{status or 'no answer'} {body.code}{where}: {body.message}")

    @property
    def code(self) -> str:
        return self.body.code

    @property
    def message(self) -> str:
        return self.body.message

    @property
    def field(self) -> str | None:
        return self.body.field

    @property
    def constraint(self) -> str | None:
        return self.body.constraint

    @classmethod
    def unavailable(cls, message: str) -> FpcaApiError:
        return cls(0, ErrorBody(code="unavailable", message=message))

    @classmethod
    def from_payload(cls, status: int | None, payload: bytes) -> FpcaApiError:
        """From an error body as sent (JSON); ``status`` None takes the body's own ``status`` (Zenoh replies).

        Tolerant: a body that is not the service's (no JSON, a proxy's page) still gives an error with its text."""
        doc: Any = None
        with contextlib.suppress(ValueError, UnicodeDecodeError):
            doc = json.loads(payload)
        if not isinstance(doc, dict):
            raw = payload.decode("utf-8", "replace").strip()[:500] or "(empty error body)"
            status = status or 500
            return cls(status, ErrorBody(code=_CODES.get(status, "internal" if status >= 500 else "error"),
                                         message=raw))

        def text(key: str) -> str | None:
            value = doc.get(key)
            return value if isinstance(value, str) else None

        body_status = doc.get("status")
        if not isinstance(body_status, int) or isinstance(body_status, bool):
            body_status = None
        status = status if status is not None else body_status or 500
        body = ErrorBody(code=text("code") or _CODES.get(status, "error"), message=text("message") or json.dumps(doc),
                         field=text("field"), constraint=text("constraint"), status=body_status)
        return cls(status, body)
