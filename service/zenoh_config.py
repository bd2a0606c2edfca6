"""The one Zenoh session configuration of the project (service, clients, router, tests and benchmarks).

Always explicit: Zenoh's defaults listen on every interface and multicast-scout, and take ~0.5 s to open. Here
scouting is off (no multicast, no gossip) and only the given endpoints are listened on and connected to. Part of
the wire: clients import it beside :mod:`service.schemas`.
"""

from __future__ import annotations

import json
from collections.abc import Sequence
from typing import Any, Literal

import zenoh

Mode = Literal["peer", "client", "router"]


def zenoh_config(*, mode: Mode, listen: Sequence[str] = (), connect: Sequence[str] = ()) -> zenoh.Config:
    """A session configuration: ``mode``, the endpoints it listens on and connects to (``tcp/127.0.0.1:7447``)."""
    if mode not in ("peer", "client", "router"):
        raise ValueError(f"mode is 'peer', 'client' or 'router', got {mode!r}")
    conf: dict[str, Any] = {"mode": mode, "scouting": {"multicast": {"enabled": False}, "gossip": {"enabled": False}}}
    if listen:
        conf["listen"] = {"endpoints": list(listen)}
    if connect:
        conf["connect"] = {"endpoints": list(connect)}
    return zenoh.Config.from_json5(json.dumps(conf))
