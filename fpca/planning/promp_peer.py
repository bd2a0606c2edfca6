"""The peer method: movement_primitives' ProMP (DFKI), imitated from the same trials and conditioned on
the same via poses. Optional: present when the package (the ``peers`` extra) is installed.

ProMP conditions positions only (``condition_position``), so it cannot meet velocity constraints.
"""

from __future__ import annotations

from collections.abc import Sequence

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

    def plan(self, times: Sequence[float], poses: FloatArray, n_frames: int) -> FloatArray:
        """Mean trajectory after conditioning on ``poses[i]`` at normalised ``times[i]``, (n_frames, n_dof)."""
        conditioned = self.promp
        for t, pose in zip(times, np.asarray(poses, dtype=np.float64), strict=True):
            conditioned = conditioned.condition_position(np.array(pose), t=float(t))
        return np.asarray(conditioned.mean_trajectory(np.linspace(0.0, 1.0, n_frames)))
