"""The peer method: movement_primitives' ProMP (DFKI), imitated from the same trials and conditioned on
the same via poses. Optional: present when the package (the ``peers`` extra) is installed.

ProMP conditions positions only (``condition_position``), so it cannot meet velocity constraints.
"""

from __future__ import annotations

import warnings
from collections.abc import Sequence
from typing import Any

import numpy as np
from numpy.typing import NDArray

from fpca.errors import FpcaError
from fpca.preprocess.normalise import resample

FloatArray = NDArray[np.float64]


def promp_available() -> bool:
    try:
        import movement_primitives.promp  # noqa: F401
    except ImportError:
        return False
    return True


class ProMPPeer:
    """ProMP with ``n_weights_per_dim`` RBF weights per DOF, imitated from trials resampled to ``n_steps``.

    Parameters
    ----------
    trials : sequence of arrays (n_frames_i, n_dof), the training demonstrations
    """

    def __init__(self, trials: Sequence[FloatArray], n_weights_per_dim: int = 12, n_steps: int = 75) -> None:
        try:
            from movement_primitives.promp import ProMP
        except ImportError as exc:  # pragma: no cover - optional dependency
            raise FpcaError("movement_primitives is not installed (pip install 'fpca-kernels[peers]')") from exc
        Y = np.stack([resample(np.asarray(t, dtype=np.float64), n_steps) for t in trials])
        # ProMP normalises the caller's time array in place: hand it a private copy.
        T = np.tile(np.linspace(0.0, 1.0, n_steps), (len(trials), 1))
        self.promp = ProMP(n_dims=Y.shape[2], n_weights_per_dim=n_weights_per_dim)
        self.promp.imitate(T.copy(), Y)

    def conditioned(self, times: Sequence[float], poses: FloatArray) -> Any:
        """The ProMP conditioned on ``poses[i]`` (n_dof,) at normalised ``times[i]`` (exactly: no pose noise)."""
        conditioned = self.promp
        for t, pose in zip(times, np.asarray(poses, dtype=np.float64), strict=True):
            conditioned = conditioned.condition_position(np.array(pose), t=float(t))
        return conditioned

    def plan(self, times: Sequence[float], poses: FloatArray, n_frames: int) -> FloatArray:
        """Mean trajectory after conditioning on ``poses[i]`` at normalised ``times[i]``, (n_frames, n_dof)."""
        return np.asarray(self.conditioned(times, poses).mean_trajectory(np.linspace(0.0, 1.0, n_frames)))

    def sample(self, times: Sequence[float], poses: FloatArray, n_frames: int, n: int, seed: int) -> FloatArray:
        """``n`` trajectories drawn from the conditioned ProMP's weight distribution, (n, n_frames, n_dof)
        (movement_primitives' ``sample_trajectories`` with ``RandomState(seed)``)."""
        conditioned = self.conditioned(times, poses)
        with warnings.catch_warnings():  # the conditioned covariance is PSD only up to rounding
            warnings.simplefilter("ignore", RuntimeWarning)
            return np.asarray(conditioned.sample_trajectories(np.linspace(0.0, 1.0, n_frames), n,
                                                              np.random.RandomState(seed)))
