"""ROS 2 messages without ROS: the types the service speaks, their RIHS01 type hashes and CDR, by ``rosbags``.

Types: ``trajectory_msgs/msg/JointTrajectory`` (plans), ``sensor_msgs/msg/JointState`` (recordings) and the
service ``fpca_interfaces/srv/PlanMotion`` of ``ros2/fpca_interfaces/srv/PlanMotion.srv`` (its ``_Request``,
``_Response`` and ``_Event`` messages, and the service type whose hash names its Zenoh key).

The definitions are Jazzy's (``rosbags``' ``ROS2_JAZZY`` store; the same for Kilted and Rolling), copied into a
store of their own with one correction: a ``.msg`` ``char`` is ``uint8`` in ROS 2's IDL, so its type id in a type
description is uint8's (``rosbags`` hashes it as a char, which gives service types such as
``example_interfaces/srv/AddTwoInts`` a hash no ROS 2 node uses; with the correction it is the published
``RIHS01_e118de6b...``). CDR is the same either way (one byte).
"""

from __future__ import annotations

import functools
from collections.abc import Sequence
from pathlib import Path
from typing import Any

import numpy as np
from rosbags.typesys import Stores, get_types_from_msg, get_typestore
from rosbags.typesys.store import Typestore

JOINT_TRAJECTORY = "trajectory_msgs/msg/JointTrajectory"
JOINT_STATE = "sensor_msgs/msg/JointState"
PLAN_MOTION = "fpca_interfaces/srv/PlanMotion"
SERVICE_EVENT_INFO = "service_msgs/msg/ServiceEventInfo"
# the service's definition, shipped with the Python package (an installed service has no ros2/ folder); the
# tests check it is the ROS interface package's ros2/fpca_interfaces/srv/PlanMotion.srv, byte for byte
SRV_FILE = Path(__file__).with_name("PlanMotion.srv")
_COPIED = (JOINT_TRAJECTORY, JOINT_STATE, SERVICE_EVENT_INFO)


def _uint8_chars(obj: Any) -> Any:
    """A rosbags field definition with every ``char`` base type as ``uint8`` (ROS 2's IDL mapping)."""
    if isinstance(obj, tuple) and len(obj) == 2 and obj[0] == "char" and isinstance(obj[1], int):
        return ("uint8", obj[1])
    if isinstance(obj, list | tuple):
        return type(obj)(_uint8_chars(o) for o in obj)
    return obj


def _renamed(obj: Any, old: str, new: str) -> Any:
    if isinstance(obj, str):
        return obj.replace(old, new)
    if isinstance(obj, list | tuple):
        return type(obj)(_renamed(o, old, new) for o in obj)
    return obj


def service_types(name: str, definition: str) -> dict[str, Any]:
    """The rosbags definitions of service ``pkg/srv/Name`` from its ``.srv`` text: ``Name_Request``,
    ``Name_Response``, ``Name_Event`` (``info``, ``request[<=1]``, ``response[<=1]``) and the service type itself
    (``request_message``, ``response_message``, ``event_message``), as ROS 2's type descriptions have them."""
    pkg, _, short = name.split("/")
    request, sep, response = definition.partition("\n---")
    if not sep:
        raise ValueError(f"{name}: a .srv has a request and a response separated by ---")
    as_msg = f"{pkg}/msg/{short}"  # rosbags parses messages only: parse as msg, then name them srv
    types: dict[str, Any] = {}
    types.update(get_types_from_msg(request, f"{as_msg}_Request"))
    types.update(get_types_from_msg(response.split("\n", 1)[-1], f"{as_msg}_Response"))
    types.update(get_types_from_msg(f"service_msgs/ServiceEventInfo info\n{short}_Request[<=1] request\n"
                                    f"{short}_Response[<=1] response", f"{as_msg}_Event"))
    types.update(get_types_from_msg(f"{short}_Request request_message\n{short}_Response response_message\n"
                                    f"{short}_Event event_message", as_msg))
    return {_renamed(k, as_msg, name): _renamed(v, as_msg, name) for k, v in types.items()}


def _dependencies(store: Typestore, names: Sequence[str]) -> dict[str, Any]:
    """The field definitions of ``names`` and of every type they nest, from ``store``."""
    found: dict[str, Any] = {}
    todo = list(names)
    while todo:
        name = todo.pop()
        if name in found:
            continue
        found[name] = store.fielddefs[name]
        todo += [n for n in _nested(found[name]) if n not in found]
    return found


