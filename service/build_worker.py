"""The build worker: a process of its own (spawned, not forked: the server has live threads and sockets) that
reads a dataset and learns a kernel set (``build``), or computes a version's analysis report and its Rerun
recording (``report``), reporting stage and progress to the server over a pipe.

Reading a few hundred recordings and the analysis are CPU-bound (seconds): in the server they would hold the GIL
while plans are served. The worker dies with the server (``PR_SET_PDEATHSIG``: in fact with the *thread* that
started it, so :class:`service.core.jobs.JobManager` starts every worker from one thread that lives as long as it
does) and writes nothing: the server stores what it sends. A build's ``done`` only frees the worker: its job
succeeded when the server committed its kernels. Messages, each a tuple: ``("progress", job, stage,
fraction, stage times)``, ``("kernels", job, blob, digest, summary, provenance, stage times)``, ``("report", job,
report, stage times)``, ``("recording", job, rrd bytes, stage times)``, ``("done", job, stage times)``,
``("failed", job, error body)``.
"""

from __future__ import annotations

import ctypes
import hashlib
import os
import signal
import time
import traceback
from collections.abc import Callable, Iterable, Iterator
from multiprocessing.connection import Connection
from pathlib import Path
from typing import Any, TypeVar

from threadpoolctl import threadpool_limits

import fpca
from fpca.analysis import AnalysisConfig, analyze, preprocess
from fpca.errors import FpcaError
from fpca.io.arm import ArmSelection
from fpca.kernel_build import BuildConfig, build_kernel_set
from fpca.motion import MotionSet
from service.dataset_files import DatasetError, load_server_side, load_uploaded, scrub_paths
from service.ingest.trials import ingest_motion_set
from service.recording import analysis_recording_bytes
from service.schemas import BuildOptions
from service.settings import Settings
from service.store import files_digest

# 4 progress updates a second: each is a store write and an event, and 10 a second raised plan p99 during
# builds (bench_load)
PROGRESS_INTERVAL_S = 0.25
Send = Callable[[tuple[Any, ...]], None]
Progress = Callable[..., None]
T = TypeVar("T")


# ------------------------------------------------------------------------------------------ the worker process


def _die_with_parent() -> None:
    try:
        libc = ctypes.CDLL("libc.so.6", use_errno=True)
        libc.prctl(1, signal.SIGKILL)  # PR_SET_PDEATHSIG
    except OSError:  # pragma: no cover - not Linux: the broken pipe ends the worker instead
        pass


def ignore_interrupts() -> None:
    """Ctrl-C in the terminal of ``fpca serve`` reaches its whole process group: a worker leaves it to the server,
    which stops its workers itself (and they die with it), instead of printing a KeyboardInterrupt traceback."""
    signal.signal(signal.SIGINT, signal.SIG_IGN)


def worker_main(conn: Connection) -> None:
    """The worker's loop: one build at a time, until the pipe closes."""
    _die_with_parent()
    ignore_interrupts()
    os.nice(10)  # on 2 cores, plans (the server) get the CPU first
    # the module's imports warm the worker (the first build does not pay them) and come first: a limit set
    # before numpy and scipy load their BLAS limits nothing (measured: builds 5.9-15.5 s with 2 OpenBLAS +
    # 2 OpenMP threads vs 1.8-2.3 s with one)
    threadpool_limits(1)

    while True:
        try:
            message = conn.recv()
        except (EOFError, OSError):
            return
        kind, job_id, spec = message
        try:
            (run_build if kind == "build" else run_report)(job_id, spec, conn.send)
        except BrokenPipeError:
            return
        except Exception as exc:  # noqa: BLE001 - reported to the job, never lost
            conn.send(("failed", job_id, _error_body(exc, spec)))


def _error_body(exc: BaseException, spec: dict[str, Any] | None = None) -> dict[str, Any]:
    """The job's error: what failed, naming the dataset's files as the client knows them (relative to the data
    root, or by their uploaded names), never a path of the server."""
    known: list[tuple[str | None, str]] = [(f.get("path"), f.get("name", "")) for f in (spec or {}).get("files") or ()]
    known.append(((spec or {}).get("data_root"), ""))
    if isinstance(exc, FpcaError):
        return {"code": "invalid_request", "message": scrub_paths(str(exc), known),
                "field": getattr(exc, "field", None) or "dataset"}
    if isinstance(exc, DatasetError):
        return {"code": exc.code, "message": scrub_paths(str(exc), known), "field": exc.field}
    lines = traceback.format_exc(limit=3).splitlines()
    where = f" ({lines[-2].strip()})" if len(lines) >= 2 else ""
    return {"code": "internal", "message": scrub_paths(f"the build failed unexpectedly: {type(exc).__name__}: {exc}"
                                                       f"{where}", known)}


