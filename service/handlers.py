"""The use cases, once: plan, classify, build, list and show kernel sets, datasets and jobs.

Every adapter (HTTP routes, Zenoh queryables, the CLI, the in-process client) calls these, so they cannot
drift. Handlers take wire documents (bytes or parsed models) and return wire models or JSON bytes; every
failure is a :class:`ServiceError` carrying the one error body of the wire
(``{"code", "message", "field"?, "constraint"?}``) and the HTTP status it maps to.
"""

from __future__ import annotations

import contextlib
import json
import math
import threading
from collections.abc import Callable, Iterator
from concurrent.futures import Future, ThreadPoolExecutor
from contextlib import contextmanager
from typing import TYPE_CHECKING, Any

import numpy as np
import orjson
from pydantic import BaseModel, ValidationError

from fpca.errors import FpcaError, InputError
from fpca.kernel_build import classify_frames
from fpca.kernel_set import KernelSet
from fpca.motion_kernels import POOLED
from fpca.planning import Constraint, PlanError, PlanRequest, PlanResult
from fpca.planning.warp import ClassPlanner
from service.schemas import (
    NAME_RE,
    BuildRequestIn,
    ClassifyRequestIn,
    ClassifyResultOut,
    ClassSummary,
    DatasetList,
    DatasetOut,
    ErrorBody,
    JobList,
    JobOut,
    KernelSetList,
    KernelSetRef,
    KernelSetSummary,
    KernelSetVersionOut,
    PlanRequestIn,
    VersionList,
)
from service.settings import Settings
from service.store import Store, StoreError, StoreFull, VersionRow

if TYPE_CHECKING:
    from service.jobs import JobManager
    from service.live import LiveRecording

DEG = math.pi / 180.0
Listener = Callable[[str, dict[str, Any]], None]


class ServiceError(Exception):
    """A failure with its wire body and HTTP status."""

    def __init__(self, status: int, code: str, message: str, *, field: str | None = None,
                 constraint: str | None = None) -> None:
        super().__init__(message)
        self.status = status
        self.body = ErrorBody(code=code, message=message, field=field, constraint=constraint)

    def json_bytes(self, with_status: bool = False) -> bytes:
        body = self.body.model_copy(update={"status": self.status}) if with_status else self.body
        return body.model_dump_json(exclude_none=True).encode()


def not_found(message: str, field: str | None = None) -> ServiceError:
    return ServiceError(404, "not_found", message, field=field)


def invalid(message: str, field: str | None = None, constraint: str | None = None) -> ServiceError:
    return ServiceError(422, "invalid_request", message, field=field, constraint=constraint)


def field_path(loc: tuple[int | str, ...]) -> str:
    """Pydantic's error location as ``constraints[2].values[1]`` (union and validator tags dropped)."""
    out = ""
    for part in loc:
        if isinstance(part, int):
            out += f"[{part}]"
        elif part.isidentifier():
            out += f".{part}" if out else part
    return out or "body"


def validation_error(exc: ValidationError) -> ServiceError:
    """The first problem of a pydantic validation, as our error (400 for JSON that does not parse)."""
    errors = exc.errors(include_url=False)
    first = errors[0]
    if first["type"] == "json_invalid":
        return ServiceError(400, "malformed_json", f"the body is not valid JSON: {first['msg']}")
    path = field_path(tuple(first["loc"]))
    message = f"{path}: {first['msg']}"
    if first["type"] not in {"missing", "extra_forbidden"} and "input" in first:
        message += f", got {json.dumps(first['input'], default=str)[:80]}"
    more = len(errors) - 1
    if more:
        message += f" (and {more} more problem{'s' if more > 1 else ''})"
    return invalid(message, field=path)


def parse(model: type[BaseModel], body: bytes | str | dict[str, Any] | BaseModel) -> Any:
    """A wire model from JSON bytes, a parsed document or the model itself; ServiceError when invalid."""
    if isinstance(body, model):
        return body
    try:
        if isinstance(body, bytes | str):
            return model.model_validate_json(body)
        return model.model_validate(body)
    except ValidationError as exc:
        raise validation_error(exc) from None


