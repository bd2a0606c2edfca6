"""A robot's side of the service, to copy: plan a reach over Zenoh, re-plan whenever the kernels are rebuilt.

    python -m clients.examples.robot_replan --connect tcp/127.0.0.1:7447 --kernel-set default --class normal

The task is the thesis's: pass a start, a via and an end pose (joint angles in rad, in the kernel set's DOF
order) with zero velocity at all three. ``--once`` exits after the first plan; ``--wait-version N`` waits up to
N seconds for one new version, re-plans with it and exits (1 if none came).
"""

from __future__ import annotations

import argparse
import sys
import threading

from clients import FpcaApiError, FpcaZenohClient
from service.schemas import KernelSetRef, PlanResultOut

# The task: joint angles (rad) for the default kernels' DOF (shoulder x, y, z, elbow flexion of the right arm).
# Put your robot's poses here (or map them into the kernel set's DOF first).
START = [-0.05, -1.3, 0.2, 0.3]
VIA = [-1.1, -0.2, -1.35, 2.05]
END = [0.1, -0.75, -1.1, 0.35]
ZERO = [0.0, 0.0, 0.0, 0.0]


def thesis_task(label: str, n_frames: int = 60, frame_rate: float = 30.0) -> dict[str, object]:
    """The plan request: positions and zero velocities at the start, via (40% of the way) and end frames."""
    frames = {"start": 0, "via": round(0.4 * (n_frames - 1)), "end": n_frames - 1}
    poses = {"start": START, "via": VIA, "end": END}
    constraints = []
    for name, frame in frames.items():
        constraints.append({"kind": "position", "frame": frame, "values": poses[name], "name": name})
        constraints.append({"kind": "velocity", "frame": frame, "values": ZERO, "name": f"{name} at rest"})
    return {"class": label, "n_frames": n_frames, "frame_rate": frame_rate, "constraints": constraints}


def report(plan: PlanResultOut) -> None:
    ks = plan.kernel_set
    print(f"planned {len(plan.trajectory)} frames with {ks.name}@{ks.version} (digest {ks.digest[:12]}): "
          f"max residual {plan.max_residual:.2e}, {plan.method}, {plan.solve_time_s * 1e3:.2f} ms", flush=True)


def main(argv: list[str] | None = None) -> int:
    p = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    p.add_argument("--connect", default="tcp/127.0.0.1:7447", help="the service's (or a router's) Zenoh endpoint")
    p.add_argument("--kernel-set", default="default", help="kernel set name (its latest version is used)")
    p.add_argument("--class", dest="label", default="normal", help="motion class (style) to move like")
    p.add_argument("--n-frames", type=int, default=60)
    p.add_argument("--once", action="store_true", help="exit after the first plan")
    p.add_argument("--wait-version", type=float, metavar="N", help="wait N s for one new version, then exit")
    args = p.parse_args(argv)
    request = thesis_task(args.label, args.n_frames)

    try:
        # A client-mode session through the service's endpoint; `with` closes it (an open session can hang exit).
        with FpcaZenohClient(args.connect, mode="client") as fpca:
            report(fpca.plan(args.kernel_set, request))
            if args.once:
                return 0

            # New versions arrive as publications; the callback runs on the client's own thread, so it may plan.
            replanned = threading.Event()

            def on_version(ref: KernelSetRef) -> None:
                print(f"new version {ref.name}@{ref.version}, digest {ref.digest}", flush=True)
                try:
                    report(fpca.plan(f"{ref.name}@{ref.version}", request))  # plan with exactly that version
                except FpcaApiError as exc:  # e.g. the new kernels lack this class
                    print(f"re-plan failed: {exc}", file=sys.stderr, flush=True)
                replanned.set()

            with fpca.subscribe_versions(args.kernel_set, on_version):
                print(f"waiting for new versions of {args.kernel_set!r} (Ctrl-C to stop)", flush=True)
                if args.wait_version is not None:
                    return 0 if replanned.wait(args.wait_version) else 1
                threading.Event().wait()  # forever, until Ctrl-C
    except FpcaApiError as exc:
        print(f"error: {exc}", file=sys.stderr)
        return 2
    except KeyboardInterrupt:
        return 0
    return 0


if __name__ == "__main__":
    sys.exit(main())
