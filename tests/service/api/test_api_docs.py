"""The API documents itself, offline: ``/docs`` and ``/redoc`` load only the service's own assets (no CDN), every
operation has a hand-written summary and an example on its request body, every response and every path
parameter, and every wire model's example is valid for that model."""

from __future__ import annotations

import re
from typing import Any

import pytest
from fastapi.testclient import TestClient

import service.schemas as schemas
from service.app import create_app
from service.settings import Settings


@pytest.fixture(scope="module")
def client(tmp_path_factory: pytest.TempPathFactory) -> TestClient:
    settings = Settings(home=tmp_path_factory.mktemp("home"), rerun_live="none", zenoh_listen="none")
    return TestClient(create_app(settings))  # no lifespan: the documentation needs no store


@pytest.fixture(scope="module")
def openapi(client: TestClient) -> dict[str, Any]:
    return dict(client.get("/openapi.json").json())


def operations(openapi: dict[str, Any]) -> list[tuple[str, str, dict[str, Any]]]:
    return [(path, method, op) for path, item in openapi["paths"].items() for method, op in item.items()]


def test_every_wire_model_has_a_valid_example() -> None:
    models = [v for v in vars(schemas).values()
              if isinstance(v, type) and issubclass(v, schemas.WireModel) and v is not schemas.WireModel]
    assert set(models) == set(schemas.EXAMPLES)
    for model, example in schemas.EXAMPLES.items():
        model.model_validate(example)  # raises when an example drifted from its model
        assert model.model_json_schema(by_alias=True)["examples"] == [example]


def test_every_operation_has_a_summary_and_examples(openapi: dict[str, Any]) -> None:
    ops = operations(openapi)
    assert len(ops) >= 22
    missing = []
    checked: list[tuple[str, str]] = []
    for path, method, op in ops:
        where = f"{method.upper()} {path}"
        generated = op["operationId"].split("_v1")[0].split("_metrics")[0].replace("_", " ").title()
        if not op.get("summary") or op["summary"] == generated or op["summary"][0].isupper():
            missing.append(f"{where}: summary {op.get('summary')!r}")
        missing += [f"{where} {p['name']}" for p in op.get("parameters", []) if "example" not in p]
        contents = [("request", mt, c) for mt, c in op.get("requestBody", {}).get("content", {}).items()]
        contents += [(status, mt, c) for status, r in op["responses"].items() for mt, c in r.get("content", {}).items()]
        missing += [f"{where} {status} {mt}" for status, mt, c in contents if "example" not in c]
        for status, mt, c in contents:  # each JSON example is a document of its own model (a 503 Ready is a Ready)
            ref = c.get("schema", {}).get("$ref", "")
            if mt == "application/json" and ref.startswith("#/components/schemas/") and "example" in c:
                getattr(schemas, ref.rsplit("/", 1)[1]).model_validate(c["example"])
                checked.append((status, ref.rsplit("/", 1)[1]))
    assert not missing, missing
    assert ("503", "Ready") in checked and ("404", "ErrorBody") in checked and ("200", "PlanResultOut") in checked
    assert "HTTPValidationError" not in str(openapi)  # every error is an ErrorBody, 422s too


@pytest.mark.parametrize("page, asset", [("/docs", "swagger-ui-bundle.js"), ("/redoc", "redoc.standalone.js")])
def test_the_documentation_pages_load_only_local_assets(client: TestClient, page: str, asset: str) -> None:
    html = client.get(page)
    assert html.status_code == 200
    urls = re.findall(r"""(?:src|href)\s*=\s*["']([^"']+)""", html.text) + re.findall(r"https?://[^\s'\"]+", html.text)
    assert urls and all(u.startswith("/") for u in urls), urls  # no CDN, no fonts from the internet
    served = client.get(f"/static/docs/{asset}")
    assert served.status_code == 200 and len(served.content) > 100_000
    assert f"/static/docs/{asset}" in html.text


def test_the_swagger_page_names_the_openapi_document(client: TestClient) -> None:
    html = client.get("/docs").text
    assert "/openapi.json" in html and '"validatorUrl": null' in html.replace("'", '"')


def test_every_operation_on_a_named_resource_documents_its_404(openapi: dict[str, Any]) -> None:
    """A path parameter names something that may not exist: its 404 is in the documentation (the one exception
    creates what it names: posting a trial creates its ingest dataset)."""
    creates = {("post", "/v1/datasets/{dataset}/trials")}
    undocumented = [(method, path) for path, method, op in operations(openapi)
                    if any(p["in"] == "path" for p in op.get("parameters", [])) and "404" not in op["responses"]
                    and (method, path) not in creates]
    assert undocumented == []
    seal = openapi["paths"]["/v1/datasets/{dataset}/seal"]["post"]["responses"]
    assert {"200", "401", "403", "404", "409"} <= set(seal)


def test_the_upload_link_asks_a_valid_build_without_the_report(openapi: dict[str, Any]) -> None:
    """The OpenAPI link from an upload to a build (followed by clients and by schemathesis' stateful run) carries a
    request body that is a valid ``BuildRequestIn`` once its runtime expression is filled in, asking only the
    kernel set: a report job costs as much again as the build (BuildOptions.report defaults to true)."""
    link = openapi["paths"]["/v1/datasets"]["post"]["responses"]["201"]["links"]["BuildFromUpload"]
    assert link["operationId"] == openapi["paths"]["/v1/kernel-sets/{name}/builds"]["post"]["operationId"]
    body = link["requestBody"]
    assert body["dataset"] == "$response.body#/id"
    request = schemas.BuildRequestIn.model_validate({**body, "dataset": "3f2a9c1d5e7b"})
    assert request.options is not None and request.options.report is False
    assert schemas.BuildOptions().report is True  # so the link must say it
