"""Trials recorded from ``sensor_msgs/msg/JointState`` topics into the ingest store and its live view, through the
same use cases as Zenoh and HTTP ingest (:class:`service.core.ingest.Recorder`: begin, store, end and classify).

A recording is started and ended by the user on ``fpca/v1/ros2/record/{dataset}/{trial}`` (a Zenoh query with a
JSON payload, on the ROS 2 graph's router):

- ``{"start": {"topic": "/joint_states", "joints": ["a", "b", ...], "frame_rate": 100, "units": "rad",
  "label": ..., "classify_with": "name@version", "n_frames": N, "token": ...}}``: subscribe; each JointState
  message is one frame, the ``position`` of ``joints`` in that order (any subset of the message's names, found by
  name in every message). ``units`` is one unit for all joints or one per joint (default rad); ``n_frames``
  ends the trial by itself after that many frames (default: only an end query ends it); ``token`` when the
  service has ``FPCA_TOKEN``. The reply: ``{"dataset", "trial", "state": "receiving", "key"}``.
- ``{"end": true}``: stop subscribing, store the last frames, classify; the reply is the trial event
  (``TrialEventOut``, as on ``fpca/v1/events/trials/...``).

A message without one of the joints, with a position count other than its name count, or with a non-finite
position, and a gap in the publisher's sequence numbers (rmw_zenoh's attachment: a message lost), stop the trial
as ``incomplete`` with the reason (reported on ``fpca/v1/events/errors/{dataset}/{trial}`` as ingest reports
its problems). Frames are written every ``FLUSH_INTERVAL_S``, all recordings in one transaction.
"""

from __future__ import annotations

import logging
import threading
from collections.abc import Callable
from dataclasses import dataclass, field
from typing import Any

import numpy as np
import zenoh

from service.core.errors import ServiceError, conflict, invalid
from service.core.ingest import OpenTrial, Recorder, check_names
from service.ros2 import messages
from service.ros2.keys import Attachment, data_key

log = logging.getLogger("fpca.ros2")
FLUSH_INTERVAL_S = 0.05


@dataclass
class _Recording:
    trial: OpenTrial
    joints: tuple[str, ...]
    n_frames: int | None
    subscriber: Any = None
    token: Any = None  # the subscription's liveliness token (MS)
    next_seq: int = 0  # frames taken
    pending: list[np.ndarray] = field(default_factory=list)
    pending_seq: int = 0  # seq of the first pending frame
    index: tuple[tuple[str, ...], np.ndarray] | None = None  # (a message's names, where the joints are in them)
    last_sequence: dict[bytes, int] = field(default_factory=dict)  # per publisher GID
    done: str | None = None  # "complete", or the reason it stops incomplete
    lock: threading.Lock = field(default_factory=threading.Lock)


