"""``fpca plan``: a humanlike trajectory from a kernel set, for a request file or a task given by flags.

Both ways build the wire model (:class:`service.schemas.PlanRequestIn`, the request document the HTTP API
and Zenoh take too) and plan it on the service's own path (:func:`service.core.plans.solve`, every objective),
writing the same plan document (:func:`service.core.wire.plan_document`; a local plan's ``kernel_set`` names the
path it was loaded from). So the CLI accepts exactly what the service accepts and answers what it answers.
Errors name where the problem is: the request file and the field path (``req.json: constraints[2].values:
...``), or the flag (``--start: 3 values for 4 joints``).
"""

from __future__ import annotations

import argparse
import json
import math
import re
import sys
from collections.abc import Callable, Sequence
from dataclasses import dataclass
from pathlib import Path
from typing import TYPE_CHECKING, Any

from fpca.errors import FpcaError, InputError
from fpca.io.atomic import atomic_write_text
from fpca.io.text_file import parse_json, read_json, read_text
from fpca.kernel_set import KernelSet
from fpca.planning import ClassPlanner, PlanRequest, PlanResult
from service.cli.options import (
    add_arm_options,
    add_recording_options,
    arm_selection,
    flag_error,
    positive_or_none,
    recording_target,
)
from service.core.errors import ServiceError, parse
from service.core.plans import checked_request, drawn_samples, plan_checked, with_samples
from service.core.wire import plan_document
from service.plan_io import write_result
from service.schemas import MAX_SAMPLES, KernelSetRef, PlanRequestIn, PlanResultOut, SamplesIn

if TYPE_CHECKING:

    from fpca.io.arm import ArmSelection
    from service.recording import RecordingTarget

Pose = tuple[float | None, ...]  # None leaves a joint free
POSE_FLAGS = ("--start", "--end", "--via")
# A value that argparse would take for an option: "-0.02,..." (and "-nan", "-inf", ".5" after a minus).
_NEGATIVE_VALUE = re.compile(r"-(\d|\.\d|nan|inf)", re.IGNORECASE)
# The flag behind each top-level field of the request the flags build.
FIELD_FLAGS = {"class": "--class", "label": "--class", "n_frames": "--n-frames", "frame_rate": "--frame-rate",
               "objective": "--objective", "score_bounds": "--score-bounds", "joint_limits": "--joint-limits",
               "units": "--degrees", "samples": "--samples"}


@dataclass(frozen=True)
class Via:
    frame: int
    pose: Pose


@dataclass(frozen=True)
class PlanOptions:
    """``fpca plan``'s options: a request file, or the task as flags (poses in rad, or deg with ``degrees``)."""

    kernels: Path
    label: str | None = None
    request: Path | None = None
    n_frames: int | None = None
    frame_rate: float | None = None
    start: Pose | None = None
    end: Pose | None = None
    via: tuple[Via, ...] = ()
    zero_velocity: bool = False
    degrees: bool = False
    objective: str = "map"
    score_bounds: bool = False
    joint_limits: str | None = None  # "nao" or a JSON file of [lower, upper] pairs
    out: Path | None = None
    reference: Path | None = None
    json: bool = False
    remote: str | None = None
    arm: ArmSelection | None = None  # which arm of --reference a .bvh output is written into
    rerun: RecordingTarget | None = None
    samples: int | None = None  # sampled plans beside the plan (--samples; overrides a request file's)
    seed: int = 0

    @classmethod
    def from_args(cls, ns: argparse.Namespace) -> PlanOptions:
        task_flags = {"--n-frames": ns.n_frames is not None, "--frame-rate": ns.frame_rate is not None,
                      "--start": ns.start is not None, "--end": ns.end is not None, "--via": bool(ns.via),
                      "--zero-velocity": ns.zero_velocity, "--degrees": ns.degrees,
                      "--objective": ns.objective is not None, "--score-bounds": ns.score_bounds is not None,
                      "--joint-limits": ns.joint_limits is not None}
        given = [flag for flag, present in task_flags.items() if present]
        if ns.request and given:
            raise InputError(f"give --request FILE or the task as flags, not both (got {', '.join(given)}; "
                             "the request file sets those)")
        return cls(kernels=Path(ns.kernels), label=ns.label, request=Path(ns.request) if ns.request else None,
                   n_frames=positive_or_none(ns.n_frames, "--n-frames"),
                   frame_rate=positive_or_none(ns.frame_rate, "--frame-rate"),
                   start=None if ns.start is None else parse_pose(ns.start, "--start"),
                   end=None if ns.end is None else parse_pose(ns.end, "--end"),
                   via=tuple(parse_via(v) for v in ns.via or ()), zero_velocity=ns.zero_velocity,
                   degrees=ns.degrees, objective=ns.objective or "map", score_bounds=bool(ns.score_bounds),
                   joint_limits=ns.joint_limits, out=Path(ns.out) if ns.out else None,
                   reference=Path(ns.reference) if ns.reference else None, json=ns.json, remote=ns.remote,
                   arm=arm_selection(ns), rerun=recording_target(ns.rerun, ns.spawn),
                   **_samples_options(ns))