def from_fpca_error(exc: FpcaError) -> ServiceError:
    if isinstance(exc, PlanError):
        return ServiceError(422, "infeasible", exc.reason, field=exc.field, constraint=exc.constraint)
    if isinstance(exc, InputError):
        return invalid(exc.reason, field=exc.field)
    return invalid(str(exc))


def from_store_error(exc: StoreError) -> ServiceError:
    """A store failure on the wire: 507 ``storage_full`` (nothing was written), else 500 ``corrupt``."""
    if isinstance(exc, StoreFull):
        return ServiceError(507, "storage_full", str(exc))
    return ServiceError(500, "corrupt", f"{exc}; `fpca store check` lists the damage")


def ref_of(row: VersionRow) -> KernelSetRef:
    return KernelSetRef(name=row.name, version=row.version, digest=row.digest)


class Models:
    """Loaded kernel sets by digest and one read-only planner per (digest, class), each built once."""

    def __init__(self) -> None:
        self._lock = threading.Lock()
        self._kernel_sets: dict[str, KernelSet] = {}
        self._planners: dict[tuple[str, str], ClassPlanner] = {}
        self._building: dict[object, threading.Lock] = {}

    @contextmanager
    def _once(self, key: object) -> Iterator[None]:
        with self._lock:
            lock = self._building.setdefault(key, threading.Lock())
        with lock:
            yield

    def kernel_set(self, digest: str, load: Callable[[], KernelSet]) -> KernelSet:
        found = self._kernel_sets.get(digest)
        if found is not None:
            return found
        with self._once(("ks", digest)):
            if digest not in self._kernel_sets:
                self._kernel_sets[digest] = load()
            return self._kernel_sets[digest]

    def planner(self, kernel_set: KernelSet, label: str) -> ClassPlanner:
        key = (kernel_set.digest, label)
        found = self._planners.get(key)
        if found is not None:
            return found
        with self._once(key):
            if key not in self._planners:
                self._planners[key] = ClassPlanner.of(kernel_set, label)
            return self._planners[key]


