"""The demo's planning part: a held-out evaluation, a novel motion planned for a style and exported as BVH,
and the thesis's NAO task. (The analysis part is ``fpca analyze``'s.)"""

from __future__ import annotations

import json
from pathlib import Path
from typing import Any

import numpy as np

from fpca.io.arm_export import write_arm_bvh
from fpca.io.atomic import atomic_write_text
from fpca.kernel_set import KernelSet
from fpca.motion import MotionSet
from fpca.motion_kernels import MotionKernels
from fpca.planning.constraints import PlanRequest, PlanResult, position, velocity
from fpca.planning.evaluation import EvaluationReport, evaluate, holdout_split
from fpca.planning.metrics import path_straightness, velocity_profile
from fpca.planning.planner import Planner
from fpca.preprocess import length_normalise
from fpca.registration.landmarks import hand_positions
from service.core.wire import plan_document
from service.recording import plan_comparison, record_evaluation_trial, record_nao_task
from service.recording.plans import record_layout
from service.schemas import KernelSetRef

DEMO_STYLE = "normal"


def demo_evaluation(ms: MotionSet, out: Path, seed: int = 0) -> tuple[EvaluationReport, MotionSet, MotionSet]:
    train, test = holdout_split(ms, 0.3, seed)
    report = evaluate(train, test)
    atomic_write_text(out / "evaluation.json", json.dumps(report.to_dict()))
    record_evaluation_trial(report.trials[0], test[0], out / f"evaluation_{test[0].name}.rrd")
    return report, train, test


def novel_motion(ms: MotionSet, out: Path, style: str = DEMO_STYLE, seed: int = 7) -> dict[str, Any]:
    """Plan a motion of ``style`` the data does not contain and write it into a recorded skeleton.

    The task: a motion sampled inside the style's score region gives new start, via (at 40% of the motion)
    and end poses; the plan meets them with zero velocity, within the style's recorded joint range (+-5 deg)
    on every frame. Written as BVH (``novel_{style}.bvh``) and JSON.
    """
    trials = ms.of_class(style)
    n = int(np.median([t.n_frames for t in trials]))
    kernels = MotionKernels(n_harmonics=29, n_basis=30, n_frames=n).fit(length_normalise(trials, n))
    sampled = kernels.sample(style, 1, rng=seed)[0]
    via = int(0.4 * (n - 1))
    zero = np.zeros(ms.n_dof)
    recorded = trials.stacked()
    limits = np.column_stack([recorded.min(axis=0), recorded.max(axis=0)]) + np.radians([-5.0, 5.0])
    request = PlanRequest(n, (position(sampled[0], 0, "start"), position(sampled[via], via, "via"),
                              position(sampled[-1], n - 1, "end"), velocity(zero, 0, "start velocity"),
                              velocity(zero, via, "via velocity"), velocity(zero, n - 1, "end velocity")),
                          frame_rate=trials[0].frame_rate, joint_limits=limits, score_bounds=False)
    result = Planner(kernels.classes_[style]).plan(request)
    reference = trials[0]
    bvh = write_arm_bvh(out / f"novel_{style}.bvh", reference.meta["bvh"], result.trajectory,  # type: ignore[arg-type]
                        reference.meta["arm"],  # type: ignore[arg-type]
                        frame_time=1.0 / result.frame_rate)
    ref = KernelSetRef(name=f"demo-{style}", digest=KernelSet.from_estimator(kernels).digest)
    atomic_write_text(out / f"novel_{style}.json", plan_document(result, style, ref).decode())
    hand = hand_positions(reference, result.trajectory)
    layout = plan_comparison(result, f"novel_{style}", kernels=kernels.classes_[style], trial=reference,
                             demonstrations=[t.data for t in trials], method=result.objective)
    record_layout(layout, out / f"novel_{style}.rrd")
    return {"style": style, "n_frames": n, "result": result, "bvh": bvh,
            "straightness": path_straightness(hand) if hand is not None else float("nan"),
            "peak_time": velocity_profile(hand, result.frame_rate).peak_time_fraction if hand is not None
            else float("nan")}


def render_novel(info: dict[str, Any]) -> str:
    r: PlanResult = info["result"]
    return (f"Novel {info['style']} raise: {info['n_frames']} frames at {r.frame_rate:.0f} fps, start/via/end poses "
            f"from a motion sampled inside the style's score region, zero velocity at all three, joint limits on "
            f"every frame.\n  {r.method} in {r.solve_time_s * 1e3:.2f} ms, max constraint residual "
            f"{r.max_residual:.1e}; hand path straightness {100 * info['straightness']:.1f}%, hand-speed peak at "
            f"{info['peak_time']:.2f} of the movement\n  BVH: {info['bvh']} "
            f"(Rerun: {Path(info['bvh']).with_suffix('.rrd')})")


def demo_nao_task(ms: MotionSet, out: Path, n_harmonics: int = 12) -> str:
    """Thesis table 6.1 on the NAO: kernels learned from the raises retargeted to NAO joints (pooled over
    styles), 409 frames, start/target/end at 0/200/408 with zero velocity, NAO limits on every frame;
    exported as timestamped joint angles (JSON and CSV)."""
    from fpca.robot.nao_task import export_nao_plan, nao_motion_set, plan_thesis_task

    nao_set, selection = nao_motion_set(ms)
    n = int(np.median([t.n_frames for t in nao_set]))
    kernels = MotionKernels(n_harmonics=n_harmonics, n_basis=30, n_frames=n).fit(length_normalise(nao_set, n))
    lines = [f"NAO right arm, thesis table 6.1: kernels from {selection.n_kept} of {len(ms)} raises retargeted to "
             f"NAO joints (the rest jump > 30 deg between frames near NAO's shoulder-roll limit)"]
    tasks = {}
    for objective in ("velocity", "map"):
        task = tasks[objective] = plan_thesis_task(kernels.pooled_, objective=objective)
        heights = task.hand[list(task.frames), 2]
        lines.append(f"  {objective:8s}: {task.plan.method}, max residual {task.max_residual:.1e}, "
                     f"{len(task.limit_violations)} limit violations, hand path straightness "
                     f"{100 * task.straightness:.1f}% (NAO FK), {task.duration_s:.2f} s at {task.frame_rate:.1f} Hz, "
                     f"hand height start/target/end {', '.join(f'{h:.0f}' for h in heights)} mm")
        if objective == "velocity":
            json_path, csv_path = export_nao_plan(task, out)
            lines.append(f"  exported {json_path} and {csv_path}")
    record_nao_task(tasks, out / "nao_task.rrd", kernels=kernels.pooled_, demonstrations=[t.data for t in nao_set])
    lines.append(f"  Rerun: {out / 'nao_task.rrd'} (NAO's arm moving with both plans)")
    return "\n".join(lines)