class JointStateRecorder:
    """The JointState recordings of one ROS 2 node; :meth:`close` ends open ones as incomplete."""

    def __init__(self, recorder: Recorder, session: zenoh.Session, domain: int, *,
                 resolve: Callable[[str], str] = lambda name: name,
                 announce: Callable[[str], Any] | None = None) -> None:
        """``resolve``: a topic's fully qualified name (the node's namespace); ``announce``: declares the
        liveliness token of a subscription to a (resolved) topic, returns it."""
        self.recorder = recorder
        self.session = session
        self.domain = domain
        self.resolve = resolve
        self.announce = announce
        self._open: dict[tuple[str, str], _Recording] = {}
        self._lock = threading.Lock()
        self._stop = threading.Event()
        self._flusher = threading.Thread(target=self._run, name="fpca-ros2-record", daemon=True)
        self._flusher.start()

    # ------------------------------------------------------------------ control
    def start(self, dataset: str, trial: str, spec: dict[str, Any]) -> dict[str, Any]:
        """Begin a trial and subscribe to its topic; ServiceError naming the field when the start is wrong."""
        check_names(dataset, trial)
        if (dataset, trial) in self._open:
            raise conflict(f"trial {dataset}/{trial} is recording already", field="trial")
        topic, joints, n_frames, start = _start_document(spec)
        topic = self.resolve(topic)
        t = self.recorder.begin(dataset, trial, start)
        rec = _Recording(t, joints, n_frames)
        key = data_key(self.domain, topic, messages.dds_type(messages.JOINT_STATE), "*")  # any hash: Humble's too
        with self._lock:
            self._open[(dataset, trial)] = rec
        try:
            rec.subscriber = self.session.declare_subscriber(key, lambda sample: self._on_sample(rec, sample))
            rec.token = self.announce(topic) if self.announce is not None else None
        except Exception as exc:
            with self._lock:
                self._open.pop((dataset, trial), None)
            self._finish(rec, f"subscribing to {topic} failed: {exc}")
            raise
        log.info("recording %s/%s from %s (%d joints)", dataset, trial, topic, len(joints))
        return {"dataset": dataset, "trial": trial, "state": "receiving", "topic": topic, "key": key}

    def end(self, dataset: str, trial: str) -> dict[str, Any]:
        """End a recording as complete (classified); its trial event."""
        with self._lock:
            rec = self._open.pop((dataset, trial), None)
        if rec is None:
            raise conflict(f"no recording of {dataset}/{trial} is open (it ended, or never started)", field="trial")
        return self._finish(rec, "complete")

    def close(self) -> None:
        self._stop.set()
        self._flusher.join(timeout=30)
        with self._lock:
            left = list(self._open.values())
            self._open.clear()
        for rec in left:
            self._finish(rec, "the service stopped while the trial recorded")

    # ------------------------------------------------------------------ messages (Zenoh's threads)
    def _on_sample(self, rec: _Recording, sample: zenoh.Sample) -> None:
        try:
            msg = messages.deserialize(sample.payload.to_bytes(), messages.JOINT_STATE)
        except Exception as exc:  # noqa: BLE001 - a malformed message stops the trial, reported
            self._fail(rec, ServiceError(422, "invalid_request", f"not a sensor_msgs/msg/JointState in CDR: {exc}"))
            return
        attachment = sample.attachment
        with rec.lock:
            if rec.done is not None:
                return
            try:
                if attachment is not None:
                    self._check_sequence(rec, Attachment.decode(attachment.to_bytes()))
                rec.pending.append(_frame(rec, msg))
            except ServiceError as exc:
                rec.done = exc.body.message
                self.recorder.error(rec.trial.dataset, rec.trial.trial, exc)
                return
            rec.next_seq += 1
            if rec.n_frames is not None and rec.next_seq >= rec.n_frames:
                rec.done = "complete"

    @staticmethod
    def _check_sequence(rec: _Recording, attachment: Attachment) -> None:
        last = rec.last_sequence.get(attachment.gid)
        rec.last_sequence[attachment.gid] = attachment.sequence_number
        if last is not None and attachment.sequence_number != last + 1:
            raise ServiceError(422, "out_of_order", f"the publisher's message {attachment.sequence_number} came "
                                                    f"after {last}: messages missing or out of order (frames are "
                                                    "never glued across a gap)", field="seq")

    def _fail(self, rec: _Recording, exc: ServiceError) -> None:
        with rec.lock:
            if rec.done is None:
                rec.done = exc.body.message
                self.recorder.error(rec.trial.dataset, rec.trial.trial, exc)

    # ------------------------------------------------------------------ the flusher
    def _run(self) -> None:
        while not self._stop.wait(FLUSH_INTERVAL_S):
            try:
                self.flush()
            except Exception:  # noqa: BLE001 - the flusher must keep the other recordings going
                log.exception("storing recorded JointState frames failed")

    def flush(self) -> None:
        """Write every open recording's frames (one transaction); end those that are done."""
        with self._lock:
            open_now = list(self._open.items())
        items, finished = [], []
        for key, rec in open_now:
            with rec.lock:
                batch = _take(rec)
                done = rec.done
            if batch is not None:
                items.append((rec.trial, *batch))
            if done is not None:
                finished.append((key, rec, done))
        self.recorder.store(items)
        for key, rec, done in finished:
            with self._lock:
                self._open.pop(key, None)
            self._finish(rec, done)

    def _finish(self, rec: _Recording, outcome: str) -> dict[str, Any]:
        for declared in (rec.subscriber, rec.token):
            if declared is not None:
                declared.undeclare()
        rec.subscriber = rec.token = None
        with rec.lock:
            rec.done = rec.done or outcome
            batch = _take(rec)
        complete = outcome == "complete"
        event = self.recorder.end(rec.trial, complete, None if complete else outcome,
                                  last=[batch] if batch is not None else [])
        return event.model_dump(by_alias=True, exclude_none=True)


