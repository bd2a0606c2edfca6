"""What a plan request costs, from what it declares, before any work: an estimate of the planner's multiply-adds
and of the bytes it allocates, for a class whose kernels have ``n_var`` weights (postures x harmonics).

The terms are the planner's dominant operations (:mod:`fpca.planning.planner`), each an upper estimate:

- the grid of the request's length: the joint maps of 3 derivatives at every frame, (n_frames, n_dof, n_var)
  each, and the velocity Hessian from them: ``n_frames * n_dof * n_var * (n_var + 3)``;
- the equality rows (one per constrained joint value, m of them): their gain through an (m, n_var)
  pseudo-inverse, ``m * n_var^2``, times 10 for building each row;
- the inequality rows (joint and velocity limits on every frame, rows for score bounds), cached for the active
  set with their solves against the Hessian: ``2 * rows * n_var^2``, plus one product per limit round, and
  their products with the equality rows, ``m * rows * n_var`` (and ``m * rows`` bytes: the term that makes many
  constraints *and* limits on every frame a memory attack).

Measured on the thesis task (Bandai ``normal``, 4 joints, 116 weights, one thread): 75 frames cost 5.3e6 and
plan in ~20 ms cold; 10,000 frames 5.5e8 (0.7 s cold, 160 MB); with joint limits on every frame 1.6e9 (1.3 s,
170 MB); with joint and velocity limits on every frame 2.7e9 (2.4 s, 330 MB). About a nanosecond per unit.
"""

from __future__ import annotations

from dataclasses import dataclass

from fpca.planning.constraints import PlanRequest

MAX_LIMIT_ROUNDS = 8  # the planner's rounds of limit rows (planner.MAX_LIMIT_ROUNDS)
_ROW_FACTOR = 10  # an equality row: its label, structure row and share of the pseudo-inverse (1,000 constraints on
# 4 joints: 0.6 s beyond the grid)
_WARP_FACTOR = 1.1  # objective warp: the same grid through a warp (measured 0.79 s vs 0.74 s at 10,000 frames)


@dataclass(frozen=True)
class PlanCost:
    """``multiply_adds``: estimated work of a cold plan (no cached grid); ``nbytes``: estimated peak bytes it
    allocates (grid, constraint and limit matrices)."""

    multiply_adds: int
    nbytes: int

    def __str__(self) -> str:
        return f"{self.multiply_adds:.3g} multiply-adds, {self.nbytes / 2**20:.0f} MiB"


def limit_rows(request: PlanRequest, n_dof: int, n_var: int) -> int:
    """Inequality rows the planner may build: a row per joint and frame for each kind of limit, n_var for score
    bounds."""
    kinds = (request.joint_limits is not None) + (request.velocity_limits is not None)
    return kinds * n_dof * request.n_frames + (n_var if request.score_bounds else 0)


def plan_cost(request: PlanRequest, n_dof: int, n_var: int) -> PlanCost:
    """The cost of ``request`` for a class of ``n_dof`` joints and ``n_var`` weights (see the module)."""
    n = request.n_frames
    m = len(request.constraints) * n_dof
    rows = limit_rows(request, n_dof, n_var)
    grid = n * n_dof * n_var * (n_var + 3)
    work = grid + _ROW_FACTOR * m * n_var**2 + rows * n_var * (2 * n_var + MAX_LIMIT_ROUNDS + m)
    if request.objective == "warp":
        work = int(work * _WARP_FACTOR)
    # grid: 3 maps + 3 offsets + the differenced map; equality rows, their gain; inequality rows 4 times (G, H^-1 G',
    # its transpose, the bounds' temporaries); with both, their products A H^-1 G' (m, rows) and A H^-1 A' (m, m):
    # 1,000 constraints with limits on every frame of 10,000 would be 2.6 GB (the process was killed); 8 bytes each
    nbytes = 8 * (n * n_dof * (4 * n_var + 3) + 2 * m * n_var + m * m + 4 * rows * n_var + m * rows + 4 * n_var**2)
    return PlanCost(multiply_adds=int(work), nbytes=int(nbytes))
