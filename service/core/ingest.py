"""The ingest use cases, once, for Zenoh streams and HTTP: begin a trial, store frames, end it (classified and
announced), report bad streams, show and seal datasets, and hand a dataset to a build.

Events (sent to every sink, e.g. the Zenoh node's publisher; JSON):

- ``fpca/v1/events/trials/{dataset}/{trial}``: a trial ended (:class:`~service.schemas.TrialEventOut`, its
  classification inside)
- ``fpca/v1/events/errors/{dataset}/{trial}``: a bad message or stream (the wire's error body plus ``dataset``,
  ``trial``)
- ``fpca/v1/events/ingest/{dataset}/{trial}``: ``{"dataset", "trial", "stored": n}`` after each write (the
  frames now durable; publishers and the benchmark measure latency by it)
"""

from __future__ import annotations

import hmac
import logging
import threading
from collections.abc import Callable, Iterable
from dataclasses import dataclass
from typing import Any, Literal

import numpy as np
import orjson

from fpca.errors import FpcaError, InputError
from fpca.io.bvh import Skeleton
from service.core.classifications import Classifications
from service.core.errors import Document, ServiceError, conflict, invalid, not_found, parse
from service.core.kernel_sets import KernelSets
from service.ingest import live_view
from service.ingest.storage import Batch, IngestStore, SealConflict, TrialConflict, TrialRow
from service.ingest.trials import channel_names, motion_trial, parse_skeleton, trial_bvh, trial_csv
from service.live import LiveRecording
from service.schemas import (
    NAME_RE,
    ClassifyRequestIn,
    ErrorBody,
    IngestDatasetOut,
    IngestStartIn,
    IngestTrialIn,
    TrialClassification,
    TrialEventOut,
    TrialOut,
    parse_ref,
)
from service.settings import Settings
from service.store import Store

log = logging.getLogger("fpca.ingest")
ROOT = "fpca/v1"
RESTART_REASON = "the service stopped while the trial streamed"
Sink = Callable[[str, bytes], None]


@dataclass(frozen=True)
class OpenTrial:
    """What the stream of a begun trial needs to check and log its frames."""

    dataset: str
    trial: str
    n_dof: int
    frame_rate: float
    skeleton: Skeleton | None


