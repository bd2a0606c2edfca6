"""JointState topics recorded as trials: published by zenoh-ros2-sdk publishers (as a ROS 2 node publishes over
rmw_zenoh: CDR, attachments with sequence numbers, liveliness tokens) through the router, at 100 Hz with 7 joints
each; the recorder takes the joints it is asked for by name, stores the frames bit for bit, ends each trial after
its frames and classifies it as ingest does. The load: 20 such streams at once, 0 frames lost (a lost message
would be a gap in the publisher's sequence numbers: the trial would end incomplete)."""

from __future__ import annotations

import json
import queue
import time
from pathlib import Path
from typing import Any

import numpy as np
import pytest
import zenoh

from fpca.datasets.bandai import load_bandai
from fpca.preprocess import length_normalise
from service.ros2 import messages
from service.zenoh_config import zenoh_config
from tests.ros2.conftest import Graph
from tests.support.ingest_rig import post_json
from tests.support.service_process import http_json, wait_until

N_STREAMS = 20
N_FRAMES = 300  # 3 s at 100 Hz
RATE = 100.0
EXTRA = ["r_wrist_pitch", "r_wrist_yaw", "r_gripper"]  # the robot's other joints, published but not all recorded


def _streams(data_root: Path) -> tuple[list[str], list[np.ndarray]]:
    """The 7 joint names (the arm's 4 DOF first, as the kernel set names them) and per stream the frames
    (N_FRAMES, 7): a real raise length-normalised to 100 Hz x 3 s, and 3 more joints (the next raises' DOF)."""
    trials = list(load_bandai(data_root, styles=["normal"]))[: N_STREAMS + 1]
    arm = [length_normalise(t, N_FRAMES).data for t in trials]
    names = list(trials[0].dof_names) + EXTRA
    return names, [np.hstack([arm[k], arm[k + 1][:, :3]]) for k in range(N_STREAMS)]


def _record(graph: Graph, dataset: str, trial: str, doc: dict[str, Any]) -> dict[str, Any]:
    with zenoh.open(zenoh_config(mode="client", connect=[graph.router.endpoint])) as session:
        replies = list(session.get(f"fpca/v1/ros2/record/{dataset}/{trial}", payload=json.dumps(doc).encode(),
                                   timeout=30))
    assert len(replies) == 1
    ok, err = replies[0].ok, replies[0].err
    answer = ok if ok is not None else err
    assert answer is not None
    body: dict[str, Any] = json.loads(answer.payload.to_bytes())
    return body if ok is not None else {"error": body}


def _trial_events(graph: Graph, dataset: str) -> tuple[zenoh.Session, queue.Queue[dict[str, Any]]]:
    """Trial events of ``dataset`` from the service's own Zenoh node (where ingest announces them)."""
    got: queue.Queue[dict[str, Any]] = queue.Queue()
    session = zenoh.open(zenoh_config(mode="client", connect=[graph.service.zenoh_endpoint]))
    session.declare_subscriber(f"fpca/v1/events/trials/{dataset}/*", lambda s: got.put(json.loads(
        s.payload.to_bytes())))
    return session, got


