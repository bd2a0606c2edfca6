"""Recordings of plans asked with ``"record": true``: the ``.rrd`` stored as a blob (its URL goes into the plan
document) and the plan shown on the service's live stream."""

from __future__ import annotations

from fpca.motion_kernels import ClassKernels
from fpca.planning import PlanResult
from fpca.planning.sampling import SampleSet
from service.live import LiveRecording
from service.recording import LivePlanHistory, plan_recording_bytes
from service.store import Store


class PlanRecordings:
    def __init__(self, store: Store, live: LiveRecording | None) -> None:
        self.store = store
        self.live = live
        self.history = LivePlanHistory()

    def __call__(self, result: PlanResult, plan_id: str, kernels: ClassKernels | None = None,
                 samples: SampleSet | None = None) -> str:
        """Store the plan's recording (beside quintic, ProMP and the class mean of ``kernels``, with its samples'
        fan) and log it live; returns ``/v1/recordings/{sha256}``."""
        drawn = None if samples is None else samples.trajectories
        blob = plan_recording_bytes(result, plan_id, kernels=kernels, samples=drawn)  # in memory: no disk to fill
        sha = self.store.put_blob(blob, "recording")  # StoreFull (507) when the disk has no room
        live = self.live
        if live is not None:
            live.log(lambda stream: self.history.log(stream, result, plan_id, kernels, samples=drawn))
        return f"/v1/recordings/{sha}"
