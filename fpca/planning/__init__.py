"""Trajectory generation: the humanlike planner, its requests and results, baselines and metrics.

>>> from fpca.planning import Planner, PlanRequest, position, velocity

``Planner(class_kernels).plan(PlanRequest(n_frames, constraints, ...))`` returns a :class:`PlanResult`;
requests it cannot meet raise :class:`PlanError` naming the constraint or limit. ``WarpPlanner`` plans with
amplitude-phase kernels through a warp (objective ``warp``); ``ClassPlanner.of(kernel_set, label)`` picks the
planner an objective needs.
"""

from fpca.planning.baselines import baseline, cubic_trajectory, linear_trajectory, quintic_trajectory
from fpca.planning.class_planner import ClassPlanner
from fpca.planning.constraints import (
    KINDS,
    OBJECTIVES,
    Constraint,
    ConstraintResidual,
    PlanError,
    PlanRequest,
    PlanResult,
    acceleration,
    position,
    velocity,
)
from fpca.planning.planner import Planner
from fpca.planning.prior import score_prior
from fpca.planning.warp_planner import WarpPlanner

__all__ = [
    "KINDS",
    "OBJECTIVES",
    "Constraint",
    "ConstraintResidual",
    "PlanError",
    "PlanRequest",
    "PlanResult",
    "ClassPlanner",
    "Planner",
    "WarpPlanner",
    "acceleration",
    "baseline",
    "cubic_trajectory",
    "linear_trajectory",
    "position",
    "quintic_trajectory",
    "score_prior",
    "velocity",
]
