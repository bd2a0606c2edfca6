"""rmw_zenoh's wire, as its ``docs/design.md`` and ``rmw_zenoh_cpp`` (Jazzy and later) define it.

- Data keys: ``<domain>/<name without the leading />/<DDS type>/<RIHS01 hash>``, e.g.
  ``0/arm_controller/joint_trajectory/trajectory_msgs::msg::dds_::JointTrajectory_/RIHS01_179b...``; a service
  uses its service type (``fpca_interfaces::srv::dds_::PlanMotion_``) and that type's hash.
- Liveliness tokens (the ROS graph: ``ros2 node list``, ``ros2 topic list``, ``ros2 service list``):
  ``@ros2_lv/<domain>/<zid>/<node id>/<entity id>/<kind>/<enclave>/<namespace>/<node>`` for a node (kind ``NN``),
  followed by ``/<name>/<DDS type>/<hash>/<qos>`` for a publisher (``MP``), subscription (``MS``), service
  (``SS``) or client (``SC``); names are mangled (``/`` -> ``%``; the root namespace is ``%``), the enclave is
  ``%`` when none.
- Attachments of every publication, request and reply: int64 sequence number, int64 source timestamp (ns),
  the GID as a sequence of 16 bytes (zenoh-ext's serializer: a one-byte length 16, then the bytes), little-endian.
  A reply carries the request's sequence number and the client's GID.
"""

from __future__ import annotations

import hashlib
import struct
from dataclasses import dataclass

ADMIN_SPACE = "@ros2_lv"
GID_SIZE = 16
# reliable, volatile, keep last 10, no deadline, lifespan or liveliness lease (empty fields: rmw_zenoh's defaults)
DEFAULT_QOS = "::,10:,:,:,,"
_ATTACHMENT = struct.Struct("<qqB")


def mangle(name: str) -> str:
    """A ROS name as one chunk of a liveliness key: ``/`` -> ``%`` (``/`` itself, the root namespace, is ``%``)."""
    return name.replace("/", "%") if name else "%"


def fully_qualified(namespace: str, name: str) -> str:
    """``/ns/name`` of a relative ``name`` in ``namespace``; an absolute ``name`` (``/x``) stays."""
    if name.startswith("/"):
        return name
    return f"{namespace.rstrip('/')}/{name}"


def data_key(domain: int, name: str, dds_type: str, type_hash: str) -> str:
    """The Zenoh key of a topic or service (see the module docstring)."""
    return f"{domain}/{name.strip('/')}/{dds_type}/{type_hash}"


@dataclass(frozen=True)
class NodeId:
    """Who a node is in the graph: its domain, Zenoh session id, node id, namespace (``/`` or ``/ns``) and name."""

    domain: int
    zid: str
    node_id: int
    namespace: str
    name: str
    enclave: str = "%"

    def node_token(self) -> str:
        return (f"{ADMIN_SPACE}/{self.domain}/{self.zid}/{self.node_id}/{self.node_id}/NN/{self.enclave}/"
                f"{mangle(self.namespace if self.namespace != '/' else '')}/{mangle(self.name)}")

    def entity_token(self, entity_id: int, kind: str, name: str, dds_type: str, type_hash: str,
                     qos: str = DEFAULT_QOS) -> str:
        """The token of a publisher (``MP``), subscription (``MS``), service (``SS``) or client (``SC``)."""
        ns = mangle(self.namespace if self.namespace != "/" else "")
        return (f"{ADMIN_SPACE}/{self.domain}/{self.zid}/{self.node_id}/{entity_id}/{kind}/{self.enclave}/{ns}/"
                f"{mangle(self.name)}/{mangle(name)}/{dds_type}/{type_hash}/{qos}")


def gid(token: str) -> bytes:
    """A 16-byte GID for an entity, derived from its liveliness token (unique per entity and session)."""
    return hashlib.sha256(token.encode()).digest()[:GID_SIZE]


@dataclass(frozen=True)
class Attachment:
    """What rmw_zenoh attaches to publications, requests and replies."""

    sequence_number: int
    timestamp_ns: int
    gid: bytes

    def encode(self) -> bytes:
        if len(self.gid) != GID_SIZE:
            raise ValueError(f"a GID has {GID_SIZE} bytes, got {len(self.gid)}")
        return _ATTACHMENT.pack(self.sequence_number, self.timestamp_ns, GID_SIZE) + self.gid

    @classmethod
    def decode(cls, data: bytes) -> Attachment:
        """ValueError when ``data`` is no rmw_zenoh attachment."""
        if len(data) != _ATTACHMENT.size + GID_SIZE or data[16] != GID_SIZE:
            raise ValueError(f"an rmw_zenoh attachment has {_ATTACHMENT.size + GID_SIZE} bytes (sequence number, "
                             f"timestamp, 16-byte GID), got {len(data)}")
        seq, ts, _ = _ATTACHMENT.unpack_from(data)
        return cls(seq, ts, bytes(data[_ATTACHMENT.size:]))
