"""The service as the ROS 2 node ``/fpca`` (in ``FPCA_ROS2_NAMESPACE``) over rmw_zenoh, without ROS.

On the ROS 2 graph's Zenoh router (``FPCA_ROS2_ROUTER``, a Zenoh client session of its own, domain
``FPCA_ROS_DOMAIN_ID``):

- the service ``/fpca/plan_motion`` (``fpca_interfaces/srv/PlanMotion``): a request's ``request_json`` is
  planned by the same use case as ``POST .../plan`` and ``fpca/v1/plan/...`` (:meth:`service.core.plans.Plans.answer`),
  the reply carries the plan as a ``trajectory_msgs/msg/JointTrajectory`` (or ``success: false`` with the wire's
  error body), and the trajectory is published on the request's ``trajectory_topic`` or
  ``FPCA_ROS2_TRAJECTORY_TOPIC`` (e.g. ``/arm_controller/joint_trajectory``, which ros2_control's
  JointTrajectoryController follows);
- JointState recordings (:mod:`.recorder`), controlled on ``fpca/v1/ros2/record/{dataset}/{trial}``;
- liveliness tokens for the node, its service, its publishers and its recordings' subscriptions, so
  ``ros2 node list`` / ``ros2 service list`` / ``ros2 topic list`` on a robot with rmw_zenoh show them.

Key expressions, tokens and attachments: :mod:`.keys`; types and CDR: :mod:`.messages`.
"""

from __future__ import annotations

import logging
import threading
import time
from concurrent.futures import Future
from dataclasses import dataclass
from typing import Any

import orjson
import zenoh

from service.core.errors import ServiceError, from_store_error, invalid, not_found
from service.core.service import Service
from service.ros2 import messages
from service.ros2.keys import Attachment, NodeId, data_key, fully_qualified, gid
from service.ros2.node.recorder import JointStateRecorder
from service.schemas import parse_ref
from service.store import StoreError
from service.zenoh_config import zenoh_config

log = logging.getLogger("fpca.ros2")
NODE_NAME = "fpca"
PLAN_SERVICE = "~/plan_motion"
RECORD_KEYS = "fpca/v1/ros2/record/*/*"
NO_TOPIC = "-"


@dataclass
class _Publisher:
    publisher: Any
    token: Any
    gid: bytes
    sequence: int = 0


