"""Recordings of plans asked with ``"record": true``: the ``.rrd`` stored as a blob (its URL goes into the plan
document) and the plan shown on the service's live stream."""

from __future__ import annotations

import rerun as rr

from fpca.planning import PlanResult
from fpca.planning.sampling import SampleSet
from service.live import LiveRecording
from service.recording import log_plan, plan_recording_bytes
from service.recording.plans import PLAN_ROOT
from service.recording.samples import log_samples, plan_with_samples_bytes
from service.store import Store


class PlanRecordings:
    def __init__(self, store: Store, live: LiveRecording | None) -> None:
        self.store = store
        self.live = live

    def __call__(self, result: PlanResult, plan_id: str, samples: SampleSet | None = None) -> str:
        """Store the plan's recording (with its samples' fan) and log it live; returns ``/v1/recordings/{sha256}``."""
        blob = plan_recording_bytes(result, plan_id) if samples is None else \
            plan_with_samples_bytes(result, plan_id, samples.trajectories)
        sha = self.store.put_blob(blob, "recording")
        live = self.live
        if live is not None:
            live_id = live.next_id(plan_id)

            def show(stream: rr.RecordingStream) -> None:
                log_plan(stream, result, live_id)
                if samples is not None:
                    log_samples(stream, f"{PLAN_ROOT}/{rr.escape_entity_path_part(live_id)}", samples.trajectories,
                                result.dof_names, result.frame_rate)

            live.log(show)
        return f"/v1/recordings/{sha}"
