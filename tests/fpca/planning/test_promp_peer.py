"""The ProMP peer (movement_primitives, a declared test dependency): conditioned plans pass through the
poses, the unconditioned plan is the demonstrations' mean, and the caller's arrays are left alone."""

from __future__ import annotations

import numpy as np

from fpca.planning.promp_peer import ProMPPeer, promp_available


def _demos(n: int = 12, seed: int = 0) -> list[np.ndarray]:
    """Smooth two-DOF motions of different lengths: a * sin(pi t) + b, c * t (rad)."""
    rng = np.random.default_rng(seed)
    out = []
    for _ in range(n):
        t = np.linspace(0, 1, int(rng.integers(40, 90)))
        a, b, c = rng.normal([1.0, 0.2, -0.5], [0.2, 0.05, 0.1])
        out.append(np.column_stack([a * np.sin(np.pi * t) + b, c * t]))
    return out


def test_the_peer_is_installed() -> None:
    assert promp_available()  # the peers extra is a declared test dependency: no silent skip


def test_the_unconditioned_plan_is_the_mean_demonstration() -> None:
    demos = _demos()
    plan = ProMPPeer(demos, n_weights_per_dim=12, n_steps=60).plan([], np.zeros((0, 2)), 60)
    t = np.linspace(0, 1, 60)
    mean = np.mean([np.column_stack([np.interp(t, np.linspace(0, 1, len(d)), d[:, j]) for j in range(2)])
                    for d in demos], axis=0)
    assert plan.shape == (60, 2)
    np.testing.assert_allclose(plan, mean, atol=0.02)  # 12 RBFs per DOF fit these curves to ~1e-2 rad


def test_conditioned_plan_passes_through_the_poses() -> None:
    demos = _demos()
    copies = [d.copy() for d in demos]
    peer = ProMPPeer(demos, n_weights_per_dim=12, n_steps=60)
    times, poses = [0.0, 0.5, 1.0], np.array([[0.3, 0.0], [1.4, -0.2], [0.1, -0.6]])
    plan = peer.plan(times, poses, 101)
    np.testing.assert_allclose(plan[[0, 50, 100]], poses, atol=1e-6)
    assert plan.shape == (101, 2)
    for d, c in zip(demos, copies, strict=True):
        np.testing.assert_array_equal(d, c)