class Ros2Node:
    """The ROS 2 node of one service process: :meth:`open` declares it, :meth:`close` takes it off the graph."""

    def __init__(self, service: Service) -> None:
        self.service = service
        self.settings = service.settings
        self.session: zenoh.Session | None = None
        self.node: NodeId | None = None
        self.recordings: JointStateRecorder | None = None
        self._declared: list[Any] = []
        self._publishers: dict[str, _Publisher] = {}
        self._lock = threading.Lock()
        self._next_entity = 1

    # ------------------------------------------------------------------ names
    def resolve(self, name: str) -> str:
        """The fully qualified name of a topic or service name of this node (``~/x``: the node's own)."""
        ns = self.settings.ros2_namespace
        if name.startswith("~"):
            return fully_qualified(ns, f"{NODE_NAME}{name[1:]}")
        return fully_qualified(ns, name)

    def _entity(self) -> int:
        with self._lock:
            self._next_entity += 1
            return self._next_entity - 1

    # ------------------------------------------------------------------ lifecycle
    def open(self) -> None:
        s = self.settings
        session = self.session = zenoh.open(zenoh_config(mode="client", connect=[s.ros2_router]))
        self.node = NodeId(s.ros_domain_id, str(session.info.zid()), 0, s.ros2_namespace, NODE_NAME)
        liveliness = session.liveliness()
        service_name = self.resolve(PLAN_SERVICE)
        dds, type_hash = messages.dds_type(messages.PLAN_MOTION), messages.type_hash(messages.PLAN_MOTION)
        self._declared += [
            liveliness.declare_token(self.node.node_token()),
            session.declare_queryable(data_key(s.ros_domain_id, service_name, dds, type_hash), self._on_plan,
                                      complete=True),
            liveliness.declare_token(self.node.entity_token(self._entity(), "SS", service_name, dds, type_hash)),
            session.declare_queryable(RECORD_KEYS, self._on_record),
        ]
        self.recordings = JointStateRecorder(self.service.ingest, session, s.ros_domain_id, resolve=self.resolve,
                                             announce=self._subscription_token)
        if s.ros2_trajectory_topic:
            self.publisher(s.ros2_trajectory_topic)  # on the graph from the start
        log.info("ROS 2 node %s up (domain %d, router %s): service %s", self.resolve(NODE_NAME), s.ros_domain_id,
                 s.ros2_router, service_name)

    def close(self) -> None:
        if self.recordings is not None:
            self.recordings.close()
            self.recordings = None
        items = [*self._declared, *(x for p in self._publishers.values() for x in (p.token, p.publisher))]
        for item in reversed(items):
            try:
                item.undeclare()
            except Exception:  # noqa: BLE001 - closing: nothing left to tell
                log.debug("undeclare failed", exc_info=True)
        self._declared.clear()
        self._publishers.clear()
        if self.session is not None:
            self.session.close()
            self.session = None

    def _subscription_token(self, topic: str) -> Any:
        """The liveliness token (MS) of a recording's JointState subscription to ``topic`` (resolved)."""
        assert self.session is not None and self.node is not None
        key = self.node.entity_token(self._entity(), "MS", topic, messages.dds_type(messages.JOINT_STATE),
                                     messages.type_hash(messages.JOINT_STATE))
        return self.session.liveliness().declare_token(key)

    # ------------------------------------------------------------------ trajectories
    def publisher(self, topic: str) -> _Publisher:
        """The JointTrajectory publisher of a topic (declared, with its liveliness token, on first use)."""
        name = self.resolve(topic)
        with self._lock:
            found = self._publishers.get(name)
        if found is not None:
            return found
        assert self.session is not None and self.node is not None
        dds = messages.dds_type(messages.JOINT_TRAJECTORY)
        type_hash = messages.type_hash(messages.JOINT_TRAJECTORY)
        token_key = self.node.entity_token(self._entity(), "MP", name, dds, type_hash)
        made = _Publisher(self.session.declare_publisher(data_key(self.settings.ros_domain_id, name, dds, type_hash),
                                                         congestion_control=zenoh.CongestionControl.BLOCK,
                                                         reliability=zenoh.Reliability.RELIABLE),
                          self.session.liveliness().declare_token(token_key), gid(token_key))
        with self._lock:
            found = self._publishers.setdefault(name, made)
        if found is not made:  # another thread declared it meanwhile
            made.token.undeclare()
            made.publisher.undeclare()
        return found

    def publish(self, topic: str, trajectory: Any) -> None:
        """Publish a JointTrajectory message on ``topic`` (CDR, with rmw_zenoh's attachment)."""
        pub = self.publisher(topic)
        with self._lock:
            pub.sequence += 1
            sequence = pub.sequence
        attachment = Attachment(sequence, time.time_ns(), pub.gid).encode()
        pub.publisher.put(messages.serialize(trajectory, messages.JOINT_TRAJECTORY), attachment=attachment)

    # ------------------------------------------------------------------ the PlanMotion service
    def _on_plan(self, query: zenoh.Query) -> None:
        """A PlanMotion request: planned now or on the lane; the reply is always sent (an error reply is a
        response with ``success: false``)."""
        request = None
        try:
            payload = query.payload.to_bytes() if query.payload is not None else b""
            request = messages.deserialize(payload, f"{messages.PLAN_MOTION}_Request")
            name, version = _kernel_set(request.kernel_set or self.settings.default_kernel_set)
            if not request.request_json.strip():
                raise invalid("request_json is the plan request document (JSON), e.g. {\"n_frames\": 60, "
                              "\"duration\": 2.0}", field="request_json")
            outcome = self.service.plans.answer(name, version, request.request_json.encode(),
                                                may_write=self.settings.token is None)
        except Exception as exc:  # noqa: BLE001 - replied below
            self._reply(query, request, error=exc)
            return
        if isinstance(outcome, Future):
            outcome.add_done_callback(lambda done: self._reply_done(query, request, done))
        else:
            self._reply(query, request, outcome)

    def _reply_done(self, query: zenoh.Query, request: Any, done: Future[bytes]) -> None:
        error = done.exception()
        self._reply(query, request, done.result() if error is None else None, error=error)

    def _reply(self, query: zenoh.Query, request: Any, document: bytes | None = None, *,
               error: BaseException | None = None) -> None:
        try:
            response = self._response(request, document, error)
            query.reply(query.key_expr, messages.serialize(response, f"{messages.PLAN_MOTION}_Response"),
                        attachment=_reply_attachment(query))
        except Exception:  # noqa: BLE001 - e.g. the session is closing: nobody left to tell
            log.warning("ROS 2 plan_motion: the reply could not be sent", exc_info=True)
        finally:
            query.drop()

    def _response(self, request: Any, document: bytes | None, error: BaseException | None) -> Any:
        """The PlanMotion response of a plan document (published first, when a topic is named) or an error."""
        if error is None and document is not None:
            try:
                plan = orjson.loads(document)
                trajectory = messages.joint_trajectory(plan, list(request.joint_names))
            except ValueError as exc:
                error = invalid(str(exc), field="joint_names")
            else:
                topic = request.trajectory_topic or self.settings.ros2_trajectory_topic
                if topic and topic != NO_TOPIC:
                    self.publish(topic, trajectory)
                ref = plan["kernel_set"]
                return _response(success=True, status=plan["status"], trajectory=trajectory,
                                 max_residual=float(plan["max_residual"]),
                                 kernel_set_version=f"{ref['name']}@{ref.get('version', '')}")
        failure = _service_error(error).without_paths(self.settings)
        return _response(success=False, status=failure.body.code, message=failure.body.message,
                         error_json=failure.json_bytes(with_status=True).decode())

    # ------------------------------------------------------------------ recordings' control
    def _on_record(self, query: zenoh.Query) -> None:
        """``fpca/v1/ros2/record/{dataset}/{trial}``: start or end a JointState recording (JSON)."""
        try:
            parts = str(query.key_expr).split("/")
            if len(parts) != 6 or "*" in str(query.key_expr):
                raise not_found(f"ask one trial's key, {RECORD_KEYS.replace('*/*', '{dataset}/{trial}')}",
                                field="key")
            doc = orjson.loads(query.payload.to_bytes() if query.payload is not None else b"null")
            assert self.recordings is not None
            if isinstance(doc, dict) and set(doc) == {"start"} and isinstance(doc["start"], dict):
                out = self.recordings.start(parts[4], parts[5], doc["start"])
            elif doc == {"end": True}:
                out = self.recordings.end(parts[4], parts[5])
            else:
                raise invalid("send {\"start\": {\"topic\": ..., \"joints\": [...], \"frame_rate\": ...}} or "
                              "{\"end\": true}", field="body")
            query.reply(query.key_expr, orjson.dumps(out), encoding=zenoh.Encoding.APPLICATION_JSON)
        except Exception as exc:  # noqa: BLE001 - every query gets its answer
            if isinstance(exc, orjson.JSONDecodeError):
                exc = ServiceError(400, "malformed_json", f"the payload is not JSON: {exc}")
            failure = _service_error(exc).without_paths(self.settings)
            query.reply_err(failure.json_bytes(with_status=True), encoding=zenoh.Encoding.APPLICATION_JSON)
        finally:
            query.drop()


