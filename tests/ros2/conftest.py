"""The ROS 2 tests' rig: a Zenoh router (the ROS 2 graph's, as ``rmw_zenohd`` would be), one ``fpca serve`` with
``FPCA_ROS2=on`` joined to it over a store holding ``default@1`` (real Bandai raises), and ``zenoh-ros2-sdk``
(a ROS 2 client over Zenoh written elsewhere) set up offline: its message registry reads ``.msg`` files
written from ``rosbags``' Jazzy store (the SDK would otherwise clone message repositories from the network), and
the service definition is the interface package's own ``PlanMotion.srv``."""

from __future__ import annotations

import shutil
from collections.abc import Iterator
from dataclasses import dataclass
from pathlib import Path

import pytest
from rosbags.typesys import Stores, get_typestore

from service.ros2.messages import JOINT_STATE, JOINT_TRAJECTORY
from tests.support.paths import PROJECT_ROOT
from tests.support.service_process import ServiceProcess, start_with_kernel_set
from tests.support.zenoh_cluster import Router, start_router

INTERFACE_SRV = PROJECT_ROOT / "ros2" / "fpca_interfaces" / "srv" / "PlanMotion.srv"  # the ROS package's


@dataclass
class Graph:
    router: Router
    service: ServiceProcess

    @property
    def router_port(self) -> int:
        return int(self.router.endpoint.rsplit(":", 1)[1])


def write_msg_files(folder: Path, names: tuple[str, ...]) -> None:
    """``folder/<pkg>/msg/<Name>.msg`` for ``names`` and every type they nest, from rosbags' Jazzy store."""
    jazzy = get_typestore(Stores.ROS2_JAZZY)
    for name in names:
        text = jazzy.generate_msgdef(name, ros_version=2)[0]
        sections = text.split("=" * 80 + "\n")
        own = [(name, sections[0])] + [(s.split("\n", 1)[0].removeprefix("MSG: "), s.split("\n", 1)[1])
                                       for s in sections[1:]]
        for typename, body in own:
            pkg, short = typename.split("/")[0], typename.split("/")[-1]
            path = folder / pkg / "msg" / f"{short}.msg"
            path.parent.mkdir(parents=True, exist_ok=True)
            path.write_text(body)


@pytest.fixture(scope="session")
def sdk_messages(tmp_path_factory: pytest.TempPathFactory) -> Path:
    """zenoh-ros2-sdk's message folder (its registry is process-wide: made once, before any SDK object)."""
    from zenoh_ros2_sdk.message_registry import get_registry

    folder = tmp_path_factory.mktemp("sdk-messages")
    write_msg_files(folder, (JOINT_TRAJECTORY, JOINT_STATE))
    (folder / "fpca_interfaces" / "srv").mkdir(parents=True)
    shutil.copy(INTERFACE_SRV, folder / "fpca_interfaces" / "srv" / "PlanMotion.srv")
    get_registry(str(folder))
    return folder


@pytest.fixture(scope="session")
def graph(tmp_path_factory: pytest.TempPathFactory, data_root: Path) -> Iterator[Graph]:
    """The router and the service on it (stopped at the end of the session)."""
    root = tmp_path_factory.mktemp("ros2")
    router = start_router(root / "router")
    try:
        svc = start_with_kernel_set(root / "home", data_root, {
            "FPCA_ROS2": "on", "FPCA_ROS2_ROUTER": router.endpoint,
            "FPCA_ROS2_TRAJECTORY_TOPIC": "/arm_controller/joint_trajectory"})
        try:
            yield Graph(router, svc)
        finally:
            svc.stop()
    finally:
        router.stop()
