"""MCAP bags: what the service writes reads back with a second library (rosbags' rosbag2 MCAP storage and CDR),
bags another library writes (rosbags' rosbag2 writer, mcap-ros2-support's writer and CDR encoder) read as
recordings, and real Bandai raises as JointState bags give the kernels of their BVH source."""

from __future__ import annotations

from pathlib import Path
from typing import Any

import numpy as np
import pytest
from rosbags.highlevel import AnyReader
from rosbags.rosbag2 import StoragePlugin, Writer
from rosbags.typesys import Stores, get_typestore

from fpca.datasets.bandai import list_bandai, load_bandai
from fpca.datasets.recordings import load_recordings
from fpca.errors import InputError
from fpca.io.mcap_bag import read_mcap_trial
from fpca.kernel_build import build_kernel_set
from fpca.motion import MotionSet
from service.ros2 import bags, messages

JOINTS = [f"joint_{i}" for i in range(7)]


def _rosbags_read(path: Path) -> dict[str, list[Any]]:
    """Every message of a bag, by topic, decoded by rosbags (its MCAP storage reader and its CDR)."""
    found: dict[str, list[Any]] = {}
    with AnyReader([path], default_typestore=get_typestore(Stores.ROS2_JAZZY)) as reader:
        for connection, _t, raw in reader.messages():
            found.setdefault(connection.topic, []).append(reader.deserialize(raw, connection.msgtype))
    return found


def _rng_frames(n: int = 250) -> np.ndarray:
    return np.random.default_rng(7).normal(size=(n, len(JOINTS)))


def test_a_trial_bag_reads_back_with_rosbags_and_as_a_recording(tmp_path: Path) -> None:
    frames = _rng_frames()
    path = tmp_path / "t.mcap"
    path.write_bytes(bags.trial_bag(JOINTS, frames, 100.0, start_ns=1_700_000_000_000_000_000))
    states = _rosbags_read(path)[bags.TRIAL_TOPIC]
    assert len(states) == len(frames)
    assert np.vstack([s.position for s in states]).tobytes() == frames.tobytes()
    assert all(list(s.name) == JOINTS for s in states)
    assert states[1].header.stamp.nanosec - states[0].header.stamp.nanosec == 10_000_000  # 100 Hz
    trial = read_mcap_trial(path, label="x")  # the mcap library's own ROS 2 CDR decoder
    assert trial.data.tobytes() == frames.tobytes() and trial.dof_names == tuple(JOINTS)
    assert trial.frame_rate == 100.0 and trial.units == ("rad",) * 7


def test_a_plan_bag_reads_back_with_rosbags(tmp_path: Path) -> None:
    n = 40
    rng = np.random.default_rng(3)
    plan = {"trajectory": rng.normal(size=(n, 4)).tolist(), "velocities": rng.normal(size=(n, 4)).tolist(),
            "accelerations": rng.normal(size=(n, 4)).tolist(), "times": (np.arange(n) / 30.0).tolist(),
            "dof_names": ["a", "b", "c", "d"]}
    path = tmp_path / "p.mcap"
    path.write_bytes(bags.plan_bag(plan, ["j1", "j2", "j3", "j4"]))
    found = _rosbags_read(path)
    (trajectory,) = found[bags.PLAN_TOPIC]
    assert list(trajectory.joint_names) == ["j1", "j2", "j3", "j4"]
    for field, key in (("positions", "trajectory"), ("velocities", "velocities"), ("accelerations", "accelerations")):
        assert np.array([getattr(p, field) for p in trajectory.points]).tolist() == plan[key]
    states = found[bags.PLAN_STATES_TOPIC]
    assert np.vstack([s.position for s in states]).tolist() == plan["trajectory"]
    assert np.vstack([s.velocity for s in states]).tolist() == plan["velocities"]


