"""``fpca serve``: uvicorn and the Zenoh node in one process, both opened and closed by the app's lifespan."""

from __future__ import annotations

import logging
import sys
import uuid

import uvicorn

from service.app import create_app
from service.settings import Settings


def banner(settings: Settings) -> str:
    base = f"http://{settings.host}:{settings.port}"
    lines = [f"fpca service (role {settings.role}, node {settings.node_id})",
             f"  store        {settings.home}",
             f"  HTTP API     {base}/v1   docs {base}/docs   metrics {base}/metrics",
             f"  Zenoh        {settings.zenoh_mode}, listening {settings.zenoh_listen or '-'}"
             + (f", connecting {settings.zenoh_connect}" if settings.zenoh_connect else ""),
             f"  recordings   {base}/v1/kernel-sets/{settings.default_kernel_set}/versions/latest/analysis.rrd "
             f"(open with `rerun <file>`)",
             "  live Rerun   "
             + (f"rerun+http://{settings.rerun_live}/proxy (open with `rerun rerun+http://{settings.rerun_live}/proxy`)"
                if settings.rerun_live != "none" else "off"),
             "  stop with Ctrl-C"]
    return "\n".join(lines)


def serve(settings: Settings) -> int:
    logging.basicConfig(level=logging.INFO, format="%(asctime)s %(name)s %(levelname)s %(message)s")
    if not settings.node_id:
        settings = settings.model_copy(update={"node_id": uuid.uuid4().hex[:12]})
    app = create_app(settings)
    print(banner(settings), file=sys.stderr, flush=True)
    config = uvicorn.Config(app, host=settings.host, port=settings.port, log_level="warning", access_log=False,
                            loop="uvloop", http="httptools", lifespan="on")
    server = uvicorn.Server(config)
    server.run()
    return 0
