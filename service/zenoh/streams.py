"""The stream protocol of one trial key, as a state machine: start -> frames (seq checked) -> end.

One :class:`TrialStreams` per node, driven by one thread (the node's ingest worker) so a trial's messages are
handled in arrival order. Frames are buffered per trial and written for all trials together by :meth:`flush`
(one transaction per flush interval, not one per frame).

What each problem does (every one is reported on ``fpca/v1/events/errors/{dataset}/{trial}``):

==========================================  ==================================================================
frames or end before a start                reported (``no_start``); nothing stored
a start on a key used before                reported (``conflict``); the earlier trial is untouched
a bad start (fields, skeleton, token)       reported (``invalid_request`` / ``unauthorized`` / ``forbidden``)
a frame with the wrong number of values,    reported; the trial stops as ``incomplete`` with what arrived
NaN or inf, a number beyond float64 (a
whole number like 10^400), a malformed,
too deeply nested or oversized message
during a trial
a duplicated ``seq`` (already stored)       reported (``duplicate_seq``); the copy is dropped, the trial goes on
a ``seq`` ahead of the next expected one    reported (``out_of_order``: frames missing or out of order); the
(or overlapping stored ones)                trial stops as ``incomplete`` (frames are never glued across a gap)
no message for the timeout, or the          the trial stops as ``incomplete``
publisher's liveliness token gone
anything else that fails while a message    reported (500 ``internal``, the traceback in the service's log); the
is handled (a bug, a failing store)         trial stops as ``incomplete`` with that reason
==========================================  ==================================================================

So no message fails silently: :meth:`TrialStreams.message` raises nothing, and every failure is an error event
(the wire's error body: ``code``, ``message``, ``field``) beside the log line.
"""

from __future__ import annotations

import json
import logging
from collections import OrderedDict
from dataclasses import dataclass, field
from typing import Any

import numpy as np
import orjson

from service.core.errors import ServiceError
from service.core.ingest import OpenTrial, Recorder
from service.schemas import decode_frames

log = logging.getLogger("fpca.ingest")
MAX_SEQ = 2**63 - 1  # the store's integer
GONE_GRACE_S = 1.0  # after the liveliness token goes, wait this long for an ``end`` already on its way
ENDED_MEMORY = 10_000  # ended trial keys remembered to explain late messages once


@dataclass
class _Stream:
    trial: OpenTrial
    last_seen: float
    next_seq: int = 0
    pending: list[tuple[int, np.ndarray]] = field(default_factory=list)
    gone_at: float | None = None


class StreamError(ServiceError):
    """A problem with one message; ``fatal`` ones stop the trial as incomplete."""

    def __init__(self, status: int, code: str, message: str, *, field: str | None = None,
                 fatal: bool = True) -> None:
        super().__init__(status, code, message, field=field)
        self.fatal = fatal


