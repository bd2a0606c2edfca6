"""Retargeting a human right arm (BVH) onto NAO's right arm by matching segment directions.

Why geometry, not angles
------------------------
The human arm DOF of :mod:`fpca.io.arm` are Euler angles of the upper arm relative to the clavicle joint,
whose rest orientation depends on how the skeleton was built. NAO's joints are defined in its torso frame.
So both arms are compared through what they share: the directions of the upper arm (shoulder -> elbow) and
of the forearm (elbow -> wrist) in a body frame with X forward, Y left, Z up.

Body frame
----------
``left`` is the line from the right clavicle joint (``ArmJoints.shoulder``, e.g. Bandai ``Shoulder_R``) to the
left one. Both hang rigidly off the chest, so the line follows the torso but not shoulder shrugs. ``up`` is

- ``upright=True`` (default): the world's vertical (:func:`fpca.io.arm.vertical_axis`, signed so the shoulders
  are above the root), with ``left`` projected onto the horizontal plane. NAO stands upright, so the robot's
  hand then follows the person's hand as an observer sees it, even when the person leans;
- ``upright=False``: hips -> midpoint of the clavicle joints (the torso's own up), with ``left`` made
  orthogonal to it. Use it to copy the arm relative to a leaning or bending torso.

``forward = left x up`` completes a right-handed frame (X = Y x Z). (``up x left`` would point backward.)
In Bandai (Y up, actor facing +Z world) this gives forward = +Z world, the direction the toes point.

Angles from directions
----------------------
With ``u`` the upper-arm direction and ``f`` the forearm direction in the body frame, NAO's chain
(:mod:`fpca.robot.nao`) gives ``u = Ry(p) Rz(r) e_x = (cos p cos r, sin r, -sin p cos r)``, so

    shoulder roll  r = arcsin(u_y),  shoulder pitch p = atan2(-u_z, u_x)

(the other solution, |r| > pi/2, lies outside the roll limits). In the shoulder frame the forearm is
``Rz(-r) Ry(-p) f = Rx(y) Rz(e) e_x = (cos e, sin e cos y, sin e sin y)``, so

    elbow roll  e = angle(u, f)  (the human elbow flexion),  elbow yaw  y = atan2(f_z', f_y')

i.e. the elbow yaw is the twist about the upper arm that brings the forearm into NAO's bend plane (the other
solution, e < 0, lies outside the elbow roll limits). ``u`` is matched by NAO's upper-arm *axis*; the elbow
joint sits 15 mm beside it (ElbowOffsetY), a parallel offset that does not change either direction.
Singularities: the arm pointing straight to the right (r = -pi/2, beyond the -1.3265 limit) leaves the pitch
undefined; a straight elbow (e = 0, below the 0.0349 limit) leaves the elbow yaw undefined, and there the yaw
is interpolated in time from the frames around it.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np
from numpy.typing import ArrayLike, NDArray

from fpca.arrays import FloatArray
from fpca.errors import InputError
from fpca.io.arm import ArmJoints, resolve_arm, vertical_axis
from fpca.io.bvh import BvhMotion, forward_kinematics
from fpca.robot.nao import NAO_RIGHT, LimitViolation, NaoArm, check_limits

_SIDE_SWAPS = (("_R", "_L"), ("Right", "Left"), ("right", "left"), ("_r", "_l"), ("R", "L"))


@dataclass(frozen=True, eq=False)
class Retargeting:
    """NAO joint angles retargeted from a human arm.

    Attributes
    ----------
    q : array, shape (n_frames, 4), rad
        Unwrapped, clipped into the joint limits: what the robot can execute.
    q_unclipped : array, shape (n_frames, 4), rad
        The exact geometric solution before clipping.
    violations : list of LimitViolation
        Every value of ``q_unclipped`` outside the limits (what clipping changed).
    frame_rate : float, Hz
    source : str
    """

    q: FloatArray
    q_unclipped: FloatArray
    violations: list[LimitViolation]
    frame_rate: float
    source: str = ""

    @property
    def clipped_frames(self) -> NDArray[np.int64]:
        """Indices of the frames where at least one joint was clipped, shape (n_clipped,)."""
        return np.unique(np.array([v.frame for v in self.violations], dtype=np.int64))


# --------------------------------------------------------------------------------------------- body frame


def other_shoulder(motion: BvhMotion, arm: ArmJoints) -> str:
    """Name of the clavicle joint on the other side of ``arm``: its name with the side swapped (``_R``/``_L``,
    ``Right``/``Left``, ...) that exists in the skeleton."""
    names = set(motion.skeleton.names)
    for a, b in _SIDE_SWAPS:
        for old, new in ((a, b), (b, a)):
            candidate = arm.shoulder.replace(old, new)
            if candidate != arm.shoulder and candidate in names:
                return candidate
    raise InputError(f"cannot find the joint mirroring {arm.shoulder!r} (needed for the shoulder line)",
                     source=motion.source, field="arm")


def _unit(v: FloatArray, what: str, source: str) -> FloatArray:
    norm = np.linalg.norm(v, axis=-1, keepdims=True)
    if np.any(norm < 1e-9):
        frame = int(np.argmin(norm[:, 0]))
        raise InputError(f"{what} has zero length at frame {frame}", source=source)
    return np.asarray(v / norm, dtype=np.float64)


def _hips_joint(motion: BvhMotion) -> str:
    names = motion.skeleton.names
    for n in names:
        if any(k in n.lower() for k in ("hips", "pelvis")):
            return n
    return names[0]


def body_frame(motion: BvhMotion, arm: ArmJoints | str | None = None, *, upright: bool = True) -> FloatArray:
    """The body frame per frame: columns forward, left, up as world vectors.

    Returns
    -------
    array, shape (n_frames, 3, 3)
        ``B[i] @ v_body = v_world``; ``B[i].T @ v_world`` expresses a world vector in the body frame.
    """
    chain = resolve_arm(motion, arm)
    right_name, left_name, hips_name = chain.shoulder, other_shoulder(motion, chain), _hips_joint(motion)
    pos = forward_kinematics(motion, [right_name, left_name, hips_name])
    left = pos[left_name] - pos[right_name]
    middle = 0.5 * (pos[left_name] + pos[right_name])
    if upright:
        up = np.zeros_like(left)
        axis = vertical_axis(motion)
        root = forward_kinematics(motion, [motion.skeleton.names[0]])[motion.skeleton.names[0]]
        up[:, axis] = 1.0 if np.mean(middle[:, axis] - root[:, axis]) >= 0 else -1.0
    else:
        up = _unit(middle - pos[hips_name], "hips -> shoulders", motion.source)
    if chain.side == "left":  # the arm's own clavicle is then the left one
        left = -left
    left = _unit(left - np.einsum("ij,ij->i", left, up)[:, None] * up, "shoulder line", motion.source)
    forward = np.cross(left, up)
    return np.stack([forward, left, up], axis=-1)


def human_arm_directions(motion: BvhMotion, arm: ArmJoints | str | None = None, *,
                         upright: bool = True) -> tuple[FloatArray, FloatArray]:
    """Unit directions of the human upper arm and forearm in the body frame.

    Parameters
    ----------
    motion : BvhMotion
    arm : ArmJoints, preset name or None (the first preset whose joints exist)
    upright : bool
        Body frame's up: the world vertical (True) or the hips -> shoulders line (False); see the module doc.

    Returns
    -------
    upper_dir, forearm_dir : arrays, shape (n_frames, 3), unit, body frame (X forward, Y left, Z up)
        Shoulder (``arm.upper_arm``) -> elbow (``arm.forearm``) and elbow -> wrist (``arm.hand``).
    """
    chain = resolve_arm(motion, arm)
    pos = forward_kinematics(motion, [chain.upper_arm, chain.forearm, chain.hand])
    frame = body_frame(motion, chain, upright=upright)
    upper = _unit(pos[chain.forearm] - pos[chain.upper_arm], "upper arm", motion.source)
    forearm = _unit(pos[chain.hand] - pos[chain.forearm], "forearm", motion.source)
    return (np.einsum("nji,nj->ni", frame, upper), np.einsum("nji,nj->ni", frame, forearm))


# --------------------------------------------------------------------------------------------- angles


def _as_directions(v: ArrayLike, name: str) -> FloatArray:
    arr = np.asarray(v, dtype=np.float64)
    if arr.ndim != 2 or arr.shape[1] != 3 or not np.all(np.isfinite(arr)):
        raise InputError(f"{name} must be a finite array of shape (n, 3), got shape {np.shape(v)}", field=name)
    norm = np.linalg.norm(arr, axis=1, keepdims=True)
    if np.any(norm < 1e-12):
        raise InputError(f"{name} has a zero vector at frame {int(np.argmin(norm[:, 0]))}", field=name)
    return np.asarray(arr / norm, dtype=np.float64)


def _fill_undefined(angle: FloatArray, defined: NDArray[np.bool_]) -> FloatArray:
    """Angles where ``defined`` is False, interpolated in time (unwrapped, then wrapped into (-pi, pi]) from the
    defined ones (0 if none)."""
    if defined.all():
        return angle
    if not defined.any():
        return np.zeros_like(angle)
    frames = np.arange(angle.size)
    known = np.unwrap(angle[defined])
    filled = np.angle(np.exp(1j * np.interp(frames, frames[defined], known)))
    return np.where(defined, angle, filled)


def nao_angles_from_directions(upper_dir: ArrayLike, forearm_dir: ArrayLike, *,
                               min_bend: float = 1e-9) -> FloatArray:
    """NAO right-arm joint angles whose segment axes point along the given directions.

    The exact inverse of :func:`fpca.robot.nao.segment_axes` (formulas in the module docstring); no clipping
    and no unwrapping (see :func:`retarget_motion`).

    Parameters
    ----------
    upper_dir, forearm_dir : arrays, shape (n, 3), body frame (X forward, Y left, Z up); normalised here
    min_bend : float, rad
        Below this elbow bend the bend plane, hence the elbow yaw, is taken from the neighbouring frames.

    Returns
    -------
    q : array, shape (n, 4), rad
        Pitch in (-pi, pi], roll in [-pi/2, pi/2], elbow yaw in (-pi, pi], elbow roll in [0, pi].
    """
    u = _as_directions(upper_dir, "upper_dir")
    f = _as_directions(forearm_dir, "forearm_dir")
    if u.shape != f.shape:
        raise InputError(f"upper_dir {u.shape} and forearm_dir {f.shape} differ in shape", field="forearm_dir")
    roll = np.arcsin(np.clip(u[:, 1], -1.0, 1.0))
    pitch = np.arctan2(-u[:, 2], u[:, 0])
    cp, sp, cr, sr = np.cos(pitch), np.sin(pitch), np.cos(roll), np.sin(roll)
    # f in the shoulder frame: Rz(-roll) Ry(-pitch) f
    fx = cp * f[:, 0] - sp * f[:, 2]
    fz = sp * f[:, 0] + cp * f[:, 2]
    local = np.column_stack([cr * fx + sr * f[:, 1], -sr * fx + cr * f[:, 1], fz])
    bend = np.arctan2(np.hypot(local[:, 1], local[:, 2]), local[:, 0])
    yaw = _fill_undefined(np.arctan2(local[:, 2], local[:, 1]), bend >= min_bend)
    return np.column_stack([pitch, roll, yaw, bend])


def _nearest_turn(angle: FloatArray, low: float, high: float) -> FloatArray:
    """Each angle shifted by whole turns to the value nearest the joint range ``[low, high]`` (rad).

    NAO's pitch and yaw ranges are shorter than a turn, so a time-unwrapped angle that left (-pi, pi] could
    only lie farther outside the range; the nearest turn keeps the series continuous wherever it is reachable
    and makes clipping pick the nearer bound where it is not.
    """
    centre = 0.5 * (low + high)
    return np.asarray(centre + np.angle(np.exp(1j * (angle - centre))), dtype=np.float64)


def retarget(motion: BvhMotion, arm: ArmJoints | str | None = None, *, nao: NaoArm = NAO_RIGHT,
             upright: bool = True) -> Retargeting:
    """NAO right-arm angles for every frame of a human right-arm motion, with the clipping report.

    The elbow yaw is interpolated in time (unwrapped) where the human elbow is straighter than NAO's smallest
    bend (the bend plane is undefined there and NAO cannot copy it anyway); pitch and elbow yaw are taken in
    the turn nearest their joint range (:func:`_nearest_turn`); then every joint is clipped into ``nao``'s
    limits. Frames where clipping changed a joint are in ``violations`` / ``clipped_frames``.
    """
    chain = resolve_arm(motion, arm)
    if chain.side != "right":
        raise InputError(f"NAO's right arm needs a right human arm, got side {chain.side!r}", field="arm")
    upper, forearm = human_arm_directions(motion, chain, upright=upright)
    raw = nao_angles_from_directions(upper, forearm, min_bend=float(nao.lower[3]))
    for joint in (0, 2):
        raw[:, joint] = _nearest_turn(raw[:, joint], *nao.limits[joint])
    raw.setflags(write=False)
    q = np.clip(raw, nao.lower, nao.upper)
    q.setflags(write=False)
    return Retargeting(q=q, q_unclipped=raw, violations=check_limits(raw, nao), frame_rate=motion.frame_rate,
                       source=motion.source)


def retarget_motion(motion: BvhMotion, arm: ArmJoints | str | None = None, *, nao: NaoArm = NAO_RIGHT,
                    upright: bool = True) -> FloatArray:
    """NAO right-arm joint angles, shape (n_frames, 4), rad, continuous where reachable, clipped into the limits.

    :func:`retarget` gives the same angles with the unclipped solution and the frames clipping changed.
    """
    return retarget(motion, arm, nao=nao, upright=upright).q
