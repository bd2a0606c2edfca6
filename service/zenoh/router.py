"""A Zenoh router in one Python process, for replicas and robots to meet at (tests, a lab without Docker).

    python -m service.zenoh.router tcp/127.0.0.1:7447

The Python zenoh package opens a session with ``mode: router``; it listens on the given endpoints only, with
multicast scouting and gossip off (replicas and clients connect to it explicitly). The compose file uses the
``eclipse/zenoh`` router image instead (docker/zenoh-router.json5). Stops on SIGTERM or SIGINT.
"""

from __future__ import annotations

import signal
import sys
import threading
from collections.abc import Sequence

import zenoh

from service.zenoh_config import zenoh_config


def main(argv: Sequence[str] | None = None) -> int:
    listen = list(argv if argv is not None else sys.argv[1:]) or ["tcp/127.0.0.1:7447"]
    stop = threading.Event()
    for sig in (signal.SIGTERM, signal.SIGINT):
        signal.signal(sig, lambda *_: stop.set())
    with zenoh.open(zenoh_config(mode="router", listen=listen)):
        print(f"zenoh router listening on {', '.join(listen)}", file=sys.stderr, flush=True)
        stop.wait()
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
