"""The wire: pydantic models of every request and reply, shared by HTTP (the OpenAPI), Zenoh payloads, the
CLI's ``--request`` files and what ``clients/`` returns.

Strict where lax parsing would accept nonsense: numbers are numbers (``false`` or ``"1"`` is a 422),
booleans are booleans (``"false"`` is a 422), unknown fields are errors. Every problem is reported with
the path of the offending field (``constraints[2].values[1]``).

A plan request document::

    {"class": "normal", "n_frames": 120, "frame_rate": 30, "objective": "map",
     "joint_limits": [[lo, hi], ...] | "nao", "velocity_limits": [...], "units": "rad",
     "constraints": [{"kind": "position", "frame": 0, "values": [..], "name": "start"},
                     {"kind": "velocity", "time": 0.5, "values": [0, null, 0, 0]}]}

Angles in rad (``"units": "deg"`` switches values and limits to degrees); ``null`` leaves a joint free.
"""

from __future__ import annotations

import re
import struct
from typing import Annotated, Any, Literal

import numpy as np
import numpy.typing as npt
from pydantic import (
    BaseModel,
    ConfigDict,
    Field,
    SerializerFunctionWrapHandler,
    StringConstraints,
    model_serializer,
    model_validator,
)

API_PREFIX = "/v1"
NAME_PATTERN = r"^[A-Za-z0-9._-]{1,100}$"
NAME_RE = re.compile(NAME_PATTERN)
# kernel-set names: lower case, a letter or digit first (never "." or ".."), at most 64 characters
KERNEL_SET_NAME_PATTERN = r"^[a-z0-9][a-z0-9._-]{0,63}$"
KERNEL_SET_NAME_RE = re.compile(KERNEL_SET_NAME_PATTERN)

Number = Annotated[float, Field(strict=True, allow_inf_nan=False)]
Positive = Annotated[float, Field(strict=True, gt=0, allow_inf_nan=False)]
NonNegative = Annotated[float, Field(strict=True, ge=0, allow_inf_nan=False)]
# Plan numbers are bounded where the planner's arithmetic stays finite: values in rad, rad/s, rad/s^2 (or deg) up
# to 1e6, frame rates and durations from 1 ms to 1e6 (s or Hz), mix weights (relative) up to 1e6. Outside them
# a plan would be inf or NaN (weights near 1e308 made the eigen-solver fail; a 1e-300 s duration overflowed).
PLAN_VALUE_MAX = 1e6
PlanValue = Annotated[float, Field(strict=True, ge=-PLAN_VALUE_MAX, le=PLAN_VALUE_MAX, allow_inf_nan=False)]
PlanWeight = Annotated[float, Field(strict=True, ge=0, le=PLAN_VALUE_MAX, allow_inf_nan=False)]
PlanScale = Annotated[float, Field(strict=True, ge=1e-3, le=PLAN_VALUE_MAX, allow_inf_nan=False)]
PlanSpeed = Annotated[float, Field(strict=True, gt=0, le=PLAN_VALUE_MAX, allow_inf_nan=False)]
Count = Annotated[int, Field(strict=True, ge=0)]
Name = Annotated[str, StringConstraints(pattern=NAME_PATTERN)]
Objective = Literal["map", "velocity", "mix", "warp"]
Kind = Literal["position", "velocity", "acceleration"]
JobState = Literal["queued", "running", "succeeded", "failed", "cancelled", "interrupted"]


class WireModel(BaseModel):
    """Strict, closed models: unknown fields are errors, no coercion between types."""

    model_config = ConfigDict(extra="forbid", strict=True, populate_by_name=True)


# ------------------------------------------------------------------------------------------ errors


class ErrorBody(WireModel):
    """Every error, on every transport. Over Zenoh the body also carries the HTTP ``status`` it would have had."""

    code: str = Field(description="machine-readable slug: invalid_request, malformed_json, not_found, too_large, "
                                  "unauthorized, forbidden, conflict, infeasible, unavailable, internal")
    message: str = Field(description="what is wrong, for a person")
    field: str | None = Field(default=None, description="path of the offending field, e.g. constraints[2].values")
    constraint: str | None = Field(default=None, description="the constraint or limit that cannot be met")
    status: int | None = Field(default=None, description="HTTP status (Zenoh error replies only)")