def _nested(obj: Any) -> list[str]:
    from rosbags.interfaces import Nodetype

    if isinstance(obj, tuple) and len(obj) == 2 and obj[0] == Nodetype.NAME and isinstance(obj[1], str):
        return [obj[1]]
    if isinstance(obj, list | tuple):
        return [n for o in obj for n in _nested(o)]
    return []


@functools.cache
def typestore() -> Typestore:
    """The service's ROS 2 types (see the module docstring); made once."""
    jazzy = get_typestore(Stores.ROS2_JAZZY)
    store = get_typestore(Stores.EMPTY)
    store.register({k: _uint8_chars(v) for k, v in _dependencies(jazzy, _COPIED).items()})
    store.register(service_types(PLAN_MOTION, SRV_FILE.read_text()))
    return store


def type_hash(name: str) -> str:
    """The RIHS01 hash of a type (``RIHS01_<sha256 hex>``), as rmw_zenoh puts it in key expressions."""
    return typestore().hash_rihs01(name)


def dds_type(name: str) -> str:
    """The DDS type name rmw_zenoh uses in keys: ``pkg/msg/Name`` -> ``pkg::msg::dds_::Name_``."""
    pkg, kind, short = name.split("/")
    return f"{pkg}::{kind}::dds_::{short}_"


def serialize(message: Any, name: str) -> bytes:
    """CDR (little-endian, with its 4-byte encapsulation header) of a message of type ``name``."""
    return bytes(typestore().serialize_cdr(message, name))


def deserialize(payload: bytes, name: str) -> Any:
    return typestore().deserialize_cdr(payload, name)


def stamp(ns: int) -> Any:
    """``builtin_interfaces/msg/Time`` of a time in nanoseconds since the epoch."""
    time_type = typestore().types["builtin_interfaces/msg/Time"]
    return time_type(sec=ns // 1_000_000_000, nanosec=ns % 1_000_000_000)


def duration(seconds: float) -> Any:
    """``builtin_interfaces/msg/Duration`` of ``seconds`` (>= 0), to the nanosecond."""
    ns = round(seconds * 1e9)
    return typestore().types["builtin_interfaces/msg/Duration"](sec=ns // 1_000_000_000,
                                                               nanosec=ns % 1_000_000_000)


def header(ns: int, frame_id: str = "") -> Any:
    return typestore().types["std_msgs/msg/Header"](stamp=stamp(ns), frame_id=frame_id)


def joint_trajectory(plan: dict[str, Any], joint_names: Sequence[str] | None, stamp_ns: int = 0) -> Any:
    """A ``trajectory_msgs/msg/JointTrajectory`` of a plan document (``trajectory``, ``velocities``,
    ``accelerations``: n_frames x n_dof in rad, rad/s, rad/s^2; ``times``: s from the first frame), one point per
    frame. ``joint_names``: the robot's names of the plan's DOF, in order (default: the plan's ``dof_names``).
    ``stamp_ns`` 0 means "start now" to a JointTrajectoryController."""
    names = list(joint_names) if joint_names else list(plan["dof_names"])
    if len(names) != len(plan["dof_names"]):
        raise ValueError(f"{len(names)} joint_names for the plan's {len(plan['dof_names'])} DOF "
                         f"({', '.join(plan['dof_names'])})")
    types = typestore().types
    point = types["trajectory_msgs/msg/JointTrajectoryPoint"]
    empty = np.zeros(0, dtype=np.float64)
    points = [point(positions=np.asarray(p, dtype=np.float64), velocities=np.asarray(v, dtype=np.float64),
                    accelerations=np.asarray(a, dtype=np.float64), effort=empty, time_from_start=duration(t))
              for p, v, a, t in zip(plan["trajectory"], plan["velocities"], plan["accelerations"], plan["times"],
                                    strict=True)]
    return types[JOINT_TRAJECTORY](header=header(stamp_ns), joint_names=names, points=points)


def joint_state(names: Sequence[str], positions: np.ndarray, stamp_ns: int) -> Any:
    """A ``sensor_msgs/msg/JointState`` of one frame: ``positions`` (n_joints,) in rad (or m), no velocity or
    effort."""
    empty = np.zeros(0, dtype=np.float64)
    return typestore().types[JOINT_STATE](header=header(stamp_ns), name=list(names),
                                          position=np.asarray(positions, dtype=np.float64), velocity=empty,
                                          effort=empty)


def message_definition(name: str) -> str:
    """The ROS 2 ``.msg`` text of a type with its dependencies (the schema an MCAP channel carries, ``ros2msg``)."""
    return typestore().generate_msgdef(name, ros_version=2)[0]


def seconds(time: Any) -> float:
    """A ``builtin_interfaces`` Time or Duration in seconds."""
    return float(time.sec) + float(time.nanosec) * 1e-9