class Recorder:
    """Ingest over one service's store. Thread-safe (the store serialises writes; sinks are called in turn).

    Made once per service by the composition root: trials a previous run left streaming become incomplete then."""

    def __init__(self, settings: Settings, store: Store, kernel_sets: KernelSets, classifications: Classifications,
                 live: LiveRecording | None) -> None:
        self.settings = settings
        self.kernel_sets = kernel_sets
        self.classifications = classifications
        self.live = live
        self.storage = IngestStore(store)
        self._sinks: list[Sink] = []
        self._lock = threading.Lock()
        self._live = live_view.LiveBuffer()
        for dataset, trial in self.storage.interrupt_receiving(RESTART_REASON):
            log.warning("trial %s/%s was streaming when the service stopped: kept as incomplete", dataset, trial)

    # ------------------------------------------------------------------ events
    def add_sink(self, sink: Sink) -> Callable[[], None]:
        with self._lock:
            self._sinks.append(sink)
        return lambda: self._remove_sink(sink)

    def _remove_sink(self, sink: Sink) -> None:
        with self._lock:
            if sink in self._sinks:
                self._sinks.remove(sink)

    def emit(self, key: str, doc: dict[str, Any]) -> None:
        payload = orjson.dumps(doc, option=orjson.OPT_SERIALIZE_NUMPY)
        for sink in list(self._sinks):
            try:
                sink(key, payload)
            except Exception:  # noqa: BLE001 - one broken sink must not stop ingest
                log.debug("event sink failed", exc_info=True)

    def error(self, dataset: str, trial: str, exc: ServiceError) -> None:
        """Report a bad message or stream on ``fpca/v1/events/errors/{dataset}/{trial}``."""
        log.warning("ingest %s/%s: %s", dataset, trial, exc.body.message)
        body = exc.body.model_dump(exclude_none=True)
        self.emit(f"{ROOT}/events/errors/{dataset}/{trial}", {**body, "dataset": dataset, "trial": trial})

    # ------------------------------------------------------------------ streams
    def begin(self, dataset: str, trial: str, start: Document | IngestStartIn,
              *, check_token: bool = True) -> OpenTrial:
        """Validate a start document and record the trial as receiving; ServiceError naming the problem."""
        check_names(dataset, trial)
        doc = parse(IngestStartIn, start)
        if check_token:
            check_start_token(doc.token, self.settings.token)
        skeleton = None
        if doc.skeleton is not None:
            try:
                skeleton = parse_skeleton(doc.skeleton, f"{dataset}/{trial} start.skeleton")
            except FpcaError as exc:
                raise invalid(str(exc), field="start.skeleton") from None
            if skeleton.n_channels != len(doc.dof_names):
                raise invalid(f"the skeleton has {skeleton.n_channels} channels but dof_names lists "
                              f"{len(doc.dof_names)} (frames are every channel, e.g. "
                              f"{', '.join(channel_names(skeleton)[:3])}, ...)", field="start.dof_names")
        if doc.classify_with is not None:
            parse_ref(doc.classify_with)
        stored = doc.model_dump(by_alias=True, exclude={"token"}, exclude_none=True)
        try:
            self.storage.begin_trial(dataset, trial, stored)
        except TrialConflict as exc:
            raise conflict(str(exc), field="trial") from None
        live_view.log_start(self.live, dataset, trial, doc.dof_names, skeleton is not None)
        return OpenTrial(dataset, trial, len(doc.dof_names), doc.frame_rate, skeleton)

    def store(self, batches: Iterable[tuple[OpenTrial, int, np.ndarray]]) -> None:
        """Write frame batches ``(trial, first seq, frames)`` in one transaction, then log them live and tell
        how many frames of each trial are stored."""
        items = list(batches)
        if not items:
            return
        self.storage.append(Batch(t.dataset, t.trial, seq, frames) for t, seq, frames in items)
        self._after_store(items)

    def _after_store(self, items: list[tuple[OpenTrial, int, np.ndarray]], ended: OpenTrial | None = None) -> None:
        stored: dict[tuple[str, str], int] = {}
        for t, seq, frames in items:
            self._live.add(t, seq, frames)
            stored[(t.dataset, t.trial)] = seq + len(frames)
        for (dataset, trial), n in stored.items():
            self.emit(f"{ROOT}/events/ingest/{dataset}/{trial}", {"dataset": dataset, "trial": trial, "stored": n})
        try:
            self._live.send(self.live, ended)
        except Exception:  # noqa: BLE001 - the live view is best effort: the frames are stored whatever it does
            log.exception("showing ingested frames live failed")

    def end(self, t: OpenTrial, complete: bool, reason: str | None = None,
            last: list[tuple[int, np.ndarray]] | None = None) -> TrialEventOut:
        """End a trial: its last frames and state in one transaction; a complete trial is classified; the trial
        event goes out."""
        last = last or []
        self.storage.end_trial(t.dataset, t.trial, "complete" if complete else "incomplete", reason,
                               [Batch(t.dataset, t.trial, seq, f) for seq, f in last])
        self._after_store([(t, seq, f) for seq, f in last], ended=t)
        row = self.storage.trial(t.dataset, t.trial)
        assert row is not None
        classification = None
        if complete:
            classification = self.classify(row)
            self.storage.set_classification(t.dataset, t.trial, classification.model_dump(by_alias=True,
                                                                                          exclude_none=True))
        else:
            log.warning("trial %s/%s incomplete after %d frames: %s", t.dataset, t.trial, row.n_frames, reason)
        event = TrialEventOut(dataset=t.dataset, trial=t.trial, state="complete" if complete else "incomplete",
                              n_frames=row.n_frames, reason=reason, classification=classification)
        self.emit(f"{ROOT}/events/trials/{t.dataset}/{t.trial}", event.model_dump(by_alias=True, exclude_none=True))
        return event

    # ------------------------------------------------------------------ classification
    def classify(self, row: TrialRow) -> TrialClassification:
        """The class of a stored trial by ``classify_with`` (or the latest default kernel set), or the error."""
        ref = row.start.get("classify_with") or self.settings.default_kernel_set
        try:
            name, version = parse_ref(ref)
            trial = motion_trial(row, self.frames_of(row))
            ks_row = self.kernel_sets.resolve(name, version)
            ks = self.kernel_sets.kernel_set_of(ks_row)
            if tuple(trial.dof_names) != tuple(ks.dof_names):
                raise invalid(f"the trial's DOF ({', '.join(trial.dof_names[:6])}) are not those of "
                              f"{name}@{ks_row.version} ({', '.join(ks.dof_names)})", field="start.classify_with")
            units: Literal["rad", "deg"] = "deg" if set(trial.units) == {"deg"} else "rad"
            request = ClassifyRequestIn(frames=trial.data.tolist(), units=units)
            found = self.classifications.classify(name, version, request)
        except ServiceError as exc:
            return TrialClassification(error=exc.body)
        except (FpcaError, ValueError) as exc:
            return TrialClassification(error=ErrorBody(code="invalid_request", message=str(exc)))
        except Exception as exc:  # noqa: BLE001 - a bug: the trial stays complete, its classification says so
            log.exception("classifying trial %s/%s failed", row.dataset, row.trial)
            return TrialClassification(error=ErrorBody(code="internal", message=f"classifying failed "
                                                                                f"({type(exc).__name__}); see the "
                                                                                "service log"))
        return TrialClassification(label=found.label, distances=found.distances, scores=found.scores,
                                   outlier=found.outlier, kernel_set=found.kernel_set)

    # ------------------------------------------------------------------ HTTP: a whole trial
    def post_trial(self, dataset: str, body: Document | IngestTrialIn) -> TrialOut:
        """A whole trial in one request: the same start document as a stream, then its frames."""
        doc = parse(IngestTrialIn, body)
        widths = [i for i, f in enumerate(doc.frames) if len(f) != len(doc.start.dof_names)]
        if widths:
            i = widths[0]
            raise invalid(f"frames[{i}]: {len(doc.frames[i])} values for {len(doc.start.dof_names)} dof_names",
                          field=f"frames[{i}]")
        frames = np.asarray(doc.frames, dtype=np.float64)
        t = self.begin(dataset, doc.trial, doc.start, check_token=False)  # HTTP checks the bearer token
        self.end(t, True, last=[(0, frames)])
        return self.trial_out(dataset, doc.trial)

    # ------------------------------------------------------------------ views
    def frames_of(self, row: TrialRow) -> np.ndarray:
        return self.storage.frames(row.dataset, row.trial, len(row.start["dof_names"]))

    def dataset_out(self, name: str) -> IngestDatasetOut | None:
        found = self.storage.dataset(name) or self.storage.dataset_by_id(name)
        if found is None:
            return None
        trials = [trial_out(r) for r in self.storage.trials(found["name"])]
        return IngestDatasetOut(name=found["name"], created_at=found["created_at"],
                                sealed=found["sealed_at"] is not None, id=found["id"], digest=found["digest"],
                                n_trials=len(trials), n_complete=sum(t.state == "complete" for t in trials),
                                n_frames=sum(t.n_frames for t in trials), trials=trials)

    def _row(self, dataset: str, trial: str) -> TrialRow:
        found = self.storage.dataset(dataset) or self.storage.dataset_by_id(dataset)
        row = self.storage.trial(found["name"], trial) if found is not None else None
        if row is None:
            raise not_found(f"no trial {trial!r} in ingest dataset {dataset!r}", field="trial")
        return row

    def stored_trial(self, dataset: str, trial: str) -> tuple[TrialRow, np.ndarray]:
        """A stored trial's row (its start document: DOF names, units, rate, skeleton) and its frames
        (n_frames, n_dof); 404 when there is none (exports such as MCAP bags)."""
        row = self._row(dataset, trial)
        return row, self.frames_of(row)

    def trial_out(self, dataset: str, trial: str) -> TrialOut:
        return trial_out(self._row(dataset, trial))

    def trial_document(self, dataset: str, trial: str, fmt: str) -> tuple[bytes, str]:
        """(body, media type) of a trial as ``json`` (TrialFramesOut), ``csv`` or ``bvh``."""
        row = self._row(dataset, trial)
        frames = self.frames_of(row)
        if fmt == "csv":
            return trial_csv(row, frames).encode(), "text/csv"
        if fmt == "bvh":
            try:
                return trial_bvh(row, frames).encode(), "text/plain"
            except InputError as exc:
                raise ServiceError(422, "invalid_request", exc.reason, field="format") from None
        doc = trial_out(row).model_dump(by_alias=True)
        doc["frames"] = frames
        return orjson.dumps(doc, option=orjson.OPT_SERIALIZE_NUMPY), "application/json"

    def seal(self, dataset: str) -> IngestDatasetOut:
        if self.storage.dataset(dataset) is None:
            raise not_found(f"no ingest dataset {dataset!r}", field="dataset")
        busy = [r.trial for r in self.storage.trials(dataset) if r.state == "receiving"]
        if busy:
            raise conflict(f"trial(s) {', '.join(busy)} still streaming: seal when they end", field="dataset")
        try:
            self.storage.seal(dataset)
        except SealConflict as exc:
            raise conflict(str(exc), field="dataset") from None
        out = self.dataset_out(dataset)
        assert out is not None
        return out

    # ------------------------------------------------------------------ builds
    def build_source(self, dataset: str) -> dict[str, Any] | None:
        """What a build of ``dataset`` (an ingest name or a sealed id) reads: its complete trials (rows and
        frames, handed to the build worker) and their digest; None when it is no ingest dataset."""
        found = self.storage.dataset(dataset) or self.storage.dataset_by_id(dataset)
        if found is None:
            return None
        rows = [r for r in self.storage.trials(found["name"]) if r.state == "complete"]
        if not rows:
            raise invalid(f"ingest dataset {dataset!r} has no complete trials yet", field="dataset")
        digest = found["digest"] or self.storage.digest(found["name"])
        return {"name": found["name"], "digest": digest, "trials": [(r, self.frames_of(r)) for r in rows]}


