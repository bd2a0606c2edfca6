"""The HTTP API: one router per resource (:mod:`.kernel_sets`, :mod:`.jobs`, :mod:`.datasets`, :mod:`.ingest`,
:mod:`.health`), the error mapping (:mod:`.errors`), what routes depend on (:mod:`.deps`), the OpenAPI
document (:mod:`.openapi`) and :func:`service.api.http.http_app`, which puts them together. Routers only adapt
HTTP to :mod:`service.core`; the process (HTTP + Zenoh over one service) is :mod:`service.app`."""
