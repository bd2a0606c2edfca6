"""The PlanMotion service and the trajectory topic, checked with implementations not written here: the published
RIHS01 type hashes, rosbags (CDR, hashes) and zenoh-ros2-sdk (a ROS 2 client over Zenoh: its own hash
computation, service client, subscriber and graph discovery), through a Zenoh router."""

from __future__ import annotations

import json
import queue
import time
from pathlib import Path
from typing import Any

import numpy as np
import pytest
import zenoh
from rosbags.typesys import Stores, get_typestore

from service.ros2 import messages
from service.ros2.keys import Attachment
from service.zenoh_config import zenoh_config
from tests.ros2.conftest import INTERFACE_SRV, Graph
from tests.support.ingest_rig import post_json
from tests.support.requests import thesis_task

# Published RIHS01 hashes: `ros2 topic info --verbose` on ROS 2 Jazzy (JointTrajectoryController and
# joint_state_broadcaster endpoints) and rmw_zenoh's docs/design.md (rolling: the add_two_ints service key).
PUBLISHED = {
    "trajectory_msgs/msg/JointTrajectory": "RIHS01_179b33eba59d676f6d967ac71fe35e7ca2f64b2f3928f4a018cec115e213796e",
    "sensor_msgs/msg/JointState": "RIHS01_a13ee3a330e346c9d87b5aa18d24e11690752bd33a0350f11c5882bc9179260e",
}
ADD_TWO_INTS = "RIHS01_e118de6bf5eeb66a2491b5bda11202e7b68f198d6f67922cf30364858239c81a"
TOPIC = "/arm_controller/joint_trajectory"
ROBOT_JOINTS = ["r_shoulder_flex", "r_shoulder_abduct", "r_shoulder_rotate", "r_elbow"]


@pytest.mark.parametrize("name", sorted(PUBLISHED))
def test_message_hashes_equal_the_published_ones_and_two_implementations(name: str, sdk_messages: Path) -> None:
    from zenoh_ros2_sdk.message_registry import get_registry
    from zenoh_ros2_sdk.utils import get_type_hash, load_dependencies_recursive

    ours = messages.type_hash(name)
    assert ours == PUBLISHED[name]
    assert get_typestore(Stores.ROS2_JAZZY).hash_rihs01(name) == ours  # rosbags
    pkg, _, short = name.split("/")
    definition = (sdk_messages / pkg / "msg" / f"{short}.msg").read_text()
    deps = load_dependencies_recursive(name, definition, get_registry())
    assert get_type_hash(name, definition, deps) == ours  # zenoh-ros2-sdk's own RIHS01 code


def test_service_hashes_equal_the_published_one_and_the_sdk(sdk_messages: Path) -> None:
    """Our service type descriptions (request, response, event) give rmw_zenoh's published AddTwoInts hash, and
    the PlanMotion hash the SDK computes from the interface package's .srv."""
    from zenoh_ros2_sdk.message_registry import get_registry
    from zenoh_ros2_sdk.utils import compute_service_type_hash, load_dependencies_recursive

    store = get_typestore(Stores.EMPTY)
    store.register({k: v for k, v in messages.typestore().fielddefs.items() if k.startswith(("service_msgs",
                                                                                             "builtin"))})
    store.register(messages.service_types("example_interfaces/srv/AddTwoInts", "int64 a\nint64 b\n---\nint64 sum"))
    assert store.hash_rihs01("example_interfaces/srv/AddTwoInts") == ADD_TWO_INTS
    request, response = INTERFACE_SRV.read_text().split("\n---\n")
    trajectory = (sdk_messages / "trajectory_msgs/msg/JointTrajectory.msg").read_text()
    deps = load_dependencies_recursive(messages.JOINT_TRAJECTORY, trajectory, get_registry())
    deps[messages.JOINT_TRAJECTORY] = trajectory
    assert compute_service_type_hash(messages.PLAN_MOTION, request, response, deps) == \
        messages.type_hash(messages.PLAN_MOTION)


def _http_plan(graph: Graph, request: dict[str, Any]) -> dict[str, Any]:
    status, plan = post_json(f"{graph.service.base_url}/v1/kernel-sets/default/versions/latest/plan", request)
    assert status == 200, plan
    assert isinstance(plan, dict)
    return plan


def _sdk_client(graph: Graph) -> Any:
    from zenoh_ros2_sdk import ROS2ServiceClient

    return ROS2ServiceClient("/fpca/plan_motion", messages.PLAN_MOTION, router_port=graph.router_port, timeout=60)


def _raw_subscriber(graph: Graph, key: str) -> tuple[zenoh.Session, queue.Queue[tuple[bytes, bytes]]]:
    """Samples (payload, attachment) on ``key`` through the router, as any Zenoh program would see them."""
    got: queue.Queue[tuple[bytes, bytes]] = queue.Queue()
    session = zenoh.open(zenoh_config(mode="client", connect=[graph.router.endpoint]))
    session.declare_subscriber(key, lambda s: got.put((s.payload.to_bytes(),
                                                       s.attachment.to_bytes() if s.attachment else b"")))
    return session, got