# ------------------------------------------------------------------------------------------ plan


class ConstraintIn(WireModel):
    """An equality constraint in joint space at one instant: a frame index or a normalised time in [0, 1]."""

    kind: Kind = "position"
    frame: Annotated[int, Field(strict=True, ge=0)] | None = None
    time: Annotated[float, Field(strict=True, ge=0, le=1, allow_inf_nan=False)] | None = None
    values: list[PlanValue | None] = Field(description="one value per DOF (rad, rad/s, rad/s^2 or deg...); "
                                                    "null leaves that joint free", min_length=1, max_length=64)
    name: Annotated[str, Field(max_length=200)] = ""

    @model_validator(mode="after")
    def _one_instant(self) -> ConstraintIn:
        if (self.frame is None) == (self.time is None):
            raise ValueError("give exactly one of frame or time")
        return self


MAX_SAMPLES = 100  # samples a plan request may ask for (fpca.planning.sampling.MAX_SAMPLES)


class SamplesIn(WireModel):
    """Sampled plans beside the plan: ``n`` draws of the class's score prior conditioned on the request's
    constraints (each meets every constraint exactly and every limit on every frame); the same ``seed`` gives
    the same samples on every transport."""

    n: Annotated[int, Field(strict=True, ge=1, le=MAX_SAMPLES)] = Field(description=f"samples, 1 to {MAX_SAMPLES}")
    seed: Annotated[int, Field(strict=True, ge=0, le=2**63 - 1)] = Field(
        default=0, description="seed of the draws (a non-negative integer)")


class PlanRequestIn(WireModel):
    """A plan request: the task's constraints, limits and the objective, for one motion class."""

    label: Name | None = Field(default=None, alias="class", description="motion class (default: the only one)")
    # at most 10,000 frames (5.5 min at 30 fps): 81,927 frames took 15.6 s to plan under load (schemathesis)
    n_frames: Annotated[int, Field(strict=True, ge=2, le=10_000)]
    frame_rate: PlanScale | None = Field(default=None, description="Hz (0.001 to 1e6); or give duration")
    duration: PlanScale | None = Field(default=None, description="seconds from first to last frame (0.001 to 1e6)")
    objective: Objective = Field(default="map", description="map (default: the held-out winner), velocity "
                                                            "(the thesis's velocity shape), mix, or warp (map in "
                                                            "registered time through the most likely warp; kernel "
                                                            "sets of format 3)")
    weights: Annotated[list[PlanWeight], Field(min_length=2, max_length=2)] = Field(
        default_factory=lambda: [1.0, 1.0], description="mix objective: (velocity weight, prior weight)")
    score_bounds: bool = False
    joint_limits: list[Annotated[list[PlanValue], Field(min_length=2, max_length=2)]] | Literal["nao"] | None = Field(
        default=None, description="[lower, upper] per DOF (rad, or deg with units), or \"nao\" for NAO's limits")
    velocity_limits: list[PlanSpeed] | None = None
    units: Literal["rad", "deg"] = "rad"
    constraints: list[ConstraintIn] = Field(default_factory=list, max_length=1000)
    limit_stride: Annotated[int, Field(strict=True, ge=1, le=1000)] = 5
    record: bool = Field(default=False, description="also write a Rerun recording of this plan")
    samples: SamplesIn | None = Field(default=None, description="also draw sampled plans (absent: none)")

    @model_validator(mode="after")
    def _rate_or_duration(self) -> PlanRequestIn:
        if self.frame_rate is not None and self.duration is not None:
            raise ValueError("give frame_rate or duration, not both")
        if self.frame_rate is not None and not 1e-3 <= (self.n_frames - 1) / self.frame_rate <= PLAN_VALUE_MAX:
            raise ValueError(f"{self.n_frames} frames at {self.frame_rate} Hz last "
                             f"{(self.n_frames - 1) / self.frame_rate:.3g} s; plans last 0.001 to 1e6 s")
        return self


class KernelSetRef(WireModel):
    """A kernel set's version: ``name@version`` and its digest; a local plan's (the CLI on a file) has the
    ``path`` it was loaded from and no version."""

    name: str
    version: int | None = None
    digest: str
    path: str | None = None

    @model_serializer(mode="wrap")
    def _without_nulls(self, handler: SerializerFunctionWrapHandler) -> dict[str, Any]:
        """A stored version has no ``path``, a local plan's kernel set no ``version``: absent, not null."""
        return {k: v for k, v in handler(self).items() if v is not None}


