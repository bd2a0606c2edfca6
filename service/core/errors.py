"""The one error of the use cases: :class:`ServiceError` carries the wire's error body
(``{"code", "message", "field"?, "constraint"?}``) and the HTTP status it maps to; helpers turn the library's,
the store's and pydantic's failures into it."""

from __future__ import annotations

import json
from collections.abc import Mapping
from typing import Any, TypeVar

import numpy as np
from pydantic import BaseModel, ValidationError

from fpca.errors import FpcaError, InputError
from fpca.planning import PlanError
from service.schemas import ErrorBody
from service.settings import Settings
from service.store import StoreError, StoreFull

M = TypeVar("M", bound=BaseModel)
Document = bytes | str | dict[str, object]


class ServiceError(Exception):
    """A failure with its wire body and HTTP status."""

    def __init__(self, status: int, code: str, message: str, *, field: str | None = None,
                 constraint: str | None = None) -> None:
        super().__init__(message)
        self.status = status
        self.body = ErrorBody(code=code, message=message, field=field, constraint=constraint)

    def without_paths(self, settings: Settings) -> ServiceError:
        """This error with the store's and the data root's folders named by their settings (``FPCA_HOME``,
        ``FPCA_DATA``) rather than their paths on the server (a full disk or a corrupt blob names the store):
        what every transport sends."""
        message = self.body.message
        if "/" not in message:
            return self
        for folder, name in ((settings.home, "FPCA_HOME"), (settings.data, "FPCA_DATA")):
            if folder and str(folder) in message:
                message = message.replace(str(folder), name)
        if message == self.body.message:
            return self
        copy = ServiceError(self.status, self.body.code, message)
        copy.body = self.body.model_copy(update={"message": message})
        return copy

    def json_bytes(self, with_status: bool = False) -> bytes:
        """The error body as JSON; ``with_status`` adds ``"status"`` (Zenoh error replies carry it)."""
        body = self.body.model_copy(update={"status": self.status}) if with_status else self.body
        return body.model_dump_json(exclude_none=True).encode()


def not_found(message: str, field: str | None = None) -> ServiceError:
    return ServiceError(404, "not_found", message, field=field)


def invalid(message: str, field: str | None = None, constraint: str | None = None) -> ServiceError:
    return ServiceError(422, "invalid_request", message, field=field, constraint=constraint)


def conflict(message: str, field: str | None = None) -> ServiceError:
    return ServiceError(409, "conflict", message, field=field)


def field_path(loc: tuple[int | str, ...]) -> str:
    """Pydantic's error location as ``constraints[2].values[1]`` (union and validator tags dropped)."""
    out = ""
    for part in loc:
        if isinstance(part, int):
            out += f"[{part}]"
        elif part.isidentifier():
            out += f".{part}" if out else part
    return out or "body"


#: What pydantic puts before a validator's own message (``Value error, give exactly one of ...``): not ours to show.
PYDANTIC_PREFIXES = ("Value error, ", "Assertion failed, ")


def pydantic_message(error: Mapping[str, Any]) -> str:
    """One pydantic error's message without pydantic's wording around a validator's message."""
    message = str(error.get("msg", ""))
    for prefix in PYDANTIC_PREFIXES:
        message = message.removeprefix(prefix)
    return message


def validation_error(exc: ValidationError) -> ServiceError:
    """The first problem of a pydantic validation, as our error (400 for JSON that does not parse)."""
    errors = exc.errors(include_url=False)
    first = errors[0]
    if first["type"] == "json_invalid":
        return ServiceError(400, "malformed_json", f"the body is not valid JSON: {first['msg']}")
    path = field_path(tuple(first["loc"]))
    message = f"{path}: {pydantic_message(first)}"
    if first["type"] not in {"missing", "extra_forbidden"} and "input" in first:
        message += f", got {json.dumps(first['input'], default=str)[:80]}"
    more = len(errors) - 1
    if more:
        message += f" (and {more} more problem{'s' if more > 1 else ''})"
    return invalid(message, field=path)


def parse(model: type[M], body: Document | M) -> M:
    """A wire model from JSON bytes, a parsed document or the model itself; ServiceError when invalid."""
    if isinstance(body, model):
        return body
    try:
        if isinstance(body, bytes | str):
            return model.model_validate_json(body)
        return model.model_validate(body)
    except ValidationError as exc:
        raise validation_error(exc) from None


def from_fpca_error(exc: FpcaError) -> ServiceError:
    """The library's refusal: 422 ``infeasible`` for a plan the constraints do not allow, else 422 invalid."""
    if isinstance(exc, PlanError):
        return ServiceError(422, "infeasible", exc.reason, field=exc.field, constraint=exc.constraint)
    if isinstance(exc, InputError):
        return invalid(exc.reason, field=exc.field)
    return invalid(str(exc))


def from_store_error(exc: StoreError) -> ServiceError:
    """A store failure on the wire: 507 ``storage_full`` (nothing was written), else 500 ``corrupt``."""
    if isinstance(exc, StoreFull):
        return ServiceError(507, "storage_full", str(exc))
    return ServiceError(500, "corrupt", f"{exc}; `fpca store check` lists the damage")


# What a planner raises for a request it cannot plan: the library's refusal, or arithmetic the request's numbers
# broke (schemathesis found weights near 1e308 and durations of 1e202 s)
PLAN_FAILURES = (FpcaError, OverflowError, FloatingPointError, ZeroDivisionError, np.linalg.LinAlgError)


def plan_refusal(exc: BaseException) -> ServiceError:
    """The 422 of one of :data:`PLAN_FAILURES` (in this process or the plan worker's)."""
    return from_fpca_error(exc) if isinstance(exc, FpcaError) else non_finite_plan()


def non_finite_plan() -> ServiceError:
    return ServiceError(422, "infeasible", "no finite plan for these numbers: the weights, duration, frame rate or "
                                           "limits are too large (or too small) to plan with")


def require_primary(settings: Settings) -> None:
    """409 on a mirror: it copies the primary's versions and builds, uploads or stores nothing itself."""
    if settings.role != "primary":
        where = settings.primary or "the replica whose /v1/ready says role primary (FPCA_PRIMARY unset)"
        raise conflict(f"this replica is a mirror: it copies the primary's versions; send uploads and builds to "
                       f"the primary, {where}", field="role")
