"""One class's planners behind one ``plan``: the dispatcher from a request's objective to the planner it needs.

Objectives ``velocity``, ``map`` and ``mix`` plan with the class's kernels in linear time
(:class:`~fpca.planning.planner.Planner`); ``warp`` with its amplitude-phase kernels through the most likely
warp (:class:`~fpca.planning.warp_planner.WarpPlanner`), when the kernel set has them.
"""

from __future__ import annotations

from collections.abc import Mapping

from fpca.errors import InputError
from fpca.kernel_set import KernelSet
from fpca.motion_kernels import ClassKernels
from fpca.planning.constraints import PlanRequest, PlanResult
from fpca.planning.planner import Planner
from fpca.planning.warp_planner import WarpPlanner
from fpca.registration.phase import PhaseKernels


class ClassPlanner:
    """One class's planners behind one ``plan``: objective ``warp`` through the class's amplitude-phase
    kernels, every other objective through its kernels in linear time (:class:`Planner`).

    Parameters
    ----------
    kernels : the class's kernels (linear time)
    phase : its amplitude-phase kernels, or None (kernel sets of format 1 and 2)
    """

    def __init__(self, kernels: ClassKernels, phase: PhaseKernels | None = None) -> None:
        self.planner = Planner(kernels)
        self.warp = None if phase is None else WarpPlanner(phase.amplitude, phase.phase)
        self.kernels = kernels

    @classmethod
    def of(cls, kernel_set: KernelSet, label: str) -> ClassPlanner:
        return cls(kernel_set[label], kernel_set.phases.get(label))

    def plan(self, request: PlanRequest, landmarks: Mapping[str, float] | None = None) -> PlanResult:
        """Plan with the request's objective; ``landmarks`` (objective ``warp`` only): frames of landmarks
        the caller knows (see :meth:`WarpPlanner.warp_for`)."""
        if request.objective != "warp":
            if landmarks:
                raise InputError("landmarks are for objective 'warp'", field="landmarks")
            return self.planner.plan(request)
        if self.warp is None:
            raise InputError(f"class {self.kernels.label!r} has no amplitude-phase kernels (kernel sets of format "
                             "3 built from recordings with landmarks have them); plan it with 'map'",
                             field="objective")
        return self.warp.plan(request, landmarks)