class ResidualOut(WireModel):
    constraint: str
    kind: str
    frame: int | float = Field(description="the constrained frame: an integer, fractional only for a constraint "
                                           "given by a time between two frames")
    joint: str
    target: float
    achieved: float


class PlanResultOut(WireModel):
    """A planned trajectory. Arrays are (n_frames x n_dof), in rad, rad/s and rad/s^2."""

    trajectory: list[list[float]]
    velocities: list[list[float]]
    accelerations: list[list[float]]
    times: list[float]
    dof_names: list[str]
    residuals: list[ResidualOut]
    max_residual: float
    objective: str = Field(description="the objective planned with (map, velocity, mix, warp)")
    objective_value: float = Field(description="its value at the solution")
    method: str
    status: str
    solve_time_s: float
    frame_rate: float
    label: str = Field(alias="class")
    kernel_set: KernelSetRef
    recording: str | None = None
    # present only when the request asked for samples (absent, not null, otherwise: as the service writes it)
    samples: list[list[list[float]]] | None = Field(
        default=None, exclude_if=lambda v: v is None,
        description="sampled plans (n x n_frames x n_dof, rad), when the request asked for samples")
    sample_max_residual: float | None = Field(
        default=None, exclude_if=lambda v: v is None,
        description="largest constraint miss over the samples (rad, rad/s or rad/s^2)")


# ------------------------------------------------------------------------------------------ classify


class ClassifyRequestIn(WireModel):
    """One trial's frames (n_frames x n_dof, in the kernel set's DOF order and ``units``)."""

    frames: list[list[Number]] = Field(min_length=4, max_length=100_000)
    units: Literal["rad", "deg"] = "rad"


class ClassifyResultOut(WireModel):
    label: str = Field(alias="class", description="the nearest class")
    distances: dict[str, float] = Field(description="standardised distance to every class's centroid")
    scores: list[list[float]] = Field(description="pooled fPC scores, n_postures x n_harmonics")
    outlier: bool = Field(description="farther from its class than the class's outlier threshold")
    kernel_set: KernelSetRef


# ------------------------------------------------------------------------------------------ kernel sets


class ClassSummary(WireModel):
    label: str = Field(alias="class")
    n_trials: int
    n_postures: int
    n_harmonics: int
    duration_s: float


class KernelSetVersionOut(WireModel):
    name: str
    version: int
    digest: str
    created_at: str
    classes: list[ClassSummary] = Field(description="the motion classes a plan can name (not the pooled kernels)")
    dof_names: list[str]
    units: list[str]
    provenance: dict[str, Any]
    report: dict[str, Any] | None = None
    artifacts: list[str] = Field(default_factory=list, description="attached artifacts, e.g. analysis.rrd")


class KernelSetSummary(WireModel):
    name: str
    latest: KernelSetRef
    n_versions: int
    created_at: str


class KernelSetList(WireModel):
    kernel_sets: list[KernelSetSummary]


class VersionList(WireModel):
    name: str
    versions: list[KernelSetRef]


# ------------------------------------------------------------------------------------------ builds and jobs


class BuildOptions(WireModel):
    """Analysis options. Defaults: those that won the held-out evaluation (every principal posture,
    29 harmonics capped by each class's trial count, per-class kernels at the class's median length)."""

    n_harmonics: Annotated[int, Field(strict=True, ge=1, le=200)] = 29
    n_basis: Annotated[int, Field(strict=True, ge=4, le=200)] = 30
    motion: Name = Field(default="raise-up-right-hand", description="Bandai motion of a server-side folder")
    styles: list[Name] | None = Field(default=None, description="only these classes")
    report: bool = Field(default=True, description="also compute the analysis report and its recording")
    seed: Annotated[int, Field(strict=True, ge=0)] = 0
    arm: Annotated[str, StringConstraints(pattern=r"^[^,]{1,100}(,[^,]{1,100}){3}$|^[a-z-]{1,20}$")] | None = Field(
        default=None, description="BVH arm joints `SHOULDER,UPPER_ARM,FOREARM,HAND` or a preset (`bandai`, `cmu`, "
                                  "`bandai-left`, ...); default: found by the skeleton")
    side: Literal["right", "left"] = Field(default="right", description="which arm of BVH recordings (a left arm "
                                                                         "is mirrored)")
    phase: bool = Field(default=False, description="also learn amplitude-phase kernels (objective `warp`): landmark "
                                                   "registration of every trial, about 4x the build time; the "
                                                   "default objective `map` does not need them")