def _samples_options(ns: argparse.Namespace) -> dict[str, Any]:
    """``samples`` and ``seed`` of ``--samples N --seed S`` (checked as the wire checks ``samples``)."""
    if ns.samples is None:
        if ns.seed is not None:
            raise flag_error("--seed", "is the seed of --samples: give --samples N too")
        return {}
    seed = 0 if ns.seed is None else ns.seed
    if not 1 <= ns.samples <= MAX_SAMPLES:
        raise flag_error("--samples", f"{ns.samples} is outside 1..{MAX_SAMPLES}")
    if seed < 0:
        raise flag_error("--seed", f"must be a non-negative integer, got {seed}")
    return {"samples": ns.samples, "seed": seed}


def parse_pose(text: str, flag: str) -> Pose:
    """``v1,v2,...``; ``nan`` (or nothing) leaves a joint free."""
    if not isinstance(text, str):  # argparse (3.11) turns a value of "--" into []
        raise flag_error(flag, "expected comma-separated values v1,v2,... ('nan' = free)")
    values: list[float | None] = []
    for part in text.split(","):
        word = part.strip()
        if word.lower() in {"nan", ""}:
            values.append(None)
            continue
        try:
            value = float(word)
        except ValueError:
            raise flag_error(flag, f"not a number: {word!r} in {text!r} (comma-separated, 'nan' = free)") from None
        if not math.isfinite(value):
            raise flag_error(flag, f"not a finite number: {word!r} in {text!r}")
        values.append(value)
    return tuple(values)


def parse_via(text: str) -> Via:
    if not isinstance(text, str):  # argparse (3.11) turns a value of "--" into []
        raise flag_error("--via", "expected FRAME:v1,v2,...")
    frame, _, values = text.partition(":")
    if not frame.strip().isdigit():
        raise flag_error("--via", f"{text!r}: expected FRAME:v1,v2,...")
    return Via(int(frame), parse_pose(values, "--via"))


def attach_pose_values(argv: Sequence[str]) -> list[str]:
    """``--end -0.02,-1.3`` as ``--end=-0.02,-1.3``: argparse would take a value starting with ``-`` for an
    option and reject the flag as missing its value."""
    out: list[str] = []
    args = list(argv)
    i = 0
    while i < len(args):
        token = args[i]
        if token == "--":
            return out + args[i:]
        if token in POSE_FLAGS and i + 1 < len(args) and _NEGATIVE_VALUE.match(args[i + 1]):
            out.append(f"{token}={args[i + 1]}")
            i += 2
            continue
        out.append(token)
        i += 1
    return out


