"""OpenAPI links: how one call's answer feeds the next (upload -> build -> job, build -> plan), so clients and
stateful API tests (schemathesis) can follow a whole workflow."""

from __future__ import annotations

from typing import Any

# (source path, method, status) -> [(link name, target path, method, parameters, request body)]
LINKS: dict[tuple[str, str, str], list[tuple[str, str, str, dict[str, str], Any]]] = {
    ("/v1/datasets", "post", "201"): [
        ("BuildFromUpload", "/v1/kernel-sets/{name}/builds", "post", {"name": "uploaded"},
         {"dataset": "$response.body#/id", "options": {"report": False}}),
        ("ShowUpload", "/v1/datasets/{dataset_id}", "get", {"dataset_id": "$response.body#/id"}, None),
    ],
    ("/v1/kernel-sets/{name}/builds", "post", "202"): [
        ("FollowJob", "/v1/jobs/{job_id}", "get", {"job_id": "$response.body#/job/id"}, None),
        ("PlanOnBuilt", "/v1/kernel-sets/{name}/versions/{version}/plan", "post",
         {"name": "$request.path.name", "version": "latest"}, None),
        ("CancelJob", "/v1/jobs/{job_id}", "delete", {"job_id": "$response.body#/job/id"}, None),
    ],
    ("/v1/kernel-sets/{name}/versions", "get", "200"): [
        ("PlanOnVersion", "/v1/kernel-sets/{name}/versions/{version}/plan", "post",
         {"name": "$request.path.name", "version": "$response.body#/versions/0/version"}, None),
    ],
}


def add_links(schema: dict[str, Any]) -> None:
    """Add :data:`LINKS` to the responses of ``schema`` (an OpenAPI document), by operationId."""
    paths = schema.get("paths", {})
    for (path, method, status), links in LINKS.items():
        response = paths.get(path, {}).get(method, {}).get("responses", {}).get(status)
        if response is None:
            continue
        out = response.setdefault("links", {})
        for name, target, target_method, parameters, body in links:
            operation = paths.get(target, {}).get(target_method)
            if operation is None or "operationId" not in operation:
                continue
            link: dict[str, Any] = {"operationId": operation["operationId"], "parameters": parameters}
            if body is not None:
                link["requestBody"] = body
            out[name] = link
