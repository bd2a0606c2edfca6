"""``fpca bag``: MCAP bags (ROS 2: Foxglove, PlotJuggler, ``ros2 bag``) of recordings, plans and stored trials.

- ``fpca bag recording FILE -o OUT.mcap``: a BVH file as ``sensor_msgs/msg/JointState`` of every channel, with
  its skeleton (``fpca analyze`` reads the bag as it reads the file), or a glove CSV as its sensors;
- ``fpca bag plan PLAN.json -o OUT.mcap [--joint-names a,b,c,d]``: a plan document (``fpca plan --out``, the
  HTTP or Zenoh answer) as its ``trajectory_msgs/msg/JointTrajectory`` and its frames as JointState;
- ``fpca bag trial DATASET TRIAL -o OUT.mcap [--url URL]``: a trial stored by a running service
  (``GET /v1/datasets/{dataset}/trials/{trial}/trial.mcap``).
"""

from __future__ import annotations

import argparse
import json
import os
from dataclasses import dataclass
from pathlib import Path

from fpca.errors import DataNotFoundError, InputError

DEFAULT_URL = "http://127.0.0.1:8000"


@dataclass(frozen=True)
class BagOptions:
    what: str
    source: tuple[str, ...]
    out: Path
    joint_names: tuple[str, ...] | None = None
    url: str = DEFAULT_URL

    @classmethod
    def from_args(cls, ns: argparse.Namespace) -> BagOptions:
        names = tuple(n.strip() for n in ns.joint_names.split(",")) if getattr(ns, "joint_names", None) else None
        source = (ns.file,) if ns.what != "trial" else (ns.dataset, ns.trial)
        return cls(ns.what, source, Path(ns.out), names, getattr(ns, "url", None) or DEFAULT_URL)


def register(sub: argparse._SubParsersAction[argparse.ArgumentParser]) -> None:
    b = sub.add_parser("bag", help="write MCAP bags (ROS 2 JointState / JointTrajectory) of recordings, plans, trials")
    kinds = b.add_subparsers(dest="what", required=True)
    rec = kinds.add_parser("recording", help="a .bvh[.gz] (every channel and its skeleton) or glove .csv")
    rec.add_argument("file", help="the recording")
    plan = kinds.add_parser("plan", help="a plan document (JSON) as JointTrajectory + JointState")
    plan.add_argument("file", help="the plan JSON (fpca plan --out plan.json, or the service's answer)")
    plan.add_argument("--joint-names", metavar="A,B,...", help="the robot's joint names for the plan's DOF, in "
                                                               "order (default: the DOF names)")
    trial = kinds.add_parser("trial", help="a trial a running service stored (ingest, ROS 2 recordings)")
    trial.add_argument("dataset", help="the ingest dataset's name (or its id)")
    trial.add_argument("trial", help="the trial's name in that dataset")
    trial.add_argument("--url", help=f"the service (default {DEFAULT_URL}); FPCA_TOKEN is sent when set")
    for p in (rec, plan, trial):
        p.add_argument("-o", "--out", required=True, help="the .mcap file to write")
    b.set_defaults(run=lambda ns: run(BagOptions.from_args(ns)))


def run(opts: BagOptions) -> int:
    from fpca.io.atomic import atomic_write_bytes

    data = _bag(opts)
    atomic_write_bytes(opts.out, data)
    print(f"wrote {opts.out} ({len(data)} bytes)")
    return 0


def _bag(opts: BagOptions) -> bytes:
    from service.ros2 import bags

    if opts.what == "trial":
        return _download(opts)
    path = Path(opts.source[0])
    if not path.is_file():
        raise DataNotFoundError(f"{path}: no such file")
    if opts.what == "recording":
        return bags.recording_bag(path)
    try:
        plan = json.loads(path.read_text())
        return bags.plan_bag(plan, opts.joint_names)
    except (ValueError, KeyError, TypeError) as exc:
        field = "joint_names" if "joint_names" in str(exc) else "plan"
        raise InputError(f"not a plan document: {exc}", source=path, field=field) from None


def _download(opts: BagOptions) -> bytes:
    import httpx

    dataset, trial = opts.source
    headers = {"Authorization": f"Bearer {os.environ['FPCA_TOKEN']}"} if os.environ.get("FPCA_TOKEN") else {}
    url = f"{opts.url.rstrip('/')}/v1/datasets/{dataset}/trials/{trial}/trial.mcap"
    try:
        response = httpx.get(url, headers=headers, timeout=60)
    except httpx.HTTPError as exc:
        raise InputError(f"{url}: {exc}", field="url") from None
    if response.status_code != 200:
        raise InputError(f"{url}: {response.status_code} {response.text[:300]}", field="trial")
    return response.content