class BuildRequestIn(WireModel):
    dataset: Annotated[str, StringConstraints(pattern=r"^[A-Za-z0-9._-]{1,100}(/[A-Za-z0-9._-]{1,100})?$")] = Field(
        description="an uploaded dataset id, or a server-side dataset under the data root: "
                    "`bandai-namco-2/raise-up-right-hand`, `west`")
    options: BuildOptions = Field(default_factory=BuildOptions)


class JobRef(WireModel):
    id: str
    url: str


class JobAccepted(WireModel):
    job: JobRef


class JobOut(WireModel):
    id: str
    kind: str
    state: JobState
    stage: str
    progress: float = Field(description="0..1")
    created_at: str
    updated_at: str
    name: str | None = Field(default=None, description="the kernel set being built")
    result: KernelSetRef | None = None
    error: ErrorBody | None = None
    stages: dict[str, float] = Field(default_factory=dict, description="seconds per finished stage")


class JobList(WireModel):
    jobs: list[JobOut] = Field(description="newest first")


# ------------------------------------------------------------------------------------------ datasets


class DatasetFile(WireModel):
    name: str
    size: int
    sha256: str


class DatasetOut(WireModel):
    id: str
    created_at: str
    files: list[DatasetFile]
    n_files: int
    digest: str = Field(description="SHA-256 over the files' names and digests")


class DatasetList(WireModel):
    datasets: list[DatasetOut]


# ------------------------------------------------------------------------------------------ health


class Health(WireModel):
    status: Literal["ok"]
    version: str
    node: str


class Ready(WireModel):
    ready: bool
    store: bool
    zenoh: bool
    role: str
    detail: str = ""


def parse_ref(ref: str) -> tuple[str, int | None]:
    """``name@version`` or ``name`` (latest) -> (name, version or None)."""
    name, _, version = ref.partition("@")
    if not NAME_RE.match(name) or (version and not (version.isdigit() or version == "latest")):
        raise ValueError(f"not a kernel set reference: {ref!r} (write name or name@version)")
    return name, int(version) if version and version != "latest" else None


# ------------------------------------------------------------------------------------------ live ingest
# A trial streams on ``fpca/v1/ingest/{dataset}/{trial}``: one start message, frames, one end message (see
# ``service/ingest``). Frames are JSON (``{"seq": 0, "values": [...] | [[...], ...]}``) or the binary form below.

IngestUnit = Literal["rad", "deg", "unit", "m", "cm", "mm", "N"]
FRAMES_ENCODING = "application/octet-stream;fpca-frames-v1"  # the Zenoh encoding of a binary frames message
FRAMES_MAGIC = b"FPF1"
FRAMES_HEADER = struct.Struct("<4sIIIQ")  # magic, n_frames, n_dof, reserved (0), seq of the first frame: 24 bytes


class IngestStartIn(WireModel):
    """The first message of a trial: what its frames hold. ``dof_names`` are the columns of every frame (arm DOF,
    glove sensors, or every BVH channel ``Joint.Xrotation`` when a ``skeleton`` comes with them)."""

    dof_names: list[Annotated[str, StringConstraints(min_length=1, max_length=200)]] = Field(
        min_length=1, max_length=2000)
    units: list[IngestUnit] = Field(min_length=1, max_length=2000, description="one per DOF")
    frame_rate: PlanScale = Field(description="Hz (0.001 to 1e6)")
    label: Name | None = Field(default=None, description="the motion class, when known (builds use it)")
    skeleton: Annotated[str, StringConstraints(max_length=1_000_000)] | None = Field(
        default=None, description="BVH HIERARCHY text; the frames are then its channels in file order")
    classify_with: Annotated[str, StringConstraints(pattern=r"^[A-Za-z0-9._-]{1,100}(@([0-9]+|latest))?$")] | None = (
        Field(default=None, description="name@version of the kernel set to classify with (default: the latest "
                                        "default)"))
    token: str | None = Field(default=None, description="the service's FPCA_TOKEN, when it has one (never stored)")

    @model_validator(mode="after")
    def _one_unit_per_dof(self) -> IngestStartIn:
        if len(self.units) != len(self.dof_names):
            raise ValueError(f"{len(self.units)} units for {len(self.dof_names)} dof_names")
        return self


