"""Planning with a warp: amplitude kernels in registered time, constraints and limits in real time.

A class with a phase part has amplitude kernels learned on its landmark-registered trials and a
:class:`~fpca.registration.phase.PhaseModel` of its landmark times. A request's via frame (its one position
constraint strictly between the first and last frame) says when the class's ``peak`` landmark happens; the
other landmarks take their most likely times given it, and the monotone warp ``s = h(t)`` through them maps
every real frame to registered time. The trajectory is ``x(t) = m + sum_k p_k y_k(h(t))``; its constraints
and limits are rows of the same QP as :class:`~fpca.planning.planner.Planner`'s (through the chain rule), so
they are met exactly in real time, on every frame. The amplitude objective is the Gaussian score prior's
(``map``) on the registered scores.
"""

from __future__ import annotations

from collections.abc import Mapping

from fpca.arrays import FloatArray
from fpca.cache import LRU
from fpca.errors import InputError
from fpca.motion_kernels import ClassKernels
from fpca.planning.constraints import PlanRequest, PlanResult
from fpca.planning.planner import Planner
from fpca.registration.phase import PhaseModel
from fpca.registration.warp import Warp


def request_via_time(request: PlanRequest) -> float | None:
    """Normalised time of the request's via point: its only position-constrained instant strictly inside
    the movement; None when there is none or more than one."""
    inside = {round(c.tau(request.n_frames), 12) for c in request.constraints if c.kind == "position"}
    inside = {t for t in inside if 0.0 < t < 1.0}
    return inside.pop() if len(inside) == 1 else None


class WarpPlanner:
    """Plans a class's motions through its most likely warp (objective ``warp``).

    Parameters
    ----------
    kernels : the class's amplitude kernels, learned in registered time
    phase : the class's phase model (landmark times and which landmark the via pins)
    shrinkage, local_variance : of the amplitude score prior (:func:`fpca.planning.prior.score_prior`)
    """

    def __init__(self, kernels: ClassKernels, phase: PhaseModel, *, shrinkage: float = 0.1,
                 local_variance: float = 0.1) -> None:
        self.phase = phase
        self.amplitude = Planner(kernels, shrinkage=shrinkage, local_variance=local_variance)
        self.kernels = kernels
        self._warps: LRU[Warp] = LRU()  # the most likely warp per via time, built once

    def warp_for(self, request: PlanRequest, landmarks: Mapping[str, float] | None = None) -> Warp:
        """The warp of a request: landmark frames given in ``landmarks`` (name -> frame, fractional allowed)
        where they are; otherwise the class's most likely warp with its via landmark on the request's via
        frame."""
        if landmarks:
            unknown = sorted(set(landmarks) - set(self.phase.names))
            if unknown:
                raise InputError(f"unknown landmark(s) {unknown}; this class's are {', '.join(self.phase.names)}",
                                 field="landmarks")
            n = request.n_frames
            for name, frame in landmarks.items():
                if not 0 < float(frame) < n - 1:
                    raise InputError(f"landmark {name!r} at frame {frame} must lie strictly inside 0..{n - 1}",
                                     field="landmarks")
            given = {self.phase.names.index(k): float(f) / (n - 1) for k, f in landmarks.items()}
            return self.phase.trial_warp(self.phase.conditional_times(given))
        via = request_via_time(request)
        return self._warps.get_or(via, lambda: self.phase.most_likely_warp(via))

    def plan(self, request: PlanRequest, landmarks: Mapping[str, float] | None = None) -> PlanResult:
        """Solve one request (objective ``warp``) in real time through its warp (see :meth:`warp_for`)."""
        if request.objective != "warp":
            raise InputError(f"a warp planner plans objective 'warp', not {request.objective!r}", field="objective")
        return self.amplitude.plan(request, self.warp_for(request, landmarks))

    def mean_trajectory(self, n_frames: int, via_frame: int | None = None) -> FloatArray:
        """The class's mean amplitude through its most likely warp, shape (n_frames, n_dof)."""
        via = None if via_frame is None else via_frame / (n_frames - 1)
        return self.amplitude.mean_trajectory(n_frames, self.phase.most_likely_warp(via))
