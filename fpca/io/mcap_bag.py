"""MCAP bags of ``sensor_msgs/msg/JointState`` as recordings: one bag is one trial (as one BVH file is).

The reader is the format authors' (``mcap``) with its ROS 2 decoder (``mcap_ros2``: ``ros2msg`` schemas, CDR), so
any bag ``ros2 bag record`` writes with the MCAP storage reads here. A trial's frames are the JointState
``position`` arrays of one topic (``/joint_states`` when the bag has several JointState topics, or the one it
has), every message naming the same joints in the same order; its DOF are those names. The frame rate and the
units come from the bag's ``fpca`` metadata record when it has one (bags the service writes:
``{"frame_rate": "30.0", "units": "rad,rad,..."}``), else the rate is estimated from the header stamps (the
median interval) and the units are rad.

A bag of motion capture carries the BVH ``skeleton`` (its HIERARCHY text) and ``frame_time`` in that record too;
its JointState names are then every BVH channel (``Joint.Xrotation``, in file order, degrees and the file's
lengths) and the trial is the arm's 4 DOF as from the BVH file itself (:func:`fpca.io.arm.arm_trial`, the motion
kept for forward kinematics): a BVH recording written as such a bag analyses to the same kernels.
"""

from __future__ import annotations

import struct
from pathlib import Path
from typing import Any

import numpy as np

from fpca.errors import DataNotFoundError, InputError
from fpca.motion import Trial

JOINT_STATE = "sensor_msgs/msg/JointState"
DEFAULT_TOPIC = "/joint_states"
METADATA = "fpca"


def read_mcap_trial(path: str | Path, label: str = "", topic: str | None = None) -> Trial:
    """The trial of a JointState bag (see the module docstring): data (n_messages, n_joints)."""
    from mcap.exceptions import McapError
    from mcap.reader import make_reader
    from mcap_ros2.decoder import DecoderFactory

    path = Path(path)
    if not path.is_file():
        raise DataNotFoundError(f"{path}: no such file")
    try:
        with open(path, "rb") as f:
            reader = make_reader(f, decoder_factories=[DecoderFactory()])
            chosen = _topic(reader, path, topic)
            meta = next((m.metadata for m in reader.iter_metadata() if m.name == METADATA), {})
            names, frames, stamps = _frames(reader.iter_decoded_messages(topics=[chosen]), path)
    except InputError:
        raise
    except (McapError, OSError, ValueError, KeyError, IndexError, EOFError, struct.error) as exc:  # corrupt bytes
        raise InputError(f"not a readable MCAP bag ({type(exc).__name__}: {exc})", source=path) from None
    if meta.get("skeleton"):
        return _arm_trial(meta, frames, path, label)
    rate = float(meta["frame_rate"]) if "frame_rate" in meta else _rate(stamps, path)
    units = tuple(meta["units"].split(",")) if "units" in meta else ("rad",) * len(names)
    return Trial(data=frames, dof_names=names, units=units, frame_rate=rate, label=label, source=str(path),
                 meta={"topic": chosen})


def _arm_trial(meta: dict[str, str], frames: np.ndarray, path: Path, label: str) -> Trial:
    """The arm trial of a motion-capture bag: its frames are the BVH skeleton's channels."""
    from fpca.io.arm import arm_trial
    from fpca.io.bvh import BvhMotion, _HierarchyParser

    skeleton, _ = _HierarchyParser([*meta["skeleton"].splitlines(), "MOTION"], f"{path} (skeleton)").parse()
    if skeleton.n_channels != frames.shape[1]:
        raise InputError(f"the skeleton has {skeleton.n_channels} channels, the JointState messages "
                         f"{frames.shape[1]} positions", source=path, field="skeleton")
    if "frame_time" not in meta:
        raise InputError("a bag with a skeleton names its frame_time (s) in the fpca metadata", source=path,
                         field="frame_time")
    return arm_trial(BvhMotion(skeleton, frames, float(meta["frame_time"]), str(path)), label=label)


def _topic(reader: Any, path: Path, topic: str | None) -> str:
    summary = reader.get_summary()
    if summary is None:
        raise InputError("the bag has no summary (an unfinished recording?)", source=path)
    schemas = summary.schemas
    found = sorted(c.topic for c in summary.channels.values()
                   if c.schema_id in schemas and schemas[c.schema_id].name == JOINT_STATE)
    if topic is not None:
        if topic not in found:
            raise InputError(f"no {JOINT_STATE} topic {topic} (the bag's: {', '.join(found) or 'none'})",
                             source=path, field="topic")
        return topic
    if not found:
        raise InputError(f"the bag has no {JOINT_STATE} topic", source=path)
    return found[0] if len(found) == 1 else (DEFAULT_TOPIC if DEFAULT_TOPIC in found else found[0])


def _frames(decoded: Any, path: Path) -> tuple[tuple[str, ...], np.ndarray, np.ndarray]:
    """(joint names, positions (n, n_joints), header stamps (n,) in ns) of the chosen topic's messages."""
    names: tuple[str, ...] | None = None
    rows: list[np.ndarray] = []
    stamps: list[int] = []
    for i, (_schema, _channel, _message, msg) in enumerate(decoded):
        these = tuple(msg.name)
        if names is None:
            names = these
        elif these != names:
            raise InputError(f"message {i} names joints {', '.join(these[:6])}, message 0 "
                             f"{', '.join(names[:6])}: a trial has one set of joints", source=path, field="name")
        position = np.asarray(msg.position, dtype=np.float64)
        if position.shape != (len(names),):
            raise InputError(f"message {i} has {position.size} positions for {len(names)} joints", source=path,
                             field="position")
        rows.append(position)
        stamps.append(int(msg.header.stamp.sec) * 1_000_000_000 + int(msg.header.stamp.nanosec))
    if names is None or not rows:
        raise InputError("the JointState topic has no messages", source=path)
    return names, np.vstack(rows), np.asarray(stamps, dtype=np.int64)


def _rate(stamps: np.ndarray, path: Path) -> float:
    steps = np.diff(stamps)
    if len(steps) == 0 or np.median(steps) <= 0:
        raise InputError("the frame rate is unknown: the messages' header stamps do not increase (and the bag has "
                         "no fpca metadata)", source=path, field="header.stamp")
    return float(1e9 / np.median(steps))