class IngestTrialIn(WireModel):
    """A whole trial in one request (``POST /v1/datasets/{dataset}/trials``): the start document and its frames."""

    trial: Name
    start: IngestStartIn
    frames: list[list[Number]] = Field(min_length=1, max_length=1_000_000, description="n_frames x n_dof")


class TrialClassification(WireModel):
    """How a trial was classified when it ended (or why it could not be)."""

    label: str | None = Field(default=None, alias="class")
    distances: dict[str, float] | None = None
    scores: list[list[float]] | None = None
    outlier: bool | None = None
    kernel_set: KernelSetRef | None = None
    error: ErrorBody | None = None


class TrialOut(WireModel):
    """A trial of an ingest dataset: ``receiving`` (streaming now), ``complete`` (ended; part of the dataset) or
    ``incomplete`` (its stream stopped: what arrived is kept, builds leave it out)."""

    dataset: str
    trial: str
    state: Literal["receiving", "complete", "incomplete"]
    n_frames: int
    dof_names: list[str]
    units: list[str]
    frame_rate: float
    label: str | None = None
    has_skeleton: bool
    started_at: str
    ended_at: str | None = None
    reason: str | None = Field(default=None, description="why an incomplete trial stopped")
    classification: TrialClassification | None = None


class TrialFramesOut(TrialOut):
    frames: list[list[float]] = Field(description="n_frames x n_dof, as received (bit-identical float64)")


class IngestDatasetOut(WireModel):
    """An ingest dataset: its trials; sealed ones are frozen and content-addressed (``id``, ``digest``)."""

    name: str
    kind: Literal["ingest"] = "ingest"
    created_at: str
    sealed: bool
    id: str | None = Field(default=None, description="the sealed dataset's id (ds-...), builds accept it")
    digest: str | None = Field(default=None, description="SHA-256 over the complete trials (sealed only)")
    n_trials: int
    n_complete: int
    n_frames: int
    trials: list[TrialOut]


class TrialEventOut(WireModel):
    """Published on ``fpca/v1/events/trials/{dataset}/{trial}`` when a trial ends."""

    dataset: str
    trial: str
    state: Literal["complete", "incomplete"]
    n_frames: int
    reason: str | None = None
    classification: TrialClassification | None = None


def encode_frames(seq: int, frames: npt.ArrayLike) -> bytes:
    """A binary frames message: the 24-byte header (``FRAMES_HEADER``) then the frames as little-endian float64,
    frame after frame. ``frames``: a float64 array (n_frames, n_dof)."""
    data = np.ascontiguousarray(frames, dtype="<f8")
    if data.ndim != 2:
        raise ValueError(f"frames must be (n_frames, n_dof), got shape {data.shape}")
    return FRAMES_HEADER.pack(FRAMES_MAGIC, data.shape[0], data.shape[1], 0, seq) + data.tobytes()


def decode_frames(payload: bytes) -> tuple[int, npt.NDArray[np.float64]]:
    """(seq, frames (n_frames, n_dof) float64) of a binary frames message; ValueError naming what is wrong."""
    if len(payload) < FRAMES_HEADER.size:
        raise ValueError(f"binary frames: {len(payload)} bytes, shorter than the {FRAMES_HEADER.size}-byte header")
    magic, n_frames, n_dof, _reserved, seq = FRAMES_HEADER.unpack_from(payload)
    if magic != FRAMES_MAGIC:
        raise ValueError(f"binary frames: magic {magic!r}, expected {FRAMES_MAGIC!r}")
    expected = FRAMES_HEADER.size + 8 * n_frames * n_dof
    if len(payload) != expected or n_frames == 0 or n_dof == 0:
        raise ValueError(f"binary frames: {len(payload)} bytes for {n_frames} frames x {n_dof} values "
                         f"(expected {expected})")
    frames = np.frombuffer(payload, dtype="<f8", offset=FRAMES_HEADER.size).reshape(n_frames, n_dof)
    return int(seq), frames.astype(np.float64)