def _header(publisher: Any, stamp_ns: int) -> Any:
    """A std_msgs/msg/Header of the SDK's own types."""
    types = publisher.session_mgr.store.types
    stamp = types["builtin_interfaces/msg/Time"](sec=stamp_ns // 10**9, nanosec=stamp_ns % 10**9)
    return types["std_msgs/msg/Header"](stamp=stamp, frame_id="")


def _publish(graph: Graph, topics: list[str], names: list[str], frames: list[np.ndarray]) -> None:
    """Each stream's frames as JointState messages, joints in a shuffled order, all streams at 100 Hz."""
    from zenoh_ros2_sdk import ROS2Publisher

    order = [4, 0, 5, 2, 6, 1, 3]  # the recorder finds the joints by name
    publishers = [ROS2Publisher(topic, messages.JOINT_STATE, router_port=graph.router_port) for topic in topics]
    try:
        wait_until(lambda: all(p.pub.matching_status.matching for p in publishers), 60,
                   message="every publisher matched by the recorder's subscriber")
        start = time.monotonic()
        for i in range(N_FRAMES):
            time.sleep(max(0.0, start + i / RATE - time.monotonic()))
            header = _header(publishers[0], time.time_ns())
            for p, f in zip(publishers, frames, strict=True):
                p.publish(header=header, name=[names[j] for j in order], position=f[i, order], velocity=np.zeros(0),
                          effort=np.zeros(0))
    finally:
        for p in publishers:
            p.close()


def _stored(graph: Graph, dataset: str, trial: str) -> np.ndarray:
    status, body = http_json(f"{graph.service.base_url}/v1/datasets/{dataset}/trials/{trial}?format=json")
    assert status == 200, body
    return np.asarray(body["frames"], dtype=np.float64)


def test_twenty_joint_state_streams_are_recorded_bit_for_bit_and_classified(graph: Graph, sdk_messages: Path,
                                                                            data_root: Path) -> None:
    dataset = "ros2-load"
    names, frames = _streams(data_root)
    arm = names[:4]
    topics = [f"/robot{k:02d}/joint_states" for k in range(N_STREAMS)]
    events, got = _trial_events(graph, dataset)
    try:
        for k, topic in enumerate(topics):  # the arm subset of every stream, and all 7 joints of the first
            out = _record(graph, dataset, f"s{k:02d}", {"start": {"topic": topic, "joints": arm,
                                                                  "frame_rate": RATE, "n_frames": N_FRAMES,
                                                                  "label": "normal"}})
            assert out["state"] == "receiving", out
        out = _record(graph, dataset, "all7", {"start": {"topic": topics[0], "joints": names, "frame_rate": RATE,
                                                         "n_frames": N_FRAMES}})
        assert out["state"] == "receiving", out
        from zenoh_ros2_sdk import get_topic_info

        info = get_topic_info(topics[0], router_port=graph.router_port, timeout=5, verbose=True)
        assert info is not None  # the recordings' subscriptions are in the graph (ros2 topic info -v)
        assert sorted((e.node_name, e.type_hash) for e in info.subscribers) == \
            [("fpca", messages.type_hash(messages.JOINT_STATE))] * 2
        _publish(graph, topics, names, frames)
        ended: dict[str, dict[str, Any]] = {}
        while len(ended) < N_STREAMS + 1:
            event = got.get(timeout=120)
            ended[event["trial"]] = event
    finally:
        events.close()
    lost = {t: N_FRAMES - e["n_frames"] for t, e in ended.items() if e["state"] != "complete" or
            e["n_frames"] != N_FRAMES}
    assert lost == {}  # 0 frames lost, every trial complete
    assert _stored(graph, dataset, "all7").tobytes() == frames[0].tobytes()
    for k in range(N_STREAMS):
        stored = _stored(graph, dataset, f"s{k:02d}")
        assert stored.tobytes() == np.ascontiguousarray(frames[k][:, :4]).tobytes()  # bit-identical
        classification = ended[f"s{k:02d}"]["classification"]
        if k < 3:  # as ingest classifies: the class a direct classification of the same frames gives
            status, direct = post_json(f"{graph.service.base_url}/v1/kernel-sets/default/versions/latest/classify",
                                       {"frames": stored.tolist()})
            assert status == 200, direct
            assert classification["class"] == direct["class"]
            assert classification["distances"] == pytest.approx(direct["distances"], rel=1e-12)
        assert classification["kernel_set"]["name"] == "default" and "error" not in classification
    assert "error" in ended["all7"]["classification"]  # 7 joints are not the kernel set's DOF: said, not hidden


def test_a_missing_joint_or_a_bad_start_is_refused_or_reported(graph: Graph, sdk_messages: Path) -> None:
    from zenoh_ros2_sdk import ROS2Publisher

    dataset = "ros2-bad"
    bad = _record(graph, dataset, "t0", {"start": {"topic": "/bad/joint_states", "joints": [], "frame_rate": RATE}})
    assert bad["error"]["status"] == 422 and bad["error"]["field"] == "start.joints"
    bad = _record(graph, dataset, "t0", {"start": {"topic": "/x", "joints": ["a"], "frame_rate": RATE,
                                                   "nframes": 3}})
    assert bad["error"]["field"] == "start.nframes"
    assert _record(graph, dataset, "t0", {"end": True})["error"]["status"] == 409  # nothing recording
    for doc in ({}, {"start": {"topic": "/x"}, "end": True}, {"stop": True}):  # neither a start nor an end
        assert {k: v for k, v in _record(graph, dataset, "t0", doc)["error"].items() if k != "message"} == {
            "status": 422, "code": "invalid_request", "field": "body"}, doc
    wildcard = _record(graph, dataset, "*", {"end": True})["error"]  # one trial's key, never a pattern
    assert (wildcard["status"], wildcard["field"]) == (404, "key"), wildcard
    events, got = _trial_events(graph, dataset)
    publisher = ROS2Publisher("/bad/joint_states", messages.JOINT_STATE, router_port=graph.router_port)
    try:
        out = _record(graph, dataset, "t1", {"start": {"topic": "/bad/joint_states", "joints": ["a", "elbow"],
                                                       "frame_rate": RATE}})
        assert out["state"] == "receiving"
        wait_until(lambda: publisher.pub.matching_status.matching, 60, message="the recorder subscribed")
        publisher.publish(header=_header(publisher, 0), name=["a", "b"],
                          position=np.array([0.1, 0.2]), velocity=np.zeros(0), effort=np.zeros(0))
        event = got.get(timeout=60)
    finally:
        publisher.close()
        events.close()
    assert event["trial"] == "t1" and event["state"] == "incomplete" and "elbow" in event["reason"]
