"""Trajectory generation: the humanlike planner, its requests and results, baselines and metrics.

>>> from fpca.planning import Planner, PlanRequest, position, velocity

``Planner(class_kernels).plan(PlanRequest(n_frames, constraints, ...))`` returns a :class:`PlanResult`;
requests it cannot meet raise :class:`PlanError` naming the constraint or limit.
"""

from fpca.planning.baselines import baseline, cubic_trajectory, linear_trajectory, quintic_trajectory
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

__all__ = [
    "KINDS",
    "OBJECTIVES",
    "Constraint",
    "ConstraintResidual",
    "PlanError",
    "PlanRequest",
    "PlanResult",
    "Planner",
    "acceleration",
    "baseline",
    "cubic_trajectory",
    "linear_trajectory",
    "position",
    "quintic_trajectory",
    "score_prior",
    "velocity",
]