def trial_out(row: TrialRow) -> TrialOut:
    s = row.start
    return TrialOut(dataset=row.dataset, trial=row.trial, state=row.state, n_frames=row.n_frames,  # type: ignore[arg-type]
                    dof_names=s["dof_names"], units=s["units"], frame_rate=s["frame_rate"], label=s.get("label"),
                    has_skeleton=bool(s.get("skeleton")), started_at=row.started_at, ended_at=row.ended_at,
                    reason=row.reason,
                    classification=TrialClassification.model_validate(row.classification) if row.classification
                    else None)


def check_names(dataset: str, trial: str) -> None:
    for what, value in (("dataset", dataset), ("trial", trial)):
        if not NAME_RE.match(value):
            raise invalid(f"{what} names match [A-Za-z0-9._-]{{1,100}}, got {value!r}", field=what)


def check_start_token(given: str | None, token: str | None) -> None:
    """With ``FPCA_TOKEN`` set, a start message carries it as ``"token"`` (compared in constant time)."""
    if not token:
        return
    if not given:
        raise ServiceError(401, "unauthorized", "this service has a token: the start message must carry "
                                                "\"token\"", field="start.token")
    if not hmac.compare_digest(given.encode(), token.encode()):
        raise ServiceError(403, "forbidden", "the start message's token is not the service's", field="start.token")
