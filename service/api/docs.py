"""The API's own documentation, usable without internet: ``/docs`` (Swagger UI) and ``/redoc`` (ReDoc) served
from the JavaScript and CSS that the ``fastapi-offline`` package ships (no CDN: a lab network or a robot's LAN
often has no way out), and an example on every operation of the OpenAPI document.

Examples come from the wire models (``service.schemas.EXAMPLES``, each validated against its model by a test);
:func:`add_examples` puts one on every JSON request body and response, one per error status, a short text for
the non-JSON answers (metrics, server-sent events, files) and one per path parameter. FastAPI's default 422
schema (``HTTPValidationError``) is replaced by :class:`~service.schemas.ErrorBody`, the body every error has.
"""

from __future__ import annotations

from importlib.resources import files
from typing import Any

from fastapi import FastAPI
from fastapi.openapi.docs import get_redoc_html, get_swagger_ui_html
from fastapi.responses import HTMLResponse
from fastapi.staticfiles import StaticFiles

ASSETS_URL = "/static/docs"
ASSETS = files("fastapi_offline") / "static"  # swagger-ui-bundle.js, swagger-ui.css, redoc.standalone.js, favicon

ERROR_EXAMPLES: dict[str, dict[str, str]] = {
    "400": {"code": "malformed_json", "message": "the body is not valid JSON: Expecting value, line 1 column 1"},
    "401": {"code": "unauthorized", "message": "this call needs the service's token: Authorization: Bearer <token>"},
    "403": {"code": "forbidden", "message": "the token is wrong"},
    "404": {"code": "not_found", "message": "no kernel set named 'nope'", "field": "name"},
    "409": {"code": "conflict", "message": "this replica is a mirror: build on the primary (http://10.0.0.1:8000)"},
    "413": {"code": "too_large", "message": "the body is over FPCA_MAX_BODY_BYTES (4194304 bytes)"},
    "422": {"code": "invalid_request", "message": "constraints[2].values: 3 values for 4 joints",
            "field": "constraints[2].values"},
    "503": {"code": "unavailable", "message": "the plan did not finish within FPCA_PLAN_DEADLINE_S (2 s)"},
}
TEXT_EXAMPLES: dict[str, object] = {
    "text/plain": "HIERARCHY\nROOT Hips\n{\n  OFFSET 0 0 0\n  CHANNELS 6 Xposition Yposition Zposition Zrotation ...",
    "text/event-stream": 'event: job\ndata: {"id": "j-5d41402abc4b", "state": "running", "stage": "kernels", '
                         '"progress": 0.6}\n\n',
    "text/csv": "t,shoulder_x_right,shoulder_y_right,shoulder_z_right,elbow_flexion_right\n0,0.07,-0.66,-1.19,0.37\n",
    "application/octet-stream": "(binary: the file itself; save it with curl -o)",
    "multipart/form-data": {"files": ["(the bytes of dataset-2_raise-up-right-hand_normal_001.bvh.gz: "
                                      "curl -F files=@FILE per file)"]},
}
PARAMETER_EXAMPLES = {"name": "default", "version": "latest", "job_id": "j-5d41402abc4b", "dataset": "lab-2026-12-15",
                      "dataset_id": "up-7b1c2d3e4f5a", "trial": "raise-001", "format": "json", "limit": 20,
                      "joint_names": "shoulder_pitch,shoulder_roll,shoulder_yaw,elbow",
                      "sha": "3f0c9a52d1e84b7f9a6c2e1d0b5a4f3e2d1c0b9a8f7e6d5c4b3a29180f7e6d5c"}


def install_docs(app: FastAPI) -> None:
    """``/docs`` and ``/redoc`` from local assets (the app is created with ``docs_url=None, redoc_url=None``)."""
    app.mount(ASSETS_URL, StaticFiles(directory=str(ASSETS)), name="docs-assets")
    title = f"{app.title} {app.version}"

    @app.get("/docs", include_in_schema=False)
    async def swagger() -> HTMLResponse:
        return get_swagger_ui_html(openapi_url="/openapi.json", title=title,
                                   swagger_js_url=f"{ASSETS_URL}/swagger-ui-bundle.js",
                                   swagger_css_url=f"{ASSETS_URL}/swagger-ui.css",
                                   swagger_favicon_url=f"{ASSETS_URL}/favicon.png",
                                   swagger_ui_parameters={"validatorUrl": None, "defaultModelsExpandDepth": 0})

    @app.get("/redoc", include_in_schema=False)
    async def redoc() -> HTMLResponse:
        return get_redoc_html(openapi_url="/openapi.json", title=title,
                              redoc_js_url=f"{ASSETS_URL}/redoc.standalone.js",
                              redoc_favicon_url=f"{ASSETS_URL}/favicon.png", with_google_fonts=False)


def add_examples(schema: dict[str, Any]) -> None:
    """An example on every request body, response and path parameter of ``schema`` (an OpenAPI document)."""
    components = schema.get("components", {}).get("schemas", {})
    for name in ("HTTPValidationError", "ValidationError"):
        components.pop(name, None)
    for operation in _operations(schema):
        for parameter in operation.get("parameters", []):
            if parameter.get("name") in PARAMETER_EXAMPLES:
                parameter.setdefault("example", PARAMETER_EXAMPLES[parameter["name"]])
        body = operation.get("requestBody", {}).get("content", {})
        for media_type, content in body.items():
            _set_example(content, media_type, components, None)
        for status, response in operation.get("responses", {}).items():
            for media_type, content in response.get("content", {}).items():
                _set_example(content, media_type, components, status)


def _operations(schema: dict[str, Any]) -> list[dict[str, Any]]:
    return [op for item in schema.get("paths", {}).values() for method, op in item.items()
            if method in {"get", "post", "put", "delete", "patch"}]


def _set_example(content: dict[str, Any], media_type: str, components: dict[str, Any], status: str | None) -> None:
    """One media type's example: the error body of its status, the model's own example, or a short text."""
    model = _model_name(content.get("schema", {}))
    if model == "HTTPValidationError":
        content["schema"] = {"$ref": "#/components/schemas/ErrorBody"}
        model = "ErrorBody"
    if "example" in content or "examples" in content:
        return
    if model == "ErrorBody" and status in ERROR_EXAMPLES:
        content["example"] = ERROR_EXAMPLES[status]
    elif model is not None and components.get(model, {}).get("examples"):
        content["example"] = components[model]["examples"][0]
    elif media_type in TEXT_EXAMPLES:
        content["example"] = TEXT_EXAMPLES[media_type]


def _model_name(schema: dict[str, Any]) -> str | None:
    """The component a schema refers to (the first of an ``anyOf``), or None."""
    ref = schema.get("$ref") or next((s.get("$ref") for s in schema.get("anyOf", []) if "$ref" in s), None)
    return str(ref).rsplit("/", 1)[-1] if ref else None