def test_bags_other_libraries_write_read_as_recordings(tmp_path: Path) -> None:
    """rosbags' rosbag2 writer (MCAP storage, a bag folder) and mcap-ros2-support's writer (its own CDR encoder):
    the recording reader gives their values; the frame rate comes from the stamps (no fpca metadata)."""
    from mcap_ros2.writer import Writer as McapRos2Writer

    frames = _rng_frames(120)
    store = get_typestore(Stores.ROS2_JAZZY)
    folder = tmp_path / "rosbags-bag"
    with Writer(folder, version=9, storage_plugin=StoragePlugin.MCAP) as writer:
        conn = writer.add_connection("/arm/joint_states", messages.JOINT_STATE, typestore=store)
        for i, f in enumerate(frames):
            msg = messages.joint_state(JOINTS, f, 5_000_000 * i)  # 200 Hz
            writer.write(conn, 5_000_000 * i, store.serialize_cdr(msg, messages.JOINT_STATE))
    (written,) = folder.glob("*.mcap")
    trial = read_mcap_trial(written)
    assert trial.data.tobytes() == frames.tobytes() and trial.frame_rate == pytest.approx(200.0)

    other = tmp_path / "mcap-ros2.mcap"
    with open(other, "wb") as f, McapRos2Writer(f) as writer:
        schema = writer.register_msgdef(messages.JOINT_STATE, messages.message_definition(messages.JOINT_STATE))
        for i, row in enumerate(frames):
            stamp = {"sec": i // 50, "nanosec": (i % 50) * 20_000_000}  # 50 Hz
            writer.write_message("/joint_states", schema, {"header": {"stamp": stamp, "frame_id": ""},
                                                           "name": JOINTS, "position": row.tolist(),
                                                           "velocity": [], "effort": []}, log_time=i)
    trial = read_mcap_trial(other)
    assert trial.data.tobytes() == frames.tobytes() and trial.frame_rate == pytest.approx(50.0)


def test_a_bag_that_is_no_joint_state_recording_is_refused(tmp_path: Path) -> None:
    (tmp_path / "junk.mcap").write_bytes(b"\x89MCAP0\r\nnot really")
    with pytest.raises(InputError, match="MCAP"):
        read_mcap_trial(tmp_path / "junk.mcap")
    store = get_typestore(Stores.ROS2_JAZZY)
    with Writer(tmp_path / "strings", version=9, storage_plugin=StoragePlugin.MCAP) as writer:
        conn = writer.add_connection("/chatter", "std_msgs/msg/String", typestore=store)
        writer.write(conn, 1, store.serialize_cdr(store.types["std_msgs/msg/String"](data="hi"), "std_msgs/msg/String"))
    (strings,) = (tmp_path / "strings").glob("*.mcap")
    with pytest.raises(InputError, match="no sensor_msgs/msg/JointState topic"):
        read_mcap_trial(strings)
    plan = {"trajectory": [[0.0]] * 5, "velocities": [[0.0]] * 5, "accelerations": [[0.0]] * 5,
            "times": [0.0, 0.1, 0.2, 0.3, 0.4], "dof_names": ["a"]}
    (tmp_path / "plan.mcap").write_bytes(bags.plan_bag(plan))
    with pytest.raises(InputError, match="no sensor_msgs/msg/JointState topic /x"):
        read_mcap_trial(tmp_path / "plan.mcap", topic="/x")
    got = read_mcap_trial(tmp_path / "plan.mcap")  # its one JointState topic: the plan's frames
    assert got.data.shape == (5, 1) and got.frame_rate == pytest.approx(10.0)


def test_real_raises_as_joint_state_bags_give_the_kernels_of_their_bvh_source(tmp_path: Path,
                                                                             data_root: Path) -> None:
    """The Bandai 'normal' and 'elderly' raises, each BVH file written as a JointState bag of its channels (with
    its skeleton) in a folder per style: read back as recordings they are the same trials (arm DOF, rad, the
    motion kept for forward kinematics) and give the same kernels (the same digest) as the BVH files."""
    files = [f for f in list_bandai(data_root) if f.style in ("normal", "elderly")]
    for i, f in enumerate(files):
        path = tmp_path / f.style / f"{i:04d}.mcap"
        path.parent.mkdir(exist_ok=True)
        path.write_bytes(bags.recording_bag(f.path))
    by_bag_order = sorted(range(len(files)), key=lambda i: (files[i].style, i))
    bvh = load_bandai(data_root, styles=["normal", "elderly"])  # the BVH files, as fpca reads them
    source = MotionSet([bvh[i] for i in by_bag_order])
    read = load_recordings(tmp_path)
    assert len(read) == len(source) > 10
    for a, b in zip(source, read, strict=True):
        assert (a.label, a.dof_names, a.units, a.frame_rate) == (b.label, b.dof_names, b.units, b.frame_rate)
        assert a.data.tobytes() == b.data.tobytes()
        assert a.meta["unit"] == b.meta["unit"] and a.meta["arm"] == b.meta["arm"]
    assert build_kernel_set(read).digest == build_kernel_set(source).digest