def test_a_ros2_client_plans_and_the_trajectory_is_published(graph: Graph, sdk_messages: Path,
                                                             data_root: Path) -> None:
    """The SDK's service client calls /fpca/plan_motion; the response's JointTrajectory and the one the SDK's
    subscriber (and a raw Zenoh subscriber, decoding with rosbags) receive are the HTTP plan, bit for bit."""
    from zenoh_ros2_sdk import ROS2Subscriber

    request = thesis_task(data_root)
    http = _http_plan(graph, request)
    seen: queue.Queue[Any] = queue.Queue()
    subscriber = ROS2Subscriber(TOPIC, messages.JOINT_TRAJECTORY, seen.put, router_port=graph.router_port)
    key = f"0/{TOPIC.strip('/')}/{messages.dds_type(messages.JOINT_TRAJECTORY)}/{PUBLISHED[messages.JOINT_TRAJECTORY]}"
    raw, raw_seen = _raw_subscriber(graph, key)
    client = _sdk_client(graph)
    try:
        time.sleep(1.0)  # both subscriptions reach the service's session through the router before it publishes
        response = client.call(kernel_set="default", request_json=json.dumps(request), joint_names=ROBOT_JOINTS,
                               trajectory_topic=TOPIC)
        assert response is not None and response.success, response
        assert response.status == http["status"] and response.kernel_set_version == "default@1"
        assert response.max_residual == http["max_residual"]
        published = seen.get(timeout=30)
        payload, attachment = raw_seen.get(timeout=30)
    finally:
        client.close()
        subscriber.close()
        raw.close()
    decoded = get_typestore(Stores.ROS2_JAZZY).deserialize_cdr(payload, messages.JOINT_TRAJECTORY)  # not ours
    trajectories: list[Any] = [response.trajectory, published, decoded]
    for trajectory in trajectories:
        assert list(trajectory.joint_names) == ROBOT_JOINTS
        for field, key_ in (("positions", "trajectory"), ("velocities", "velocities"),
                            ("accelerations", "accelerations")):
            got = np.array([getattr(p, field) for p in trajectory.points])
            assert got.tobytes() == np.asarray(http[key_], dtype=np.float64).tobytes()  # bit-identical
        times = [p.time_from_start.sec + p.time_from_start.nanosec * 1e-9 for p in trajectory.points]
        np.testing.assert_allclose(times, http["times"], atol=1e-9)
    assert Attachment.decode(attachment).sequence_number >= 1


def test_errors_are_responses_with_the_wire_body(graph: Graph, sdk_messages: Path) -> None:
    client = _sdk_client(graph)
    try:
        bad = client.call(kernel_set="default", request_json=json.dumps({"n_frames": 1}), joint_names=[],
                          trajectory_topic="-")
        missing = client.call(kernel_set="nosuch", request_json=json.dumps({"n_frames": 30, "duration": 1.0}),
                              joint_names=[], trajectory_topic="-")
    finally:
        client.close()
    assert bad is not None and not bad.success and bad.status == "invalid_request"
    body = json.loads(bad.error_json)
    assert body["status"] == 422 and body["field"] == "n_frames" and not bad.trajectory.points
    assert missing is not None and missing.status == "not_found" and json.loads(missing.error_json)["status"] == 404


def test_the_node_its_service_and_publisher_are_in_the_graph(graph: Graph, sdk_messages: Path) -> None:
    """What `ros2 service list -t`, `ros2 topic info -v` and `ros2 node list` read: the SDK's discovery and a
    liveliness query for node tokens."""
    from zenoh_ros2_sdk import get_service_info, get_service_names_and_types, get_topic_info

    services = dict(get_service_names_and_types(router_port=graph.router_port, timeout=5))
    assert services["/fpca/plan_motion"] == [messages.PLAN_MOTION]
    info = get_service_info("/fpca/plan_motion", router_port=graph.router_port, timeout=5, verbose=True)
    assert info is not None
    assert [(s.node_name, s.node_namespace) for s in info.servers] == [("fpca", "/")]
    topic = get_topic_info(TOPIC, router_port=graph.router_port, timeout=5, verbose=True)
    assert topic is not None
    assert [(p.node_name, p.type_hash) for p in topic.publishers] == [("fpca", PUBLISHED[messages.JOINT_TRAJECTORY])]
    with zenoh.open(zenoh_config(mode="client", connect=[graph.router.endpoint])) as session:
        nodes = [str(r.ok.key_expr).split("/") for r in session.liveliness().get("@ros2_lv/0/*/*/*/NN/**",
                                                                                 timeout=5) if r.ok]
    assert [(n[7], n[8]) for n in nodes] == [("%", "fpca")]