class TrialStreams:
    """The open trials of one node and what to do with each message."""

    def __init__(self, recorder: Recorder, *, timeout_s: float, max_message_bytes: int) -> None:
        self.recorder = recorder
        self.timeout_s = timeout_s
        self.max_message_bytes = max_message_bytes
        self.open: dict[tuple[str, str], _Stream] = {}
        self._ended: OrderedDict[tuple[str, str], bool] = OrderedDict()  # key -> late message reported

    # ------------------------------------------------------------------ messages
    def message(self, dataset: str, trial: str, payload: bytes | int, binary: bool, now: float) -> None:
        """One message on ``fpca/v1/ingest/{dataset}/{trial}`` (``payload`` its bytes, or only its size when the
        subscriber already found it too large)."""
        key = (dataset, trial)
        try:
            size = payload if isinstance(payload, int) else len(payload)
            if size > self.max_message_bytes:
                raise StreamError(413, "too_large", f"a message of {size} bytes; at most {self.max_message_bytes} "
                                                    "(send fewer frames per message)")
            assert isinstance(payload, bytes)
            if binary:
                try:
                    seq, frames = decode_frames(payload)
                except ValueError as exc:
                    raise StreamError(422, "invalid_request", str(exc)) from None
                self._frames(key, seq, frames, now)
                return
            self._json(key, _loads(payload), now)
        except StreamError as exc:
            self._problem(key, exc)
        except Exception as exc:  # noqa: BLE001 - a bug or a failing store: reported all the same, never silent
            log.exception("ingest %s/%s: handling a message failed", dataset, trial)
            self._problem(key, StreamError(500, "internal", f"the message could not be handled "
                                                            f"({type(exc).__name__}); see the service log"))

    def _json(self, key: tuple[str, str], doc: Any, now: float) -> None:
        if not isinstance(doc, dict):
            raise StreamError(422, "invalid_request", "a message is a JSON object: {\"start\": {...}}, "
                                                      "{\"seq\": n, \"values\": [...]} or {\"end\": true}")
        if "start" in doc:
            self._start(key, doc, now)
        elif "end" in doc:
            if doc != {"end": True}:
                raise StreamError(422, "invalid_request", "the end message is exactly {\"end\": true}", field="end")
            self._end(key)
        elif "seq" in doc or "values" in doc:
            seq, frames = _json_frames(doc)
            self._frames(key, seq, frames, now)
        else:
            raise StreamError(422, "invalid_request", f"unknown message with fields {sorted(doc)[:5]}: expected "
                                                      "start, seq + values, or end")

    def _start(self, key: tuple[str, str], doc: dict[str, Any], now: float) -> None:
        if set(doc) != {"start"}:
            raise StreamError(422, "invalid_request", "a start message has only the field start", field="start",
                              fatal=False)
        if key in self.open:
            raise StreamError(409, "conflict", f"trial key {key[0]}/{key[1]} is streaming already: name each trial "
                                               "once", field="trial", fatal=False)
        try:
            trial = self.recorder.begin(key[0], key[1], doc["start"])
        except ServiceError as exc:
            field_name = exc.body.field
            if field_name and not field_name.startswith(("start", "trial", "dataset")):
                field_name = f"start.{field_name}"
            raise StreamError(exc.status, exc.body.code, exc.body.message, field=field_name, fatal=False) from None
        self.open[key] = _Stream(trial, last_seen=now)

    def _frames(self, key: tuple[str, str], seq: int, frames: np.ndarray, now: float) -> None:
        stream = self.open.get(key)
        if stream is None:
            self._not_open(key, "frames")
            return
        stream.last_seen = now
        n, width = frames.shape
        if width != stream.trial.n_dof:
            raise StreamError(422, "invalid_request", f"frame seq {seq}: {width} values for "
                                                      f"{stream.trial.n_dof} dof_names", field="values")
        bad = ~np.isfinite(frames)
        if bad.any():
            f, d = np.argwhere(bad)[0]
            raise StreamError(422, "invalid_request", f"frame seq {seq + int(f)}: non-finite value "
                                                      f"{frames[f, d]} at DOF {int(d)}", field="values")
        if seq + n <= stream.next_seq:
            raise StreamError(409, "duplicate_seq", f"seq {seq} (+{n} frames) again: frames up to seq "
                                                    f"{stream.next_seq - 1} are stored; the copy is dropped",
                              field="seq", fatal=False)
        if seq != stream.next_seq:
            detail = (f"frames {stream.next_seq}..{seq - 1} missing or out of order" if seq > stream.next_seq
                      else f"overlaps stored frames up to seq {stream.next_seq - 1}")
            raise StreamError(422, "out_of_order", f"seq {seq}, expected {stream.next_seq}: {detail}", field="seq")
        stream.pending.append((seq, frames))
        stream.next_seq += n

    def _end(self, key: tuple[str, str]) -> None:
        stream = self.open.pop(key, None)
        if stream is None:
            self._not_open(key, "end")
            return
        self._remember(key)
        self.recorder.end(stream.trial, True, last=[_joined(stream.pending)] if stream.pending else [])

    def _not_open(self, key: tuple[str, str], what: str) -> None:
        if key in self._ended:
            if self._ended[key]:
                return  # reported once already
            self._ended[key] = True
            raise StreamError(409, "conflict", f"{what} for trial {key[0]}/{key[1]}, which has ended (further "
                                               "late messages are dropped silently)", fatal=False)
        row = self.recorder.storage.trial(*key)
        if row is not None:
            self._remember(key, reported=True)
            raise StreamError(409, "conflict", f"{what} for trial {key[0]}/{key[1]}, which is {row.state} "
                                               "(further late messages are dropped silently)", fatal=False)
        raise StreamError(409, "no_start", f"{what} before a start message on {key[0]}/{key[1]}", fatal=False)

    def _problem(self, key: tuple[str, str], exc: StreamError) -> None:
        self.recorder.error(key[0], key[1], exc)
        if exc.fatal and key in self.open:
            self._stop(key, exc.body.message)

    def _stop(self, key: tuple[str, str], reason: str) -> None:
        """End an open trial as incomplete with ``reason`` (its buffered frames kept). When even that fails (the
        store is failing), the trial is dropped here and the next start marks it incomplete."""
        stream = self.open.pop(key)
        self._remember(key)
        try:
            self.recorder.end(stream.trial, False, reason, last=[_joined(stream.pending)] if stream.pending else [])
        except Exception:  # noqa: BLE001 - the store is failing: RESTART_REASON at the next start
            log.exception("ending %s/%s as incomplete failed", *key)

    def _remember(self, key: tuple[str, str], reported: bool = False) -> None:
        self._ended[key] = reported
        while len(self._ended) > ENDED_MEMORY:
            self._ended.popitem(last=False)

    # ------------------------------------------------------------------ time and publishers
    def publisher_gone(self, dataset: str, trial: str, now: float) -> None:
        stream = self.open.get((dataset, trial))
        if stream is not None and stream.gone_at is None:
            stream.gone_at = now

    def flush(self) -> int:
        """Write every open trial's buffered frames (one transaction); returns how many frames."""
        items = [(s.trial, *_joined(s.pending)) for s in self.open.values() if s.pending]
        if not items:
            return 0
        try:
            self.recorder.store(items)
        except Exception as exc:  # noqa: BLE001 - a failed write stops these trials, not the node
            log.exception("storing ingested frames failed")
            for key in {(t.dataset, t.trial) for t, _, _ in items}:
                self.recorder.error(key[0], key[1], ServiceError(500, "internal", f"storing frames failed: {exc}"))
                self.open[key].pending = []  # not written: the trial keeps what was stored before
                self._stop(key, f"storing frames failed: {exc}")
            return 0
        for s in self.open.values():
            s.pending = []
        return sum(len(frames) for _, _, frames in items)

    def expire(self, now: float) -> None:
        """Stop trials whose publisher went away (liveliness lost) or that sent nothing for the timeout."""
        for key, s in list(self.open.items()):
            if s.gone_at is not None and now - s.gone_at >= GONE_GRACE_S:
                reason = "the publisher went away (its liveliness token is gone) before the end message"
            elif now - s.last_seen >= self.timeout_s:
                reason = f"no message for {self.timeout_s:g} s (the publisher stopped?)"
            else:
                continue
            self.recorder.error(key[0], key[1], ServiceError(408, "timeout", reason))
            self._stop(key, reason)

    def close(self, reason: str) -> None:
        """The node stops: buffered frames are written and every open trial ends ``incomplete``."""
        self.flush()
        for key in list(self.open):
            self._stop(key, reason)