def _files_digest(paths: Iterable[Path]) -> str:
    return files_digest((p.name, hashlib.sha256(p.read_bytes()).hexdigest()) for p in paths)


def _progress_sender(job_id: str, send: Send) -> tuple[Progress, Callable[[str], None], dict[str, float]]:
    """(progress(stage, fraction, force=False), lap(stage), stages): throttled progress and stage times."""
    stages: dict[str, float] = {}
    clock = [time.perf_counter()]
    last = [0.0]

    def progress(stage: str, fraction: float, force: bool = False) -> None:
        now = time.perf_counter()
        if force or now - last[0] >= PROGRESS_INTERVAL_S:
            last[0] = now
            send(("progress", job_id, stage, round(fraction, 4), dict(stages)))

    def lap(stage: str) -> None:
        now = time.perf_counter()
        stages[stage] = round(now - clock[0], 4)
        clock[0] = now

    return progress, lap, stages


def _read_dataset(spec: dict[str, Any], options: BuildOptions,
                  progress: Progress, share: float) -> tuple[MotionSet, str]:
    """(MotionSet, dataset digest) of an uploaded or server-side dataset, telling progress per file."""
    def reading(items: Iterable[T]) -> Iterator[T]:
        items = list(items)
        for i, item in enumerate(items):
            progress("reading", share * i / max(1, len(items)))
            yield item

    progress("reading", 0.0, force=True)
    if spec.get("ingest") is not None:  # an ingest dataset: its complete trials, read by the server
        return ingest_motion_set(spec["ingest"], options.styles), spec["ingest"]["digest"]
    if spec.get("files") is not None:
        files = spec["files"]
        paths = {f["sha256"]: Path(f["path"]) for f in files}
        ms = load_uploaded(files, lambda sha: paths[sha], options.styles, reading, _arm(options))
        return ms, files_digest((f["name"], f["sha256"]) for f in files)
    settings = Settings(data=spec.get("data_root"), host="127.0.0.1", token=None)
    ms = load_server_side(spec["dataset"], settings, options.styles, options.motion, reading, _arm(options))
    return ms, _files_digest(Path(t.source) for t in ms)


def _arm(options: BuildOptions) -> ArmSelection | None:
    """Which arm of BVH recordings the build reads (``ArmSelection``; None for the default right arm)."""
    return None if options.arm is None and options.side == "right" else ArmSelection(options.arm, options.side)


def run_build(job_id: str, spec: dict[str, Any], send: Send) -> None:
    """Read the dataset and learn the kernel set; the server stores it as the new version."""
    options = BuildOptions.model_validate(spec["options"])
    progress, lap, stages = _progress_sender(job_id, send)
    ms, dataset_digest = _read_dataset(spec, options, progress, 0.6)
    lap("reading")
    config = BuildConfig(n_harmonics=options.n_harmonics, n_basis=options.n_basis, phase=options.phase)
    kernel_set = build_kernel_set(ms, config, lambda stage, f: progress(stage, 0.6 + 0.35 * f))
    lap("kernels")
    provenance = {"dataset": spec["dataset"], "dataset_digest": dataset_digest, "options": options.model_dump(),
                  "package_version": fpca.__version__, "n_trials": len(ms), "classes": list(ms.classes),
                  "analysis": {"kernels": "per class, every principal posture, the class's median length, "
                                          "harmonics capped by the class's trial count", **config.__dict__},
                  "built_at": time.strftime("%Y-%m-%dT%H:%M:%SZ", time.gmtime()), "stage_times_s": dict(stages)}
    send(("kernels", job_id, kernel_set.to_bytes(), kernel_set.digest, kernel_set.summary(), provenance,
          dict(stages)))
    send(("done", job_id, dict(stages)))


def run_report(job_id: str, spec: dict[str, Any], send: Send) -> None:
    """The analysis report (variance tables, recognition, outliers) and its Rerun recording of a version."""
    options = BuildOptions.model_validate(spec["options"])
    progress, lap, stages = _progress_sender(job_id, send)
    ms, _ = _read_dataset(spec, options, progress, 0.1)
    lap("reading")
    progress("analysis", 0.1, force=True)
    config = AnalysisConfig(n_harmonics=10, seed=options.seed)
    report = analyze(ms, config)
    lap("analysis")
    send(("report", job_id, report.to_dict(), dict(stages)))
    progress("recording", 0.9, force=True)
    recording = analysis_recording_bytes(report, preprocess(ms, config), raw=ms)
    lap("recording")
    send(("recording", job_id, recording, dict(stages)))
    send(("done", job_id, dict(stages)))