def register(sub: argparse._SubParsersAction[argparse.ArgumentParser]) -> None:
    pl = sub.add_parser("plan", help="plan a humanlike trajectory from a kernel set")
    pl.add_argument("kernels", help="kernel set folder (from fpca analyze --out) or kernel_set.npz; with --remote, "
                    "a kernel set of the service: NAME or NAME@VERSION")
    pl.add_argument("--class", dest="label", metavar="CLASS",
                    help="motion class (default: the request's, or the only one)")
    pl.add_argument("--request", help="plan request JSON (the format: service/schemas.py, PlanRequestIn)")
    pl.add_argument("--n-frames", type=int, help="number of frames of the plan (with --start and --end)")
    pl.add_argument("--frame-rate", type=float, help="Hz (default: the class's median duration)")
    pl.add_argument("--start", help="start pose v1,v2,... (rad; 'nan' leaves a joint free)")
    pl.add_argument("--via", action="append", help="FRAME:v1,v2,... (repeatable)")
    pl.add_argument("--end", help="end pose")
    pl.add_argument("--zero-velocity", action="store_true", help="zero velocity at every constrained frame")
    pl.add_argument("--degrees", action="store_true", help="poses and limits in degrees")
    pl.add_argument("--objective", choices=["map", "velocity", "mix", "warp"],
                    help="map (default: the held-out winner), velocity (the thesis's velocity shape), mix, or warp "
                         "(map in registered time; kernel sets with amplitude-phase kernels)")
    pl.add_argument("--score-bounds", action=argparse.BooleanOptionalAction,
                    help="keep the plan inside the class's score region (default: off)")
    pl.add_argument("--joint-limits", help="JSON file of [lower, upper] pairs, or 'nao'")
    pl.add_argument("--out", help="output .json, .csv or .bvh (with --reference)")
    pl.add_argument("--reference", help="BVH whose skeleton a .bvh output uses")
    add_arm_options(pl)
    pl.add_argument("--json", action="store_true", help="print the whole plan document (JSON) instead of a summary")
    pl.add_argument("--samples", type=int, metavar="N",
                    help=f"also draw N sampled plans (1..{MAX_SAMPLES}): the class's score prior conditioned on the "
                         "constraints, each meeting them exactly; overrides a request file's \"samples\"")
    pl.add_argument("--seed", type=int, metavar="SEED",
                    help="seed of --samples (default 0): the same seed gives the same samples everywhere")
    add_recording_options(pl, "the plan (with --reference: the skeleton and NAO's arm moving with it)")
    pl.add_argument("--remote", metavar="URL", help="plan on a running service (e.g. http://127.0.0.1:8000; "
                    "$FPCA_URL) instead of a local kernel set")
    pl.set_defaults(run=lambda ns: run(PlanOptions.from_args(ns)))


def run(opts: PlanOptions) -> int:
    if opts.remote is not None:
        if opts.rerun is not None:
            raise flag_error("--rerun", "records a local plan; ask a service for a recording with \"record\": true "
                             "in the request (or watch its live stream with `fpca view`)")
        return run_remote(opts)
    ks = KernelSet.load(opts.kernels)
    label, result, document = plan_locally(opts, ks)
    if opts.out is not None:
        write_result(result, document, opts.out, opts.reference, opts.arm)
    if opts.rerun is not None:
        _record(result, label, ks, opts.rerun, opts.reference, json.loads(document).get("samples"))
    if opts.json:
        print(document.decode())
    else:
        print(plan_summary(PlanResultOut.model_validate_json(document), opts.out))
    return 0


def plan_summary(result: PlanResultOut, out: Path | None) -> str:
    """What ``fpca plan`` prints without ``--json``: the plan in a few lines (class, kernel set, frames, objective
    and method, the largest miss of each constraint) and where the trajectory went."""
    k = result.kernel_set
    where = f"{k.name}@{k.version}" if k.version is not None else k.name
    lines = [f"planned {len(result.trajectory)} frames for {result.label!r} on {where} at {result.frame_rate:g} Hz "
             f"({result.objective} objective, {result.method}, {result.solve_time_s * 1e3:.2f} ms, "
             f"max residual {result.max_residual:.2e})"]
    worst: dict[str, float] = {}
    for r in result.residuals:
        worst[r.constraint] = max(worst.get(r.constraint, 0.0), abs(r.achieved - r.target))
    lines += [f"  {name or '(unnamed)'}: largest miss {miss:.2e}" for name, miss in worst.items()]
    lines.append(f"-> {out}" if out is not None else
                 "(trajectory not shown: --out plan.json|plan.csv|plan.bvh writes it, --json prints it)")
    return "\n".join(lines)


