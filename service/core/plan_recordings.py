"""Recordings of plans asked with ``"record": true``: the ``.rrd`` stored as a blob (its URL goes into the plan
document) and the plan shown on the service's live stream."""

from __future__ import annotations

from fpca.planning import PlanResult
from service.live import LiveRecording
from service.recording import log_plan, plan_recording_bytes
from service.store import Store


class PlanRecordings:
    def __init__(self, store: Store, live: LiveRecording | None) -> None:
        self.store = store
        self.live = live

    def __call__(self, result: PlanResult, plan_id: str) -> str:
        """Store the plan's recording and log it live; returns ``/v1/recordings/{sha256}``."""
        sha = self.store.put_blob(plan_recording_bytes(result, plan_id), "recording")
        live = self.live
        if live is not None:
            live_id = live.next_id(plan_id)
            live.log(lambda stream: log_plan(stream, result, live_id))
        return f"/v1/recordings/{sha}"