def _kernel_set(ref: str) -> tuple[str, int | None]:
    try:
        return parse_ref(ref)
    except ValueError as exc:
        raise invalid(str(exc), field="kernel_set") from None


def _service_error(error: BaseException | None) -> ServiceError:
    if isinstance(error, ServiceError):
        return error
    if isinstance(error, StoreError):
        return from_store_error(error)
    log.error("ROS 2 request failed", exc_info=error)
    return ServiceError(500, "internal", f"unexpected {type(error).__name__}; see the service log")


def _response(**fields: Any) -> Any:
    """A PlanMotion response; absent fields empty (an empty trajectory on errors)."""
    types = messages.typestore().types
    defaults: dict[str, Any] = {"success": False, "status": "", "message": "", "error_json": "", "max_residual": 0.0,
                "kernel_set_version": "",
                "trajectory": types[messages.JOINT_TRAJECTORY](header=messages.header(0), joint_names=[], points=[])}
    return types[f"{messages.PLAN_MOTION}_Response"](**(defaults | fields))


def _reply_attachment(query: zenoh.Query) -> bytes | None:
    """The request's sequence number and client GID with a new timestamp (how an rmw_zenoh client correlates)."""
    if query.attachment is None:
        return None
    try:
        request = Attachment.decode(query.attachment.to_bytes())
    except ValueError:
        return None
    return Attachment(request.sequence_number, time.time_ns(), request.gid).encode()