# ------------------------------------------------------------------------------------------ examples
# One example per wire model, shown in the OpenAPI document (/docs, /redoc) and checked by a test: each validates
# against its model, so an example cannot drift from the wire. Values are those of the `default` kernel set (the
# Bandai raises, 4 arm DOF in rad); a plan example is cut to 3 frames to stay readable.

_DIGEST = "3f0c9a52d1e84b7f9a6c2e1d0b5a4f3e2d1c0b9a8f7e6d5c4b3a29180f7e6d5c"
_DOF = ["shoulder_x_right", "shoulder_y_right", "shoulder_z_right", "elbow_flexion_right"]
_REF = {"name": "default", "version": 1, "digest": _DIGEST}
_START = {"kind": "position", "frame": 0, "values": [0.07, -0.66, -1.19, 0.37], "name": "start"}
_WHEN = "2026-12-22T03:50:12Z"
_ERROR = {"code": "invalid_request", "message": "constraints[2].values: 3 values for 4 joints",
          "field": "constraints[2].values"}
_JOB = {"id": "j-5d41402abc4b", "kind": "build", "state": "running", "stage": "kernels", "progress": 0.6,
        "created_at": _WHEN, "updated_at": "2026-12-22T03:50:14Z", "name": "mine", "stages": {"reading": 2.7}}
_SCORES = [[0.41, -0.12, 0.05], [-0.2, 0.33, -0.01]]
_CLASSIFIED = {"class": "normal", "distances": {"normal": 0.8, "elderly": 2.3}, "scores": _SCORES,
               "outlier": False, "kernel_set": _REF}
_START_MESSAGE = {"dof_names": _DOF, "units": ["rad"] * 4, "frame_rate": 30, "label": "normal",
                  "classify_with": "default@1"}
_TRIAL = {"dataset": "lab-2026-12-15", "trial": "raise-001", "state": "complete", "n_frames": 75,
          "dof_names": _DOF, "units": ["rad"] * 4, "frame_rate": 30.0, "label": "normal", "has_skeleton": False,
          "started_at": _WHEN, "ended_at": "2026-12-22T03:50:15Z", "classification": _CLASSIFIED}
_VERSION_SUMMARY = {"name": "default", "latest": _REF, "n_versions": 1, "created_at": _WHEN}
_FILES: list[dict[str, Any]] = [
    {"name": "dataset-2_raise-up-right-hand_normal_001.bvh.gz", "size": 41234, "sha256": _DIGEST},
    {"name": "dataset-2_raise-up-right-hand_elderly_001.bvh.gz", "size": 43876, "sha256": _DIGEST}]
_DATASET = {"id": "up-7b1c2d3e4f5a", "created_at": _WHEN, "n_files": 2, "digest": _DIGEST, "files": _FILES}

