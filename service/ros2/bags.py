"""MCAP bags (rosbag2's default storage; Foxglove, PlotJuggler and ``ros2 bag`` open them) of trials and plans.

A bag here is one ``.mcap`` file, profile ``ros2``: channels with ``ros2msg`` schemas (the message definitions,
dependencies included) and CDR messages (:mod:`.messages`). Its contents:

- a trial: ``sensor_msgs/msg/JointState`` on ``/joint_states``, one message per frame, stamped (header and log
  time) ``start_ns + i / frame_rate``; ``name`` the DOF names, ``position`` the frame (rad, or the trial's units);
- a plan: the ``trajectory_msgs/msg/JointTrajectory`` on ``/fpca/joint_trajectory`` (one message, as the ROS 2
  node publishes it) and its frames as JointState (position, velocity) on ``/fpca/joint_states``, stamped at
  the plan's times, so a plot shows the curves.

:func:`fpca.io.mcap_bag.read_mcap_trial` reads such a bag back as a recording (``fpca analyze``, builds, uploads).
"""

from __future__ import annotations

import gzip
import io
from collections.abc import Sequence
from pathlib import Path
from typing import Any

import numpy as np
from mcap.writer import Writer

from service.ros2 import messages

TRIAL_TOPIC = "/joint_states"
PLAN_TOPIC = "/fpca/joint_trajectory"
PLAN_STATES_TOPIC = "/fpca/joint_states"
LIBRARY = "fpca (mcap, rosbags CDR)"
METADATA = "fpca"  # the metadata record fpca.io.mcap_bag reads


class _Bag:
    """An MCAP file being written in memory: one channel per topic."""

    def __init__(self) -> None:
        self.out = io.BytesIO()
        self.writer = Writer(self.out)
        self.writer.start(profile="ros2", library=LIBRARY)
        self.channels: dict[str, int] = {}
        self.sequence = 0

    def channel(self, topic: str, typename: str) -> int:
        if topic not in self.channels:
            schema = self.writer.register_schema(typename, "ros2msg",
                                                 messages.message_definition(typename).encode())
            self.channels[topic] = self.writer.register_channel(topic, "cdr", schema)
        return self.channels[topic]

    def add(self, topic: str, typename: str, message: Any, time_ns: int) -> None:
        self.sequence += 1
        self.writer.add_message(self.channel(topic, typename), log_time=time_ns, publish_time=time_ns,
                                data=messages.serialize(message, typename), sequence=self.sequence)

    def finish(self) -> bytes:
        self.writer.finish()  # type: ignore[no-untyped-call]
        return self.out.getvalue()


def frame_times_ns(n_frames: int, frame_rate: float, start_ns: int = 0) -> np.ndarray:
    """Stamps (ns, int64) of ``n_frames`` frames at ``frame_rate`` Hz from ``start_ns``."""
    return start_ns + np.round(np.arange(n_frames) * (1e9 / frame_rate)).astype(np.int64)


def trial_bag(names: Sequence[str], frames: np.ndarray, frame_rate: float, *, units: Sequence[str] | None = None,
              skeleton: str | None = None, frame_time: float | None = None, start_ns: int = 0,
              topic: str = TRIAL_TOPIC) -> bytes:
    """The MCAP bytes of a trial: ``frames`` (n_frames, n_dof) as JointState messages named ``names``, and the
    ``fpca`` metadata record the recording reader prefers to the stamps: ``frame_rate`` (exactly), ``units``
    (default rad) and, for motion capture (``names`` every channel of a BVH ``skeleton``, its HIERARCHY text),
    ``skeleton`` and ``frame_time`` (s; default 1 / frame_rate)."""
    frames = np.asarray(frames, dtype=np.float64)
    if frames.ndim != 2 or frames.shape[1] != len(names):
        raise ValueError(f"frames of shape {frames.shape} for {len(names)} names")
    bag = _Bag()
    meta = {"frame_rate": repr(float(frame_rate)), "units": ",".join(units or ["rad"] * len(names))}
    if skeleton:
        meta |= {"skeleton": skeleton, "frame_time": repr(float(frame_time or 1.0 / frame_rate))}
    bag.writer.add_metadata(METADATA, meta)
    for stamp, frame in zip(frame_times_ns(len(frames), frame_rate, start_ns).tolist(), frames, strict=True):
        bag.add(topic, messages.JOINT_STATE, messages.joint_state(names, frame, stamp), stamp)
    return bag.finish()


def plan_bag(plan: dict[str, Any], joint_names: Sequence[str] | None = None, *, start_ns: int = 0) -> bytes:
    """The MCAP bytes of a plan document: its JointTrajectory and its frames as JointState (see the module
    docstring); ``joint_names`` the robot's names of its DOF (default: the plan's)."""
    trajectory = messages.joint_trajectory(plan, joint_names, start_ns)
    bag = _Bag()
    bag.add(PLAN_TOPIC, messages.JOINT_TRAJECTORY, trajectory, start_ns)
    names = list(trajectory.joint_names)
    state = messages.typestore().types[messages.JOINT_STATE]
    empty = np.zeros(0, dtype=np.float64)
    for point, t in zip(trajectory.points, plan["times"], strict=True):
        stamp = start_ns + round(t * 1e9)
        bag.add(PLAN_STATES_TOPIC, messages.JOINT_STATE,
                state(header=messages.header(stamp), name=names, position=point.positions,
                      velocity=point.velocities, effort=empty), stamp)
    return bag.finish()


def recording_bag(path: Path) -> bytes:
    """The MCAP bytes of a recording file: a BVH file (``.bvh`` / ``.bvh.gz``) as motion capture (every channel,
    ``Joint.Channel``, with its skeleton: read back, the same arm trial as the file), any other recording the
    readers know (glove CSV, ...) as its trial's DOF."""
    from fpca.datasets.recordings import read_recording
    from fpca.io.bvh import read_bvh

    if path.name.lower().endswith((".bvh", ".bvh.gz")):
        motion = read_bvh(path)
        channels = [f"{j.name}.{c}" for j in motion.skeleton.joints for c in j.channels]
        return trial_bag(channels, motion.frames, motion.frame_rate, skeleton=_hierarchy_text(path),
                         frame_time=motion.frame_time)
    trials = read_recording(path, label="")
    if len(trials) != 1:
        raise ValueError(f"{path.name} holds {len(trials)} trials; a bag holds one")
    t = trials[0]
    return trial_bag(t.dof_names, t.data, t.frame_rate, units=t.units)


def _hierarchy_text(path: Path) -> str:
    """The HIERARCHY part of a BVH file (plain or gzip), as written (read_bvh checked the whole file)."""
    raw = path.read_bytes()
    text = (gzip.decompress(raw) if raw[:2] == b"\x1f\x8b" else raw).decode("utf-8", errors="replace")
    return text[:text.index("MOTION")]