class Service:
    """The product's use cases over one store."""

    def __init__(self, settings: Settings, store: Store) -> None:
        self.settings = settings
        self.store = store
        self.models = Models()
        self._listeners: list[Listener] = []
        self.jobs: JobManager | None = None  # attached by the app
        self.zenoh_up = False
        self.store_problems: list[str] = []
        self.on_plan: Callable[[float], None] | None = None  # told each plan's solve time (metrics)
        self.live: LiveRecording | None = None  # the live Rerun stream, attached by the app
        # One lane computes every plan and classification, whichever transport asked, first come first served.
        # Two threads computing at once (the HTTP loop and a Zenoh callback) would share one GIL and each wait
        # out the other's switch interval: a Zenoh plan took 3x an HTTP one under mixed load (bench_load).
        self._lane = ThreadPoolExecutor(max_workers=1, thread_name_prefix="fpca-compute")

    def on_lane(self, fn: Callable[..., Any], *args: Any) -> Future[Any]:
        """Run ``fn(*args)`` on the compute lane (plans and classifications queue there in arrival order)."""
        return self._lane.submit(fn, *args)

    def close(self) -> None:
        """Finish the queued computations and stop the lane."""
        self._lane.shutdown(wait=True, cancel_futures=False)

    # ------------------------------------------------------------------ events
    def subscribe(self, listener: Listener) -> Callable[[], None]:
        """``listener(kind, payload)`` for ``version`` and ``job`` events; returns the unsubscribe call."""
        self._listeners.append(listener)
        return lambda: self._listeners.remove(listener) if listener in self._listeners else None

    def publish(self, kind: str, payload: dict[str, Any]) -> None:
        for listener in list(self._listeners):
            with contextlib.suppress(Exception):  # one broken subscriber must not break the others
                listener(kind, payload)

    # ------------------------------------------------------------------ kernel sets
    def resolve(self, name: str, version: str | int | None = None) -> VersionRow:
        """The version row of ``name`` at ``version`` (a number, ``"latest"`` or None for the latest)."""
        if not NAME_RE.match(name):
            raise invalid(f"kernel set names match [A-Za-z0-9._-]+, got {name!r}", field="name")
        number: int | None
        if version is None or version == "latest":
            number = None
        elif isinstance(version, int) or (isinstance(version, str) and version.isascii() and version.isdigit()):
            number = int(version)
            if number >= 2**63:  # beyond SQLite's integers (a Zenoh key has no length limit): no such version
                raise not_found(f"kernel set {name!r} has no version {str(version)[:20]}...", field="version")
        else:
            raise invalid(f"version must be a number or 'latest', got {version!r}", field="version")
        row = self.store.version(name, number)
        if row is None:
            if number is not None and self.store.version(name) is not None:
                raise not_found(f"kernel set {name!r} has no version {number}", field="version")
            known = ", ".join(self.store.names()) or "none yet"
            raise not_found(f"no kernel set named {name!r} (known: {known})", field="name")
        return row

    def kernel_set_of(self, row: VersionRow) -> KernelSet:
        def load() -> KernelSet:
            try:
                data = self.store.get_blob(row.blob)
            except StoreError as exc:  # refused, never served: the other versions keep working
                raise ServiceError(500, "corrupt", f"{row.name}@{row.version} cannot be served from this replica's "
                                                   f"store: {exc}; `fpca store check` lists the damage",
                                   field="version") from None
            ks = KernelSet.from_bytes(data, source=f"{row.name}@{row.version}")
            if ks.digest != row.digest:
                raise ServiceError(500, "corrupt", f"{row.name}@{row.version}: stored kernels do not match their "
                                                    f"digest {row.digest[:12]}")
            return ks

        return self.models.kernel_set(row.digest, load)

    def list_kernel_sets(self) -> KernelSetList:
        out = []
        for name in self.store.names():
            versions = self.store.versions(name)
            latest = versions[-1]
            out.append(KernelSetSummary(name=name, latest=ref_of(latest), n_versions=len(versions),
                                        created_at=versions[0].created_at))
        return KernelSetList(kernel_sets=out)

    def versions(self, name: str) -> VersionList:
        self.resolve(name)
        return VersionList(name=name, versions=[ref_of(v) for v in self.store.versions(name)])

    def show(self, name: str, version: str | int | None = None) -> KernelSetVersionOut:
        row = self.resolve(name, version)
        artifacts = self.store.artifacts(row.name, row.version)
        report = artifacts.get("report")
        summary = row.summary
        classes = [ClassSummary(label=label, n_trials=c["n_trials"], n_postures=c["n_postures"],
                                n_harmonics=c["n_harmonics"], duration_s=c["duration_s"])
                   for label, c in summary["classes"].items() if label != POOLED]  # the plannable classes
        return KernelSetVersionOut(name=row.name, version=row.version, digest=row.digest, created_at=row.created_at,
                                   classes=classes, dof_names=summary["dof_names"], units=summary["units"],
                                   provenance=row.provenance,
                                   report=json.loads(report["content"]) if report is not None else None,
                                   artifacts=sorted(k for k in artifacts if k != "report"))

    def kernel_set_bytes(self, name: str, version: str | int | None = None) -> tuple[VersionRow, bytes]:
        row = self.resolve(name, version)
        try:
            return row, self.store.get_blob(row.blob)
        except StoreError as exc:  # a corrupt blob is refused, never sent
            raise from_store_error(exc) from None

    def artifact_bytes(self, name: str, version: str | int | None, kind: str) -> bytes:
        row = self.resolve(name, version)
        found = self.store.artifacts(row.name, row.version).get(kind)
        if found is None or found["blob"] is None:
            raise not_found(f"{row.name}@{row.version} has no {kind} (yet)", field="artifact")
        return self.store.get_blob(found["blob"])

    def create_version(self, name: str, kernel_set: KernelSet, provenance: dict[str, Any]) -> VersionRow:
        """Store a new version of ``name`` (blob first, then one transaction) and announce it."""
        row = self.store_version(name, kernel_set.to_bytes(), kernel_set.digest, kernel_set.summary(), provenance)
        self.models.kernel_set(row.digest, lambda: kernel_set)
        return row

    def store_version(self, name: str, data: bytes, digest: str, summary: dict[str, Any],
                      provenance: dict[str, Any]) -> VersionRow:
        """Store a serialised kernel set (``KernelSet.to_bytes``) as a new version and announce it, without
        parsing it here: a build worker sends it ready, and the digest is checked when the version is first
        loaded (:meth:`kernel_set_of`), so a build's end holds the GIL for a file write, not for a 1.6 MB parse."""
        blob = self.store.put_blob(data, "kernel-set")
        row = self.store.create_version(name, digest, blob, provenance, summary)
        self.publish("version", ref_of(row).model_dump())
        return row

    # ------------------------------------------------------------------ plan
    def plan(self, name: str, version: str | int | None, body: bytes | dict[str, Any] | PlanRequestIn) -> bytes:
        """A plan as JSON bytes (the ``PlanResultOut`` document)."""
        row = self.resolve(name, version)
        request = parse(PlanRequestIn, body)
        ks = self.kernel_set_of(row)
        label = class_label(ks, request.label)
        planner = self.models.planner(ks, label)
        plan_request = wire_plan_request(request, ks)
        try:
            result = planner.plan(plan_request)
            if self.on_plan is not None:
                self.on_plan(result.solve_time_s)
            recording = self._record_plan(result, row, label) if request.record else None
            return plan_json(result, request.objective, row, label, recording)
        except FpcaError as exc:
            raise from_fpca_error(exc) from None
        except (OverflowError, FloatingPointError, ZeroDivisionError):  # the request's numbers (schemathesis found)
            raise non_finite_plan() from None

    def _record_plan(self, result: PlanResult, row: VersionRow, label: str) -> str:
        """Store the plan's recording (its URL goes into the answer) and show the plan on the live stream."""
        from service.recording import log_plan, plan_recording_bytes

        plan_id = f"{row.name}@{row.version}/{label}"
        data = plan_recording_bytes(result, plan_id)
        sha = self.store.put_blob(data, "recording")
        if self.live is not None:
            live_id = self.live.next_id(plan_id)
            self.live.log(lambda stream: log_plan(stream, result, live_id))
        return f"/v1/recordings/{sha}"

    # ------------------------------------------------------------------ classify
    def classify(self, name: str, version: str | int | None,
                 body: bytes | dict[str, Any] | ClassifyRequestIn) -> ClassifyResultOut:
        row = self.resolve(name, version)
        request = parse(ClassifyRequestIn, body)
        ks = self.kernel_set_of(row)
        widths = {len(f) for f in request.frames}
        n_dof = len(ks.dof_names)
        if widths != {n_dof}:
            bad = next(i for i, f in enumerate(request.frames) if len(f) != n_dof)
            raise invalid(f"frames[{bad}]: {len(request.frames[bad])} values for {n_dof} joints "
                          f"({', '.join(ks.dof_names)})", field=f"frames[{bad}]")
        frames = np.asarray(request.frames, dtype=np.float64) * (DEG if request.units == "deg" else 1.0)
        try:
            found = classify_frames(ks, frames)
        except FpcaError as exc:
            raise from_fpca_error(exc) from None
        return ClassifyResultOut(label=found.label, distances=found.distances, scores=found.scores.tolist(),
                                 outlier=found.outlier, kernel_set=ref_of(row))

    # ------------------------------------------------------------------ datasets
    def dataset(self, dataset_id: str) -> DatasetOut:
        found = self.store.dataset(dataset_id)
        if found is None:
            raise not_found(f"no dataset {dataset_id!r}", field="dataset")
        return DatasetOut(**found, n_files=len(found["files"]))

    def list_datasets(self) -> DatasetList:
        return DatasetList(datasets=[DatasetOut(**d, n_files=len(d["files"])) for d in self.store.datasets()])

    def add_dataset(self, files: list[tuple[str, bytes]]) -> DatasetOut:
        """Store uploaded recordings (each checked to be a readable recording) as one dataset."""
        from service.datasets import DatasetError, check_upload

        self.require_primary()  # a mirror builds nothing, so a dataset uploaded there could never be used
        try:
            records = check_upload(files, self.settings)
        except DatasetError as exc:
            raise ServiceError(exc.status, exc.code, str(exc), field=exc.field) from None
        stored = [{"name": name, "size": len(data), "sha256": self.store.put_blob(data, "recording")}
                  for name, data in records]
        found = self.store.create_dataset(stored)
        return DatasetOut(**found, n_files=len(found["files"]))

    # ------------------------------------------------------------------ jobs
    def job(self, job_id: str) -> JobOut:
        found = self.store.job(job_id)
        if found is None:
            raise not_found(f"no job {job_id!r}", field="job")
        return job_out(found)

    def list_jobs(self, limit: int = 100) -> JobList:
        return JobList(jobs=[job_out(j) for j in self.store.jobs(limit)])

    def submit_build(self, name: str, body: bytes | dict[str, Any] | BuildRequestIn) -> JobOut:
        """Queue a build of a new version of ``name``; the job's URL tells its progress."""
        self.require_primary()
        if not NAME_RE.match(name):
            raise invalid(f"kernel set names match [A-Za-z0-9._-]+, got {name!r}", field="name")
        request = parse(BuildRequestIn, body)
        from service.datasets import is_server_side
        from service.ingest.recorder import recorder_of

        spec: dict[str, Any] = {"data_root": str(self.settings.data) if self.settings.data else None, "files": None}
        if is_server_side(request.dataset):
            self._check_server_side(request.dataset)
        elif (ingest := recorder_of(self).build_source(request.dataset)) is not None:
            spec["ingest"] = ingest  # an ingest dataset's complete trials (or a sealed one's)
        else:
            found = self.store.dataset(request.dataset)
            if found is None:
                raise not_found(f"no dataset {request.dataset!r}: upload recordings to /v1/datasets first, or "
                                "name a server-side one (bandai-namco-2/<motion>, west)", field="dataset")
            spec["files"] = [{**f, "path": str(self.store.blob_path(f["sha256"]))} for f in found["files"]]
        if self.jobs is None:
            raise ServiceError(503, "unavailable", "builds are not available in this process")
        return self.jobs.submit(name, request, spec)

    def _check_server_side(self, dataset: str) -> None:
        from fpca.datasets.location import data_root
        from service.datasets import DatasetError, check_server_side

        try:
            check_server_side(dataset)
        except DatasetError as exc:
            raise ServiceError(exc.status, exc.code, str(exc), field=exc.field) from None
        folder = "west-cyberglove" if dataset.startswith("west") else "bandai-namco-2"
        try:
            data_root(self.settings.data, dataset=folder)
        except FpcaError as exc:
            raise not_found(f"server-side dataset {dataset!r} is not on this server: {exc}", field="dataset") from None

    def cancel_job(self, job_id: str) -> JobOut:
        if self.jobs is None:
            raise not_found(f"no job {job_id!r}", field="job")
        return self.jobs.cancel(job_id)

    def require_primary(self) -> None:
        if self.settings.role != "primary":
            where = self.settings.primary or "the replica whose /v1/ready says role primary (FPCA_PRIMARY unset)"
            raise ServiceError(409, "conflict", f"this replica is a mirror: it copies the primary's versions; send "
                                                f"uploads and builds to the primary, {where}", field="role")