EXAMPLES: dict[type[WireModel], dict[str, Any]] = {
    ErrorBody: _ERROR,
    ConstraintIn: _START,
    SamplesIn: {"n": 20, "seed": 0},
    PlanRequestIn: {"class": "normal", "n_frames": 90, "frame_rate": 30, "constraints": [
        _START,
        {"kind": "position", "frame": 40, "values": [-1.28, -0.21, -1.17, 1.99], "name": "top"},
        {"kind": "position", "frame": 89, "values": [0.08, -0.62, -1.2, 0.3], "name": "end"},
        {"kind": "velocity", "frame": 0, "values": [0, 0, 0, 0], "name": "start velocity"},
        {"kind": "velocity", "frame": 89, "values": [0, 0, 0, 0], "name": "end velocity"}]},
    KernelSetRef: _REF,
    ResidualOut: {"constraint": "start", "kind": "position", "frame": 0, "joint": "shoulder_x_right",
                  "target": 0.07, "achieved": 0.07},
    PlanResultOut: {
        "trajectory": [[0.07, -0.66, -1.19, 0.37], [-1.3455, -0.2644, -1.1799, 1.8408], [0.08, -0.62, -1.2, 0.3]],
        "velocities": [[-4.7557, 15.9531, 4.4868, 25.6735], [-0.305, -2.61, 2.5501, -1.5719],
                       [1.5602, 1.3419, -6.6611, -7.5412]],
        "accelerations": [[-465.9, 20663.8, 4002.6, 22692.7], [1446.8, -768.3, 886.1, 479.1],
                          [1408.0, -8672.7, 2714.9, 7090.1]],
        "times": [0.0, 0.0333, 0.0667], "dof_names": _DOF,
        "residuals": [{"constraint": "start", "kind": "position", "frame": 0, "joint": "shoulder_x_right",
                       "target": 0.07, "achieved": 0.07}],
        "max_residual": 1.1e-16, "objective": "map", "objective_value": 2.2198, "method": "closed-form",
        "status": "solved", "solve_time_s": 0.0004, "frame_rate": 30.0, "class": "normal", "kernel_set": _REF,
        "recording": None},
    ClassifyRequestIn: {"frames": [[0.07, -0.66, -1.19, 0.37], [-0.4, -0.5, -1.18, 0.9], [-1.28, -0.21, -1.17, 1.99],
                                   [0.08, -0.62, -1.2, 0.3]], "units": "rad"},
    ClassifyResultOut: _CLASSIFIED,
    ClassSummary: {"class": "normal", "n_trials": 67, "n_postures": 4, "n_harmonics": 29, "duration_s": 2.47},
    KernelSetVersionOut: {"name": "default", "version": 1, "digest": _DIGEST, "created_at": _WHEN,
                          "classes": [{"class": "normal", "n_trials": 67, "n_postures": 4, "n_harmonics": 29,
                                       "duration_s": 2.47}],
                          "dof_names": _DOF, "units": ["rad"] * 4,
                          "provenance": {"dataset": "bandai-namco-2/raise-up-right-hand", "package": "0.2.0"},
                          "report": None, "artifacts": ["analysis.rrd"]},
    KernelSetSummary: _VERSION_SUMMARY,
    KernelSetList: {"kernel_sets": [_VERSION_SUMMARY]},
    VersionList: {"name": "default", "versions": [_REF]},
    BuildOptions: {"n_harmonics": 29, "styles": ["normal", "elderly"], "report": False},
    BuildRequestIn: {"dataset": "bandai-namco-2/raise-up-right-hand", "options": {"styles": ["normal", "elderly"],
                                                                                  "report": False}},
    JobRef: {"id": _JOB["id"], "url": f"/v1/jobs/{_JOB['id']}"},
    JobAccepted: {"job": {"id": _JOB["id"], "url": f"/v1/jobs/{_JOB['id']}"}},
    JobOut: _JOB,
    JobList: {"jobs": [_JOB]},
    DatasetFile: _FILES[0],
    DatasetOut: _DATASET,
    DatasetList: {"datasets": [_DATASET]},
    Health: {"status": "ok", "version": "0.2.0", "node": "a1b2c3d4e5f6"},
    Ready: {"ready": False, "store": True, "zenoh": True, "role": "primary",
            "detail": "building kernel set 'default' (job j-5d41402abc4b: running, kernels, 60%)"},
    IngestStartIn: _START_MESSAGE,
    IngestTrialIn: {"trial": "raise-001", "start": _START_MESSAGE,
                    "frames": [[0.07, -0.66, -1.19, 0.37], [-1.28, -0.21, -1.17, 1.99], [0.08, -0.62, -1.2, 0.3]]},
    TrialClassification: _CLASSIFIED,
    TrialOut: _TRIAL,
    TrialFramesOut: {**_TRIAL, "n_frames": 2, "frames": [[0.07, -0.66, -1.19, 0.37], [0.08, -0.62, -1.2, 0.3]]},
    IngestDatasetOut: {"name": "lab-2026-12-15", "kind": "ingest", "created_at": _WHEN, "sealed": False,
                       "n_trials": 1, "n_complete": 1, "n_frames": 75, "trials": [_TRIAL]},
    TrialEventOut: {"dataset": "lab-2026-12-15", "trial": "raise-001", "state": "complete", "n_frames": 75,
                    "classification": _CLASSIFIED},
}
for _model, _example in EXAMPLES.items():
    _model.model_config["json_schema_extra"] = {"examples": [_example]}