def plan_locally(opts: PlanOptions, ks: KernelSet) -> tuple[str, PlanResult, bytes]:
    """(class, plan, plan document) of the request file or flags against a local kernel set, on the service's
    plan path (:mod:`service.core.plans`); errors name the file and field, or the flag."""
    if opts.request is not None:
        path = opts.request
        label, request = request_from_file(path, ks, opts.label)
        located: Callable[[ServiceError], InputError] = lambda exc: _in_file(exc, path)  # noqa: E731
    else:
        label, request, flags = _request_and_flags(opts, ks)
        located = lambda exc: _as_flag(exc, flags)  # noqa: E731
    try:
        planner = ClassPlanner.of(ks, label)
        result = plan_checked(planner, request)
        document = plan_document(result, label, local_ref(ks, opts.kernels))
        return label, result, with_samples(document, drawn_samples(planner, request, result, _samples_of(opts)))
    except ServiceError as exc:
        raise located(exc) from None


def _samples_of(opts: PlanOptions) -> SamplesIn | None:
    """The samples the plan asks for: ``--samples`` (and ``--seed``), else the request file's."""
    if opts.samples is not None:
        return SamplesIn(n=opts.samples, seed=opts.seed)
    return read_request(opts.request).samples if opts.request is not None else None


def local_ref(ks: KernelSet, path: Path) -> KernelSetRef:
    """The ``kernel_set`` of a local plan: the file's name, its digest and path, no version."""
    name = path.name.removesuffix(".npz") if path.name != "kernel_set.npz" else path.parent.name
    return KernelSetRef(name=name or "local", digest=ks.digest, path=str(path))


def _record(result: PlanResult, label: str, ks: KernelSet, target: RecordingTarget, reference: Path | None,
            samples: list[Any] | None = None) -> None:
    """The plan per DOF with its velocities and constraints beside quintic, ProMP and the class mean (and, with a
    reference BVH, the recorded motion, its skeleton and the hand paths; with samples, their fan around the plan)."""
    import numpy as np

    from fpca.io.arm import read_arm_trial
    from service.recording import PLAN_APPLICATION_ID, plan_comparison
    from service.recording.stream import record_to

    trial = read_arm_trial(str(reference)) if reference is not None and reference.suffix != ".json" else None
    layout = plan_comparison(result, label, kernels=ks[label], trial=trial,
                             samples=None if samples is None else np.asarray(samples))
    record_to(target, PLAN_APPLICATION_ID, layout.blueprint(), layout.log)
    print(f"Rerun recording of the plan sent to {target.describe()}", file=sys.stderr)


def run_remote(opts: PlanOptions) -> int:
    """The same request, planned by a service: the file's document or the flags' sent as written."""
    from service.cli.remote import call, client

    ref = str(opts.kernels)
    with client(opts.remote) as api:
        if opts.request is not None:
            doc: dict[str, Any] = read_request(opts.request).model_dump(by_alias=True, exclude_unset=True)
            if opts.label is not None:
                doc["class"] = opts.label
            if opts.samples is not None:
                doc["samples"] = {"n": opts.samples, "seed": opts.seed}
        else:
            doc, _ = request_document(opts, len(call(api.version, ref).dof_names))
        result = call(api.plan, ref, doc)
    text = result.model_dump_json(by_alias=True)
    if opts.out is not None:
        if opts.out.suffix not in {".json", ".csv"}:
            raise flag_error("--out", "with --remote, write .json or .csv")
        atomic_write_text(opts.out, text if opts.out.suffix == ".json" else _csv(result))
    print(text if opts.json else plan_summary(result, opts.out))
    return 0


def _csv(result: PlanResultOut) -> str:
    lines = [",".join(["time", *result.dof_names])]
    lines += [",".join([f"{t:.6f}", *(f"{v:.10g}" for v in row)]) for t, row in zip(result.times, result.trajectory,
                                                                                  strict=True)]
    return "\n".join(lines) + "\n"


# ------------------------------------------------------------------------------------------ request file


def read_request(path: Path) -> PlanRequestIn:
    """The wire request of a JSON file; InputError naming the file (and the line, or the field path)."""
    text = read_text(path)
    parse_json(text, path)
    try:
        return parse(PlanRequestIn, text)
    except ServiceError as exc:
        raise _in_file(exc, path) from None