def _take(rec: _Recording) -> tuple[int, np.ndarray] | None:
    """The pending frames of a recording as one batch (first seq, (n, n_joints)), emptied; None when none.
    Called with ``rec.lock`` held."""
    if not rec.pending:
        return None
    batch = (rec.pending_seq, np.vstack(rec.pending))
    rec.pending_seq += len(rec.pending)
    rec.pending = []
    return batch


def _frame(rec: _Recording, msg: Any) -> np.ndarray:
    """The positions of the recording's joints in one JointState message, (n_joints,) float64."""
    names = tuple(msg.name)
    position = np.asarray(msg.position, dtype=np.float64)
    if len(position) != len(names):
        raise ServiceError(422, "invalid_request", f"a JointState with {len(names)} names and {len(position)} "
                                                   "positions", field="position")
    if rec.index is None or rec.index[0] != names:
        where = {n: i for i, n in enumerate(names)}
        missing = [j for j in rec.joints if j not in where]
        if missing:
            raise ServiceError(422, "invalid_request", f"joint(s) {', '.join(missing)} not in the JointState's "
                                                       f"names ({', '.join(names[:10])})", field="joints")
        rec.index = (names, np.array([where[j] for j in rec.joints], dtype=np.intp))
    frame: np.ndarray = position[rec.index[1]]
    if not np.all(np.isfinite(frame)):
        raise ServiceError(422, "invalid_request", f"frame {rec.next_seq}: a non-finite position", field="position")
    return frame


def _start_document(spec: dict[str, Any]) -> tuple[str, tuple[str, ...], int | None, dict[str, Any]]:
    """(topic, joints, n_frames or None, the ingest start document) of a recording's start."""
    allowed = {"topic", "joints", "frame_rate", "units", "label", "classify_with", "n_frames", "token"}
    unknown = sorted(set(spec) - allowed)
    if unknown:
        raise invalid(f"unknown field(s) {', '.join(unknown)} in start (known: {', '.join(sorted(allowed))})",
                      field=f"start.{unknown[0]}")
    topic = spec.get("topic")
    if not isinstance(topic, str) or not topic.strip("/"):
        raise invalid("start.topic names the JointState topic, e.g. /joint_states", field="start.topic")
    joints = spec.get("joints")
    if not isinstance(joints, list) or not joints or not all(isinstance(j, str) and j for j in joints):
        raise invalid("start.joints lists the joint names to record, in the order of the frames",
                      field="start.joints")
    if len(set(joints)) != len(joints):
        raise invalid("start.joints names a joint twice", field="start.joints")
    n_frames = spec.get("n_frames")
    if n_frames is not None and (type(n_frames) is not int or n_frames < 1):
        raise invalid("start.n_frames is a whole number >= 1 (the trial ends after that many frames)",
                      field="start.n_frames")
    units = spec.get("units", "rad")
    start = {"dof_names": joints, "units": [units] * len(joints) if isinstance(units, str) else units,
             "frame_rate": spec.get("frame_rate")}
    start |= {k: spec[k] for k in ("label", "classify_with", "token") if k in spec}
    return topic, tuple(joints), n_frames, start
