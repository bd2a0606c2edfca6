"""Service settings from the environment (prefix ``FPCA_``), with the embedded defaults.

``FPCA_HOME`` the store (default ``$XDG_DATA_HOME/fpca`` or ``~/.local/share/fpca``), ``FPCA_DATA`` the
recordings root for server-side datasets (as the CLI reads it), ``FPCA_HOST`` / ``FPCA_PORT`` the HTTP bind
(127.0.0.1:8000), ``FPCA_ZENOH_MODE`` (peer | client | router), ``FPCA_ZENOH_LISTEN`` / ``FPCA_ZENOH_CONNECT``
(comma-separated endpoints; ``none`` disables Zenoh), ``FPCA_TOKEN`` (bearer token that mutating calls then
require; required to bind a non-loopback address), ``FPCA_ROLE`` (primary | mirror), ``FPCA_PRIMARY`` (where
the primary answers, named in a mirror's 409 to a build), upload limits,
``FPCA_RERUN_LIVE`` (``HOST:PORT`` of the live Rerun gRPC stream on loopback, default 127.0.0.1:9877; ``none``
disables it), ``FPCA_INGEST_TIMEOUT_S`` (seconds an ingest trial may stay silent, default 10), and the bounds of
sharing safely (``FPCA_CACHE_BYTES``, ``FPCA_PLAN_DEADLINE_S``, ``FPCA_MAX_PLAN_COST``, ``FPCA_HEADER_TIMEOUT_S``,
``FPCA_UPLOAD_TIMEOUT_S``, ``FPCA_REPLICATION_KEY``: docs/RELIABILITY.md), and the ROS 2 node (docs/ros2.md):
``FPCA_ROS2`` (``on`` starts it; off by default), ``FPCA_ROS_DOMAIN_ID`` (0), ``FPCA_ROS2_NAMESPACE`` (``/``),
``FPCA_ROS2_TRAJECTORY_TOPIC`` (where plans go when a request names no topic; empty: nowhere) and
``FPCA_ROS2_ROUTER`` (the Zenoh router of the ROS 2 graph, default ``tcp/127.0.0.1:7447``).
"""

from __future__ import annotations

import ipaddress
import os
from pathlib import Path
from typing import Literal

from pydantic import Field, field_validator, model_validator
from pydantic_settings import BaseSettings, SettingsConfigDict

DEFAULT_ZENOH_LISTEN = "tcp/127.0.0.1:7447"


def default_home() -> Path:
    base = os.environ.get("XDG_DATA_HOME") or str(Path.home() / ".local" / "share")
    return Path(base) / "fpca"


def is_loopback(host: str) -> bool:
    if host == "localhost":
        return True
    try:
        return ipaddress.ip_address(host).is_loopback
    except ValueError:
        return False


def endpoint_host(endpoint: str) -> str:
    """The host of a Zenoh endpoint (``tcp/127.0.0.1:7447`` -> ``127.0.0.1``, ``tcp/[::1]:7447`` -> ``::1``)."""
    address = endpoint.partition("#")[0].split("/", 1)[-1]
    host = address.rpartition(":")[0] if ":" in address else address
    return host.strip("[]")


