"""Rerun recordings of what the project computes, one module per recording kind.

- :mod:`.analysis`: every step of ``fpca analyze`` (data, principal postures, functional PCA, motion kernels,
  clusters, recognition), one blueprint tab per step;
- :mod:`.plans`: plans per DOF against the recorded motion and the baselines, velocities, constraints, and the
  skeleton / NAO arm moving with them (held-out evaluation trials, single plans beside quintic, ProMP and the
  class mean, the NAO task, the service's live plans with their history);
- :mod:`.body`: skeletons and NAO's arm in 3D; :mod:`.stream`: sinks (file, live viewer, spawn) and bulk curves.

Timelines everywhere: ``frame``, ``phase`` (normalised time 0..1) and ``t`` (seconds).
"""

from __future__ import annotations

from typing import TYPE_CHECKING

import rerun as rr

from service.recording.analysis import APPLICATION_ID, analysis_blueprint, log_analysis, record_analysis
from service.recording.plans import (
    PLAN_APPLICATION_ID,
    LivePlanHistory,
    plan_comparison,
    plan_recording_bytes,
    record_evaluation_trial,
    record_nao_task,
    record_plans,
)
from service.recording.stream import (
    FRAME,
    PHASE,
    TIME,
    RecordingTarget,
    finish,
    open_target,
    stream_bytes,
)
from service.recording.stream import make_recording as _make_recording

if TYPE_CHECKING:
    from fpca.analysis import AnalysisReport
    from fpca.motion import MotionSet


def make_recording(application_id: str = APPLICATION_ID, recording_id: str | None = None) -> rr.RecordingStream:
    """A recording stream of its own (never the global one), so concurrent jobs cannot mix their data."""
    return _make_recording(application_id, recording_id)


def analysis_recording_bytes(report: AnalysisReport, motion_set_after_preprocess: MotionSet | None = None,
                             raw: MotionSet | None = None) -> bytes:
    """A build's analysis recording (:func:`record_analysis`) as ``.rrd`` bytes."""
    return stream_bytes(APPLICATION_ID, analysis_blueprint(report, motion_set_after_preprocess, raw),
                        lambda rec: log_analysis(rec, report, motion_set_after_preprocess, raw))


__all__ = ["APPLICATION_ID", "FRAME", "PHASE", "PLAN_APPLICATION_ID", "TIME", "LivePlanHistory", "RecordingTarget",
           "analysis_blueprint", "analysis_recording_bytes", "finish", "log_analysis", "make_recording",
           "open_target", "plan_comparison", "plan_recording_bytes", "record_analysis", "record_evaluation_trial",
           "record_nao_task", "record_plans", "stream_bytes"]