def class_label(ks: KernelSet, label: str | None) -> str:
    """The class a request names (or the only one); 422 / 404 otherwise."""
    if label is None:
        if len(ks.labels) == 1:
            return ks.labels[0]
        raise invalid(f"name the motion class: one of {', '.join(ks.labels)}", field="class")
    if label not in ks.labels:
        raise not_found(f"no motion class {label!r} in this kernel set (known: {', '.join(ks.labels)})",
                        field="class")
    return label

def wire_plan_request(req: PlanRequestIn, ks: KernelSet) -> PlanRequest:
    """The library's PlanRequest of a wire request, checked against the kernel set's DOF (paths in errors)."""
    n_dof = len(ks.dof_names)
    scale = DEG if req.units == "deg" else 1.0
    constraints = []
    for i, c in enumerate(req.constraints):
        if len(c.values) != n_dof:
            raise invalid(f"constraints[{i}].values: {len(c.values)} values for {n_dof} joints "
                          f"({', '.join(ks.dof_names)})", field=f"constraints[{i}].values")
        if c.frame is not None and c.frame >= req.n_frames:
            raise invalid(f"constraints[{i}].frame: frame {c.frame} is outside 0..{req.n_frames - 1}",
                          field=f"constraints[{i}].frame")
        values = np.array([np.nan if v is None else v for v in c.values], dtype=np.float64) * scale
        constraints.append(Constraint(c.kind, values, frame=c.frame, time=c.time, name=c.name))
    joint_limits = None
    if req.joint_limits == "nao":
        joint_limits = _nao_limits(ks.dof_names)
    elif req.joint_limits is not None:
        if len(req.joint_limits) != n_dof:
            raise invalid(f"joint_limits: {len(req.joint_limits)} pairs for {n_dof} joints", field="joint_limits")
        for i, (lo, hi) in enumerate(req.joint_limits):
            if lo > hi:
                raise invalid(f"joint_limits[{i}]: lower {lo} > upper {hi}", field=f"joint_limits[{i}]")
        joint_limits = np.asarray(req.joint_limits, dtype=np.float64) * scale
    velocity_limits = None
    if req.velocity_limits is not None:
        if len(req.velocity_limits) != n_dof:
            raise invalid(f"velocity_limits: {len(req.velocity_limits)} values for {n_dof} joints",
                          field="velocity_limits")
        velocity_limits = np.asarray(req.velocity_limits, dtype=np.float64) * scale
    if sum(req.weights) <= 0:
        raise invalid("weights: not both zero", field="weights")
    try:
        return PlanRequest(n_frames=req.n_frames, constraints=tuple(constraints), frame_rate=req.frame_rate,
                           duration=req.duration, joint_limits=joint_limits, velocity_limits=velocity_limits,
                           score_bounds=req.score_bounds, objective=req.objective,
                           weights=(req.weights[0], req.weights[1]), limit_stride=req.limit_stride)
    except FpcaError as exc:
        raise from_fpca_error(exc) from None



