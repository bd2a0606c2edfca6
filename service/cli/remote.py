"""Commands that talk to a running service through ``clients/`` (the one import that climbs, DESIGN.md):
``fpca kernels list | show REF | pull REF --out DIR``, ``fpca build NAME --dataset ID | --files ...``, and the
local ``fpca store check``. ``--remote`` (or ``FPCA_URL``) names the service, ``FPCA_TOKEN`` its token.
``fpca plan --remote URL REF ...`` is in :mod:`service.cli.plan`.
"""

from __future__ import annotations

import argparse
import os
import sys
from collections.abc import Callable
from dataclasses import dataclass
from pathlib import Path
from typing import Any, ParamSpec, TypeVar

from clients import FpcaApiError, FpcaClient
from fpca.errors import FpcaError, InputError
from service.schemas import JobOut

DEFAULT_URL = "http://127.0.0.1:8000"


P = ParamSpec("P")
T = TypeVar("T")


class RemoteError(FpcaError):
    """The service answered with an error (or could not be reached): one line, exit status 2."""


def remote_url(given: str | None) -> str:
    return given or os.environ.get("FPCA_URL") or DEFAULT_URL


def client(url: str | None) -> FpcaClient:
    return FpcaClient(remote_url(url), token=os.environ.get("FPCA_TOKEN") or None)


def call(fn: Callable[P, T], *args: P.args, **kwargs: P.kwargs) -> T:
    """A client call; its FpcaApiError as one line naming the field."""
    try:
        return fn(*args, **kwargs)
    except FpcaApiError as exc:
        where = f"{exc.field}: " if exc.field and not exc.message.startswith(f"{exc.field}:") else ""
        raise RemoteError(f"{where}{exc.message} ({exc.status or 'unreachable'} {exc.code})") from None


@dataclass(frozen=True)
class KernelsOptions:
    action: str
    ref: str | None
    remote: str | None
    out: Path | None
    json: bool


def run_kernels(opts: KernelsOptions) -> int:
    with client(opts.remote) as api:
        if opts.action == "list":
            listing = call(api.kernel_sets)
            if opts.json:
                print(listing.model_dump_json())
            for ks in [] if opts.json else listing.kernel_sets:
                print(f"{ks.name}@{ks.latest.version}  {ks.latest.digest[:12]}  {ks.n_versions} version(s)")
            return 0
        if opts.ref is None:
            raise InputError(f"fpca kernels {opts.action} needs a kernel set: NAME or NAME@VERSION")
        if opts.action == "show":
            version = call(api.version, opts.ref)
            print(version.model_dump_json(indent=None if opts.json else 2, by_alias=True))
            return 0
        return _pull(api, opts.ref, opts.out or Path(opts.ref.replace("@", "-")))


def _pull(api: Any, ref: str, out: Path) -> int:
    from fpca.kernel_set import KernelSet

    version = call(api.version, ref)
    data = call(api.download, f"{version.name}@{version.version}")
    kernel_set = KernelSet.from_bytes(data, source=f"{version.name}@{version.version}")
    if kernel_set.digest != version.digest:
        raise RemoteError(f"{version.name}@{version.version}: downloaded kernels have digest "
                          f"{kernel_set.digest[:12]}, the service says {version.digest[:12]}")
    kernel_set.save(out)
    print(f"{version.name}@{version.version} ({version.digest[:12]}) -> {out}/")
    return 0


@dataclass(frozen=True)
class BuildOptions:
    name: str
    dataset: str | None
    files: tuple[Path, ...]
    remote: str | None
    report: bool
    wait: bool