def request_from_file(path: Path, ks: KernelSet, label: str | None = None) -> tuple[str, PlanRequest]:
    """(class, library request) of a request file checked against ``ks`` as the service checks it; ``label``
    (``--class``) overrides the file's class. InputError naming the file and field."""
    request = read_request(path)
    if label is not None:
        request = request.model_copy(update={"label": _known_class(ks, label)})
    try:
        return checked_request(ks, request)
    except ServiceError as exc:
        raise _in_file(exc, path) from None


def _in_file(exc: ServiceError, path: Path) -> InputError:
    """``<file>: <field path>: <message>``."""
    field, message = exc.body.field, exc.body.message
    if field and not message.startswith(f"{field}: "):
        message = f"{field}: {message}"
    return InputError(message, source=path)


# ------------------------------------------------------------------------------------------ flags


def request_document(opts: PlanOptions, n_dof: int) -> tuple[dict[str, Any], list[str]]:
    """The request document of the flags, and the flag behind each of its constraints."""
    if opts.n_frames is None or opts.start is None or opts.end is None:
        raise InputError("give --request FILE.json, or --n-frames, --start and --end (and optional --via)")
    constraints: list[dict[str, Any]] = [
        {"kind": "position", "frame": 0, "values": list(opts.start), "name": "start"},
        {"kind": "position", "frame": opts.n_frames - 1, "values": list(opts.end), "name": "end"},
        *({"kind": "position", "frame": v.frame, "values": list(v.pose), "name": f"via {i + 1}"}
          for i, v in enumerate(opts.via))]
    flags = ["--start", "--end", *(["--via"] * len(opts.via))]
    if opts.zero_velocity:
        constraints += [{"kind": "velocity", "frame": c["frame"], "values": [0.0] * n_dof,
                         "name": f"{c['name']} velocity"} for c in list(constraints)]
        flags += ["--zero-velocity"] * (len(constraints) - len(flags))
    doc: dict[str, Any] = {"n_frames": opts.n_frames, "constraints": constraints, "objective": opts.objective,
                           "score_bounds": opts.score_bounds, "units": "deg" if opts.degrees else "rad"}
    if opts.label is not None:
        doc["class"] = opts.label
    if opts.frame_rate is not None:
        doc["frame_rate"] = opts.frame_rate
    if opts.joint_limits is not None:
        doc["joint_limits"] = "nao" if opts.joint_limits == "nao" else read_json(Path(opts.joint_limits))
    if opts.samples is not None:
        doc["samples"] = {"n": opts.samples, "seed": opts.seed}
    return doc, flags


def request_from_flags(opts: PlanOptions, ks: KernelSet) -> tuple[str, PlanRequest]:
    """(class, library request) of the task given by flags, checked as the service checks it; errors name the
    flag."""
    label, request, _ = _request_and_flags(opts, ks)
    return label, request


def _request_and_flags(opts: PlanOptions, ks: KernelSet) -> tuple[str, PlanRequest, list[str]]:
    doc, flags = request_document(opts, len(ks.dof_names))
    try:
        wire = parse(PlanRequestIn, json.dumps(doc))
        if wire.label is not None:
            _known_class(ks, wire.label)
        label, request = checked_request(ks, wire)
    except ServiceError as exc:
        raise _as_flag(exc, flags) from None
    return label, request, flags


def _as_flag(exc: ServiceError, constraint_flags: Sequence[str]) -> InputError:
    """The error of a request built from flags, worded for the flag (``constraints[0].values`` -> ``--start``)."""
    field, message = exc.body.field, exc.body.message
    if not field:
        return InputError(message)
    rest = message.removeprefix(f"{field}: ")
    found = re.match(r"constraints\[(\d+)\]", field)
    if found:
        return flag_error(constraint_flags[int(found[1])], rest)
    head = re.match(r"[A-Za-z_]+", field)
    flag = FIELD_FLAGS.get(head[0]) if head else None
    if head is None or flag is None:
        return InputError(message)
    suffix = field[len(head[0]):]
    return flag_error(f"{flag} {suffix}" if suffix else flag, rest)


def _known_class(ks: KernelSet, label: str) -> str:
    """``label`` (given by ``--class``) if ``ks`` has that class; else the kernel set's error, naming the known ones."""
    try:
        ks[label]
    except FpcaError as exc:
        raise flag_error("--class", exc.reason if isinstance(exc, InputError) else str(exc)) from None
    return label
