"""``fpca view``: the Rerun web viewer on loopback, for a recording file or a live stream.

    fpca view out/demo/analysis.rrd                   # a file
    fpca view rerun+http://127.0.0.1:9877/proxy       # the service's live stream (plans as they are made)
    fpca view                                         # a live viewer that `--rerun rerun+http://127.0.0.1:9876/proxy`
                                                      # streams to (fpca analyze / evaluate / plan / demo)

It runs the ``rerun`` binary that ships with rerun-sdk (``--serve-web --bind 127.0.0.1``), prints the page to open
and stops the viewer (its whole process group) on Ctrl-C. Everything binds 127.0.0.1: a recording has no
access control.
"""

from __future__ import annotations

import argparse
import os
import signal
import subprocess
import sys
import urllib.parse
from dataclasses import dataclass
from pathlib import Path

from fpca.errors import InputError
from service.cli.options import positive

LIVE_SCHEMES = ("rerun://", "rerun+http://", "rerun+https://")
LOOPBACK = "127.0.0.1"


@dataclass(frozen=True)
class ViewOptions:
    source: str | None = None  # a file, a live URL, or None: a viewer that SDKs stream to
    port: int = 9876  # the gRPC port (files and streaming SDKs)
    web_port: int = 9090

    @classmethod
    def from_args(cls, ns: argparse.Namespace) -> ViewOptions:
        source = ns.source
        if source is not None and not source.startswith(LIVE_SCHEMES) and not Path(source).is_file():
            raise InputError(f"{source}: no such recording file (or give a rerun+http://HOST:PORT/proxy URL)",
                             source=source)
        return cls(source=source, port=positive(ns.port, "--port"), web_port=positive(ns.web_port, "--web-port"))

    def command(self) -> list[str]:
        """The ``rerun`` invocation (the binary rerun-sdk installs, through its module)."""
        cmd = [sys.executable, "-m", "rerun_cli"]
        if self.source is not None:
            cmd.append(self.source)
        cmd += ["--serve-web", "--bind", LOOPBACK, "--web-viewer-port", str(self.web_port)]
        if self.source is None or not self.source.startswith(LIVE_SCHEMES):
            cmd += ["--port", str(self.port)]
        return cmd

    def page(self) -> str:
        """The web page that shows the source."""
        stream = self.source if self.source is not None and self.source.startswith(LIVE_SCHEMES) \
            else f"rerun+http://{LOOPBACK}:{self.port}/proxy"
        return f"http://{LOOPBACK}:{self.web_port}/?url={urllib.parse.quote(stream, safe='')}"


def register(sub: argparse._SubParsersAction[argparse.ArgumentParser]) -> None:
    v = sub.add_parser("view", help="serve the Rerun web viewer on loopback for a recording or a live stream")
    v.add_argument("source", nargs="?", metavar="FILE|URL",
                   help="an .rrd file, or a live stream rerun+http://HOST:PORT/proxy (the service's: "
                   "rerun+http://127.0.0.1:9877/proxy); none: a viewer `--rerun rerun+http://127.0.0.1:PORT/proxy` "
                   "streams to")
    v.add_argument("--port", type=int, default=9876, help="gRPC port of the viewer's server (default 9876)")
    v.add_argument("--web-port", type=int, default=9090, help="HTTP port of the web viewer (default 9090)")
    v.set_defaults(run=lambda ns: run(ViewOptions.from_args(ns)))


def run(opts: ViewOptions) -> int:
    print(f"Rerun web viewer: open {opts.page()}", flush=True)
    if opts.source is None:
        print(f"  stream to it with --rerun rerun+http://{LOOPBACK}:{opts.port}/proxy", flush=True)
    print("  (Ctrl-C stops it)", flush=True)
    proc = subprocess.Popen(opts.command(), start_new_session=True)
    try:
        return proc.wait()
    except KeyboardInterrupt:
        return 130
    finally:
        if proc.poll() is None:
            os.killpg(proc.pid, signal.SIGTERM)
            try:
                proc.wait(timeout=10)
            except subprocess.TimeoutExpired:
                os.killpg(proc.pid, signal.SIGKILL)