def _joined(pending: list[tuple[int, np.ndarray]]) -> tuple[int, np.ndarray]:
    """Consecutive buffered messages of one trial as one batch (first seq, frames): one row, one live log."""
    if len(pending) == 1:
        return pending[0]
    return pending[0][0], np.concatenate([frames for _, frames in pending])


def _loads(payload: bytes) -> Any:
    try:
        return orjson.loads(payload)
    except orjson.JSONDecodeError as exc:
        if "depth limit" in str(exc):  # orjson reads 1024 levels; no message of the protocol has more than 3
            raise StreamError(400, "malformed_json", f"the message is nested too deeply: {exc}") from None
    try:  # orjson rejects NaN and Infinity; the standard parser reads them, so the error can name the frame
        return json.loads(payload)
    except (ValueError, UnicodeDecodeError, RecursionError) as exc:
        raise StreamError(400, "malformed_json", f"the message is not valid JSON: {exc}") from None


def _json_frames(doc: dict[str, Any]) -> tuple[int, np.ndarray]:
    """(seq, frames (n, n_values)) of ``{"seq": n, "values": [...] | [[...], ...]}``."""
    if set(doc) != {"seq", "values"}:
        raise StreamError(422, "invalid_request", f"a frames message has exactly seq and values, got "
                                                  f"{sorted(doc)}", field="values")
    seq, values = doc["seq"], doc["values"]
    if type(seq) is not int or not 0 <= seq <= MAX_SEQ:
        shown = "a whole number beyond 2^63 - 1" if type(seq) is int and seq > 0 else _shown(seq)
        raise StreamError(422, "invalid_request", f"seq must be a whole number from 0 to 2^63 - 1, got {shown}",
                          field="seq")
    if not isinstance(values, list) or not values:
        raise StreamError(422, "invalid_request", "values must be a non-empty list of numbers (one frame) or of "
                                                  "lists (several frames)", field="values")
    rows = values if isinstance(values[0], list) else [values]
    widths = {len(r) if isinstance(r, list) else -1 for r in rows}
    if len(widths) != 1 or -1 in widths:
        lengths = [len(r) if isinstance(r, list) else None for r in rows]
        bad = next(i for i, w in enumerate(lengths) if w != lengths[0] or w is None)
        raise StreamError(422, "invalid_request", f"frame seq {seq + bad}: {lengths[bad]} values where frame seq "
                                                  f"{seq} has {lengths[0]}", field=f"values[{bad}]")
    for i, r in enumerate(rows):
        for j, v in enumerate(r):
            if type(v) is float:
                continue
            if type(v) is not int:
                raise StreamError(422, "invalid_request", f"frame seq {seq + i}: {_shown(v)} is not a number",
                                  field=f"values[{i}]")
            try:
                float(v)
            except OverflowError:  # e.g. 1 followed by 400 zeros: no float64 (whose range ends near 1.8e308)
                raise StreamError(422, "invalid_request", f"frame seq {seq + i}: value {j} is a whole number "
                                                          "beyond float64's range (about 1.8e308)",
                                  field=f"values[{i}]") from None
    return seq, np.asarray(rows, dtype=np.float64)


def _shown(value: Any) -> str:
    """A value of a message as an error names it: short JSON for a scalar, its kind for a list or an object (which
    may be nested hundreds of levels deep)."""
    if isinstance(value, list):
        return f"a list of {len(value)}"
    if isinstance(value, dict):
        return "an object"
    if type(value) is int and abs(value) > MAX_SEQ:
        return "a whole number of more than 19 digits"
    return json.dumps(value)[:40]
