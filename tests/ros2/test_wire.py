"""rmw_zenoh's wire as service/ros2/keys.py writes it, against published examples and zenoh-ext's serializer; the
ROS 2 settings and ``fpca serve`` flags."""

from __future__ import annotations

from pathlib import Path

import pytest
from pydantic import ValidationError
from zenoh.ext import Int64, UInt8, z_deserialize, z_serialize

from service.cli import build_parser
from service.cli.serve import ServeOptions
from service.ros2 import messages
from service.ros2.keys import Attachment, NodeId, data_key, fully_qualified, mangle
from service.settings import Settings
from tests.support.paths import PROJECT_ROOT

# rmw_zenoh docs/design.md (rolling) and a captured graph: a service server's token and the add_two_ints key
SS_TOKEN = ("@ros2_lv/0/f1eec80b0794deb18ff9ee5a0182029d/0/10/SS/%/%/simple_service_server/%add_two_ints/"
            "example_interfaces::srv::dds_::AddTwoInts_/RIHS01_e118de6bf5eeb66a2491b5bda11202e7b68f198d6f67922cf30364858239c81a/"
            "::,10:,:,:,,")
ADD_TWO_INTS_KEY = ("2/add_two_ints/example_interfaces::srv::dds_::AddTwoInts_/"
                    "RIHS01_e118de6bf5eeb66a2491b5bda11202e7b68f198d6f67922cf30364858239c81a")


def test_keys_and_tokens_are_rmw_zenohs() -> None:
    hash_ = ADD_TWO_INTS_KEY.rsplit("/", 1)[1]
    dds = messages.dds_type("example_interfaces/srv/AddTwoInts")
    assert data_key(2, "/add_two_ints", dds, hash_) == ADD_TWO_INTS_KEY
    node = NodeId(0, "f1eec80b0794deb18ff9ee5a0182029d", 0, "/", "simple_service_server")
    assert node.entity_token(10, "SS", "/add_two_ints", dds, hash_) == SS_TOKEN
    assert node.node_token() == "@ros2_lv/0/f1eec80b0794deb18ff9ee5a0182029d/0/0/NN/%/%/simple_service_server"
    spaced = NodeId(3, "ab", 0, "/robot1/arm", "fpca")
    assert spaced.node_token() == "@ros2_lv/3/ab/0/0/NN/%/%robot1%arm/fpca"
    assert mangle("/fpca/plan_motion") == "%fpca%plan_motion"
    assert fully_qualified("/robot1", "fpca/plan_motion") == "/robot1/fpca/plan_motion"
    assert fully_qualified("/", "joint_states") == "/joint_states"
    assert fully_qualified("/robot1", "/joint_states") == "/joint_states"


def test_attachments_are_zenoh_ext_serialized() -> None:
    """rmw_zenoh serializes (int64, int64, 16 x uint8) with zenoh-ext's serializer: the same bytes both ways."""
    gid = bytes(range(16))
    ours = Attachment(5, 1_734_000_000_123_456_789, gid).encode()
    serialized = z_serialize((Int64(5), Int64(1_734_000_000_123_456_789), [UInt8(b) for b in gid]))
    theirs = serialized.to_bytes()
    assert ours == theirs
    assert z_deserialize(tuple[Int64, Int64, list[UInt8]], serialized) == (5, 1_734_000_000_123_456_789, list(gid))
    assert Attachment.decode(theirs) == Attachment(5, 1_734_000_000_123_456_789, gid)
    with pytest.raises(ValueError, match="attachment"):
        Attachment.decode(theirs[:-1])


def test_the_service_definition_is_the_interface_packages() -> None:
    """The .srv the service reads (shipped in the Python package) is the ROS package's, byte for byte."""
    ros_package = PROJECT_ROOT / "ros2" / "fpca_interfaces" / "srv" / "PlanMotion.srv"
    assert messages.SRV_FILE.read_bytes() == ros_package.read_bytes()
    assert messages.SRV_FILE.parent == Path(messages.__file__).parent


def test_serve_flags_give_the_ros2_settings(monkeypatch: pytest.MonkeyPatch) -> None:
    ns = build_parser().parse_args(["serve", "--ros2", "on", "--ros-domain-id", "7", "--ros2-namespace", "/arm",
                                    "--ros2-trajectory-topic", "/arm_controller/joint_trajectory",
                                    "--ros2-router", "tcp/127.0.0.1:7450"])
    overrides = ServeOptions.from_args(ns).ros2
    assert overrides == {"ros2": True, "ros_domain_id": 7, "ros2_namespace": "/arm",
                         "ros2_trajectory_topic": "/arm_controller/joint_trajectory",
                         "ros2_router": "tcp/127.0.0.1:7450"}
    assert ServeOptions.from_args(build_parser().parse_args(["serve"])).ros2 == {}
    monkeypatch.setenv("FPCA_ROS2", "on")
    monkeypatch.setenv("FPCA_ROS_DOMAIN_ID", "12")
    settings = Settings()
    assert settings.ros2 and settings.ros_domain_id == 12 and settings.ros2_namespace == "/"
    monkeypatch.delenv("FPCA_ROS2")
    assert not Settings().ros2  # off unless enabled
    for bad in ({"ros2_namespace": "arm"}, {"ros_domain_id": 300}, {"ros2_trajectory_topic": "bad topic"}):
        with pytest.raises(ValidationError):
            Settings(**bad)