class Settings(BaseSettings):
    """Everything the service is configured by; each field is also an ``FPCA_<NAME>`` variable."""

    model_config = SettingsConfigDict(env_prefix="FPCA_", extra="ignore")

    home: Path = Field(default_factory=default_home, description="data directory of the store")
    data: Path | None = Field(default=None, description="recordings root (server-side datasets)")
    host: str = "127.0.0.1"
    port: int = Field(default=8000, ge=0, le=65535)
    zenoh_mode: Literal["peer", "client", "router"] = "peer"
    zenoh_listen: str = DEFAULT_ZENOH_LISTEN
    zenoh_connect: str = ""
    rerun_live: str = Field(default="127.0.0.1:9877", description="live Rerun stream HOST:PORT (loopback) or none")
    token: str | None = None
    role: Literal["primary", "mirror"] = "primary"
    primary: str = Field(default="", description="the primary's address (e.g. its HTTP URL), named by a mirror")
    default_kernel_set: str = "default"
    default_dataset: str = "bandai-namco-2/raise-up-right-hand"
    build_default: bool = Field(default=True, description="build the default kernel set on first start")
    max_upload_bytes: int = Field(default=200 * 1024 * 1024, ge=1, description="total bytes per upload")
    max_upload_file_bytes: int = Field(default=20 * 1024 * 1024, ge=1)
    max_upload_files: int = Field(default=2000, ge=1)
    max_upload_inflated_bytes: int = Field(default=100 * 1024 * 1024, ge=1, description="decompressed, per file")
    max_body_bytes: int = Field(default=4 * 1024 * 1024, ge=1, description="JSON request bodies")
    ingest_timeout_s: float = Field(default=10.0, gt=0, le=86_400, allow_inf_nan=False,
                                    description="how long an ingest trial may stay silent before it is incomplete")
    node_id: str = ""
    # Sharing safely (docs/RELIABILITY.md): what one client can cost the service
    cache_bytes: int = Field(default=512 * 1024 * 1024, ge=1024 * 1024,
                             description="bytes held by every planner, grid and kernel-set cache together")
    plan_deadline_s: float = Field(default=2.0, gt=0, le=3600, allow_inf_nan=False,
                                   description="seconds a plan may compute; past it, a 503 and the lane is free")
    max_plan_cost: int = Field(default=2_000_000_000, ge=1,
                               description="what one plan may cost, in the cost model's multiply-adds "
                                           "(fpca.planning.cost); the default admits the thesis task at 10,000 "
                                           "frames with joint limits on every frame")
    header_timeout_s: float = Field(default=10.0, gt=0, le=3600, allow_inf_nan=False,
                                    description="seconds a client may take to send a request's headers")
    upload_timeout_s: float = Field(default=60.0, gt=0, le=86_400, allow_inf_nan=False,
                                    description="seconds the recordings of one upload may take to check")
    replication_key: str | None = Field(default=None, description="shared by the replicas of one deployment: "
                                                                   "signs version announcements (HMAC-SHA256)")

    # ROS 2 over rmw_zenoh (service/ros2, docs/ros2.md)
    ros2: bool = Field(default=False, description="start the ROS 2 node /fpca (FPCA_ROS2=on)")
    ros_domain_id: int = Field(default=0, ge=0, le=232, description="the ROS domain id (ROS_DOMAIN_ID)")
    ros2_namespace: str = Field(default="/", pattern=r"^/([A-Za-z][A-Za-z0-9_]*(/[A-Za-z][A-Za-z0-9_]*)*)?$",
                                description="the node's namespace (/ or /ns)")
    ros2_trajectory_topic: str = Field(default="", pattern=r"^(/?[A-Za-z~][A-Za-z0-9_/]*)?$",
                                       description="topic plans are published on when a request names none")
    ros2_router: str = Field(default=DEFAULT_ZENOH_LISTEN, description="the Zenoh router of the ROS 2 graph "
                                                                       "(rmw_zenoh's, e.g. ros2 run rmw_zenoh_cpp "
                                                                       "rmw_zenohd)")

    @field_validator("token", "replication_key")
    @classmethod
    def _empty_is_none(cls, v: str | None) -> str | None:
        return v or None

    @field_validator("rerun_live")
    @classmethod
    def _live_on_loopback(cls, v: str) -> str:
        if v.strip().lower() == "none":
            return "none"
        host, sep, port = v.rpartition(":")
        if not sep or not port.isdigit() or not 0 < int(port) < 65536:
            raise ValueError(f"FPCA_RERUN_LIVE={v!r}: expected HOST:PORT or none")
        if not is_loopback(host):
            raise ValueError(f"FPCA_RERUN_LIVE={v!r}: the live recording has no access control, so it binds "
                             "loopback only (127.0.0.1 or ::1)")
        return v

    @model_validator(mode="after")
    def _token_off_loopback(self) -> Settings:
        if not is_loopback(self.host) and not self.token:
            raise ValueError(f"binding {self.host} (not loopback) requires FPCA_TOKEN: mutating calls would be "
                             "open to the network")
        if self.zenoh_enabled and not self.token:
            for endpoint in self.endpoints("listen"):
                if not is_loopback(endpoint_host(endpoint)):
                    raise ValueError(f"Zenoh listening on {endpoint} (not loopback) requires FPCA_TOKEN, as HTTP "
                                     "does: its plans and ingest would be open to the network")
        return self

    @property
    def zenoh_enabled(self) -> bool:
        return self.zenoh_listen.strip().lower() != "none"

    def endpoints(self, which: str) -> list[str]:
        raw = self.zenoh_listen if which == "listen" else self.zenoh_connect
        return [e.strip() for e in raw.split(",") if e.strip() and e.strip().lower() != "none"]
