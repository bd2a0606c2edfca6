"""``fpca serve``: the HTTP API and the Zenoh node over the embedded store (see :mod:`service.serve`)."""

from __future__ import annotations

import argparse
from dataclasses import dataclass
from typing import Any

from fpca.errors import InputError


@dataclass(frozen=True)
class ServeOptions:
    """Overrides of the settings (``FPCA_*``); None keeps the environment's value or the default."""

    host: str | None = None
    port: int | None = None
    data_dir: str | None = None
    data: str | None = None  # the recordings root (FPCA_DATA)
    role: str | None = None
    zenoh_mode: str | None = None
    zenoh_listen: str | None = None
    zenoh_connect: str | None = None
    cache_bytes: int | None = None
    plan_deadline_s: float | None = None
    max_plan_cost: int | None = None
    ros2: dict[str, Any] | None = None  # the ROS 2 node's settings given as flags (add_ros2_flags)

    @classmethod
    def from_args(cls, ns: argparse.Namespace) -> ServeOptions:
        return cls(host=ns.host, port=ns.port, data_dir=ns.data_dir, data=ns.data, role=ns.role,
                   zenoh_mode=ns.zenoh_mode, zenoh_listen=ns.zenoh_listen, zenoh_connect=ns.zenoh_connect,
                   cache_bytes=ns.cache_bytes,
                   plan_deadline_s=ns.plan_deadline, max_plan_cost=ns.max_plan_cost, ros2=ros2_overrides(ns))


TOKEN_NOTE = ("The bearer token is read from FPCA_TOKEN only (a flag would show it in every process list); every "
              "other setting is an FPCA_* variable, the common ones also flags.")


def register(sub: argparse._SubParsersAction[argparse.ArgumentParser]) -> None:
    sv = sub.add_parser("serve", help="the main job: run the service (HTTP API + Zenoh node over the embedded store)",
                        epilog=TOKEN_NOTE)
    sv.add_argument("--host", help="bind address (default 127.0.0.1; FPCA_HOST)")
    sv.add_argument("--port", type=int, help="HTTP port (default 8000; FPCA_PORT)")
    sv.add_argument("--data-dir", "--home", dest="data_dir", metavar="DIR",
                    help="the store's directory (default ~/.local/share/fpca; FPCA_HOME)")
    sv.add_argument("--data", metavar="DIR",
                    help="the recordings root for server-side datasets (default: ../shared/data, the cache; FPCA_DATA)")
    sv.add_argument("--role", choices=["primary", "mirror"],
                    help="primary (builds, the default) or mirror (needs FPCA_REPLICATION_KEY; FPCA_ROLE)")
    sv.add_argument("--zenoh-mode", choices=["peer", "client", "router"], help="FPCA_ZENOH_MODE")
    sv.add_argument("--zenoh-listen", metavar="ENDPOINT", help="e.g. tcp/127.0.0.1:7447, or none (FPCA_ZENOH_LISTEN)")
    sv.add_argument("--zenoh-connect", metavar="ENDPOINT", help="e.g. tcp/router:7447 (FPCA_ZENOH_CONNECT)")
    sv.add_argument("--cache-bytes", type=int, metavar="BYTES",
                    help="bytes of every cache together (default 512 MiB; FPCA_CACHE_BYTES)")
    sv.add_argument("--plan-deadline", type=float, metavar="SECONDS",
                    help="seconds a costly plan may compute (default 2; FPCA_PLAN_DEADLINE_S)")
    sv.add_argument("--max-plan-cost", type=int, metavar="MULTIPLY_ADDS",
                    help="what one plan may cost (default 2e9; FPCA_MAX_PLAN_COST)")
    add_ros2_flags(sv)
    sv.set_defaults(run=lambda ns: run(ServeOptions.from_args(ns)))


def add_ros2_flags(sv: argparse.ArgumentParser) -> None:
    """The ROS 2 node's flags (docs/ros2.md); each overrides its ``FPCA_*`` variable."""
    g = sv.add_argument_group("ROS 2 (rmw_zenoh)")
    g.add_argument("--ros2", choices=["on", "off"], help="start the ROS 2 node /fpca: the PlanMotion service, "
                   "trajectory publishers, JointState recording (default off; FPCA_ROS2)")
    g.add_argument("--ros-domain-id", type=int, metavar="ID", help="the ROS domain id (default 0; FPCA_ROS_DOMAIN_ID)")
    g.add_argument("--ros2-namespace", metavar="NS", help="the node's namespace, / or /ns (default /; "
                   "FPCA_ROS2_NAMESPACE)")
    g.add_argument("--ros2-trajectory-topic", metavar="TOPIC", help="where plans are published when a request "
                   "names no topic, e.g. /arm_controller/joint_trajectory (default: nowhere; "
                   "FPCA_ROS2_TRAJECTORY_TOPIC)")
    g.add_argument("--ros2-router", metavar="ENDPOINT", help="the Zenoh router of the ROS 2 graph (default "
                   "tcp/127.0.0.1:7447; FPCA_ROS2_ROUTER)")


def ros2_overrides(ns: argparse.Namespace) -> dict[str, Any]:
    """The settings the ROS 2 flags give (only those given)."""
    given = {"ros2": None if ns.ros2 is None else ns.ros2 == "on", "ros_domain_id": ns.ros_domain_id,
             "ros2_namespace": ns.ros2_namespace, "ros2_trajectory_topic": ns.ros2_trajectory_topic,
             "ros2_router": ns.ros2_router}
    return {k: v for k, v in given.items() if v is not None}


def run(opts: ServeOptions) -> int:
    from pydantic import ValidationError

    from service.core.errors import pydantic_message
    from service.serve import serve
    from service.settings import Settings

    overrides: dict[str, Any] = {k: v for k, v in {"host": opts.host, "port": opts.port, "home": opts.data_dir,
                                    "data": opts.data, "role": opts.role,
                                    "zenoh_listen": opts.zenoh_listen, "zenoh_connect": opts.zenoh_connect,
                                    "zenoh_mode": opts.zenoh_mode, "cache_bytes": opts.cache_bytes,
                                    "plan_deadline_s": opts.plan_deadline_s,
                                    "max_plan_cost": opts.max_plan_cost}.items() if v is not None}
    overrides |= opts.ros2 or {}
    try:
        settings = Settings(**overrides)
    except ValidationError as exc:
        first = exc.errors()[0]
        raise InputError(pydantic_message(first),
                         field=".".join(str(x) for x in first["loc"]) or "settings") from None
    return serve(settings)