def run_build(opts: BuildOptions) -> int:
    if (opts.dataset is None) == (not opts.files):
        raise InputError("give --dataset ID (uploaded or server-side, e.g. bandai-namco-2/raise-up-right-hand) "
                         "or --files RECORDINGS..., not both")
    with client(opts.remote) as api:
        dataset = opts.dataset
        if opts.files:
            uploaded = call(api.upload, list(opts.files))
            print(f"uploaded {uploaded.n_files} file(s) as dataset {uploaded.id}", file=sys.stderr)
            dataset = uploaded.id
        assert dataset is not None
        job = call(api.build, opts.name, dataset, report=opts.report)
        print(f"job {job.id}: building {opts.name} from {dataset}", file=sys.stderr)
        if not opts.wait:
            print(job.model_dump_json())
            return 0
        final = call(api.wait, job.id, on_progress=_progress_bar())
    if final.state != "succeeded":
        message = final.error.message if final.error else final.state
        raise RemoteError(f"job {final.id} {final.state}: {message}")
    assert final.result is not None
    stages = ", ".join(f"{k} {v:.2f}s" for k, v in final.stages.items())
    print(f"{final.result.name}@{final.result.version} {final.result.digest[:12]} ({stages})")
    return 0


def _progress_bar() -> Callable[[JobOut], None] | None:
    if not sys.stderr.isatty():
        return None
    from tqdm import tqdm

    bar = tqdm(total=100, unit="%", leave=False)

    def update(job: JobOut) -> None:
        bar.set_description(job.stage)
        bar.update(int(job.progress * 100) - bar.n)

    return update


def run_store_check(home: str | None) -> int:
    from service.settings import Settings
    from service.store import check_store

    path = Path(home) if home else Settings(host="127.0.0.1").home
    if not (path / "store.sqlite3").exists():
        raise InputError("no store here", source=path)
    problems = check_store(path)
    for problem in problems:
        print(problem)
    print(f"{path}: {len(problems)} problem(s)")
    return 1 if problems else 0


def register(sub: argparse._SubParsersAction[argparse.ArgumentParser]) -> None:
    k = sub.add_parser("kernels", help="list, show or pull the kernel sets of a running service")
    k.add_argument("action", choices=["list", "show", "pull"],
                   help="list: every kernel set; show NAME[@V]: one version's classes, DOF and provenance; "
                        "pull NAME[@V]: download its kernel_set.npz")
    k.add_argument("ref", nargs="?", help="NAME or NAME@VERSION (show, pull)")
    k.add_argument("--remote", metavar="URL", help=f"the service (default $FPCA_URL or {DEFAULT_URL})")
    k.add_argument("--out", help="pull: the folder to write kernel_set.npz into (default NAME-VERSION)")
    k.add_argument("--json", action="store_true", help="print the service's JSON")
    k.set_defaults(run=lambda ns: run_kernels(KernelsOptions(ns.action, ns.ref, ns.remote,
                                                             Path(ns.out) if ns.out else None, ns.json)))

    b = sub.add_parser("build", help="build a new kernel-set version on a running service (a job)")
    b.add_argument("name", help="kernel set name")
    b.add_argument("--dataset", help="an uploaded dataset id, or a server-side one: bandai-namco-2/<motion>, west")
    b.add_argument("--files", nargs="+", help="recordings to upload first (.bvh, .bvh.gz, .csv, .mat)")
    b.add_argument("--remote", metavar="URL", help=f"the service (default $FPCA_URL or {DEFAULT_URL})")
    b.add_argument("--no-report", action="store_true", help="skip the analysis report and recording")
    b.add_argument("--no-wait", action="store_true", help="print the job and return at once")
    b.set_defaults(run=lambda ns: run_build(BuildOptions(ns.name, ns.dataset, tuple(Path(f) for f in ns.files or ()),
                                                         ns.remote, not ns.no_report, not ns.no_wait)))

    s = sub.add_parser("store", help="check the embedded store (SQLite integrity, blobs, digests)")
    s.add_argument("action", choices=["check"],
                   help="check: SQLite integrity, every blob's SHA-256 and every version's digest")
    s.add_argument("--data-dir", help="the store's directory (default $FPCA_HOME)")
    s.set_defaults(run=lambda ns: run_store_check(ns.data_dir))