def job_out(job: dict[str, Any]) -> JobOut:
    return JobOut(id=job["id"], kind=job["kind"], state=job["state"], stage=job["stage"], progress=job["progress"],
                  created_at=job["created_at"], updated_at=job["updated_at"], name=job["name"],
                  result=KernelSetRef(**job["result"]) if job["result"] else None,
                  error=ErrorBody(**job["error"]) if job["error"] else None, stages=job["stages"])


def _nao_limits(dof_names: tuple[str, ...]) -> np.ndarray:
    from fpca.robot.nao import NAO_RIGHT

    if tuple(dof_names) != tuple(NAO_RIGHT.joint_names):
        raise invalid(f"joint_limits 'nao' needs kernels in NAO joints ({', '.join(NAO_RIGHT.joint_names)}); these "
                      f"kernels have {', '.join(dof_names)}", field="joint_limits")
    return np.asarray(NAO_RIGHT.limits)


def non_finite_plan() -> ServiceError:
    return ServiceError(422, "infeasible", "no finite plan for these numbers: the weights, duration, frame rate or "
                                           "limits are too large (or too small) to plan with")


def plan_json(result: PlanResult, objective: str, row: VersionRow, label: str, recording: str | None = None) -> bytes:
    """The ``PlanResultOut`` document of a plan, serialised directly (the hot path of every plan: orjson writes
    the arrays without a Python float per value; measured 0.07 ms vs 1.8 ms for json.dumps of the lists)."""
    arrays = (result.trajectory, result.velocities, result.accelerations)
    if not all(np.isfinite(a).all() for a in arrays):  # orjson would write NaN as null
        raise non_finite_plan()  # the request's own numbers did it (weights near 1e308, a duration of 1e202 s)
    doc = {
        "trajectory": arrays[0], "velocities": arrays[1], "accelerations": arrays[2],
        "times": np.arange(result.n_frames) / result.frame_rate, "dof_names": list(result.dof_names),
        "residuals": [{"constraint": c, "kind": k, "frame": f, "joint": j, "target": t, "achieved": a}
                      for (c, k, f, j), t, a in zip(result.residual_labels, result.residual_targets.tolist(),
                                                    result.residual_achieved.tolist(), strict=True)],
        "max_residual": result.max_residual, "objective": objective, "objective_value": result.objective,
        "method": result.method, "status": result.status, "solve_time_s": result.solve_time_s,
        "frame_rate": result.frame_rate, "class": label,
        "kernel_set": {"name": row.name, "version": row.version, "digest": row.digest}, "recording": recording,
    }
    return orjson.dumps(doc, option=orjson.OPT_SERIALIZE_NUMPY)
