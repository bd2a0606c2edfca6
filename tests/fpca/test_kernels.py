"""Motion kernels on the real Bandai raises: recovery, scores, score regions, storage."""

from __future__ import annotations

from pathlib import Path

import numpy as np
import pytest

from fpca.datasets.bandai import BANDAI_STYLES, load_bandai
from fpca.errors import DataNotFoundError, InputError
from fpca.kernel_set import KernelSet
from fpca.motion import MotionSet
from fpca.motion_kernels import MotionKernels
from fpca.preprocess import length_normalise


@pytest.fixture(scope="module")
def raises(data_root: Path) -> MotionSet:
    return length_normalise(load_bandai(data_root, "raise-up-right-hand"), 75)


@pytest.fixture(scope="module")
def kernels(raises: MotionSet) -> MotionKernels:
    return MotionKernels(n_harmonics=10, n_basis=30).fit(raises)


def test_kernels_cover_all_seven_styles_and_span_joint_space(kernels: MotionKernels) -> None:
    assert set(kernels.classes_) == set(BANDAI_STYLES)
    assert kernels.pooled_.n_postures == 4
    post = kernels.pooled_.postures
    np.testing.assert_allclose(post @ post.T, np.eye(4), atol=1e-12)


@pytest.mark.parametrize("style", BANDAI_STYLES)
def test_recovered_trial_error_falls_with_more_harmonics(raises: MotionSet, kernels: MotionKernels,
                                                         style: str) -> None:
    """Thesis fig. 5.1: more kernels, smaller error, for every style's own kernels."""
    trials = raises.of_class(style)
    err = kernels.recovery_error(trials, range(0, 11), label=style)  # (11, n_trials), rad
    mean = err.mean(axis=1)
    assert np.all(np.diff(mean) < 0), np.degrees(mean)
    # Per trial: the L2 residual of a projection cannot grow; on the sampled grid it may wiggle by
    # quadrature error only (measured <= 3e-6 relative).
    assert np.all(np.diff(err, axis=0) <= 1e-5 * err[:-1])
    assert mean[-1] < 0.35 * mean[0]


def test_pooled_recovery_reaches_a_degree(raises: MotionSet, kernels: MotionKernels) -> None:
    err = np.degrees(kernels.recovery_error(raises, [0, 3, 10]).mean(axis=1))
    assert err[0] > 15 and err[1] < 6 and err[2] < 1.0  # measured 22.1, 4.2, 0.78 deg


def test_transform_of_training_trials_gives_their_scores(raises: MotionSet, kernels: MotionKernels) -> None:
    np.testing.assert_allclose(kernels.transform(raises), kernels.scores_, atol=1e-9)
    cls = kernels.classes_["elderly"]
    np.testing.assert_allclose(kernels.transform(raises.of_class("elderly"), "elderly"), cls.scores, atol=1e-9)


def test_harmonics_are_orthonormal_and_scores_centred(kernels: MotionKernels) -> None:
    gram = kernels.basis_.gram
    for ck in (kernels.pooled_, kernels.classes_["active"]):
        for pk in ck.posture_kernels:
            np.testing.assert_allclose(pk.harmonics @ gram @ pk.harmonics.T, np.eye(pk.n_harmonics), atol=1e-10)
        np.testing.assert_allclose(ck.centroid, 0.0, atol=1e-9)


def test_score_region_and_sampling_stay_inside_it(kernels: MotionKernels) -> None:
    ck = kernels.classes_["normal"]
    assert np.all(ck.score_min <= ck.scores) and np.all(ck.scores <= ck.score_max)
    for method in ("uniform", "gaussian"):
        s = kernels.sample_scores("normal", 200, rng=1, method=method)
        assert s.shape == (200, ck.n_postures, ck.n_harmonics)
        assert np.all(s >= ck.score_min) and np.all(s <= ck.score_max)
    motions = kernels.sample("normal", 5, rng=1)
    assert motions.shape == (5, kernels.n_frames_, 4) and np.all(np.isfinite(motions))
    np.testing.assert_array_equal(motions, kernels.sample("normal", 5, rng=1))
    with pytest.raises(InputError, match="unknown motion class"):
        kernels.sample("clumsy", 1)


def _clipped_normal_moments(mu: np.ndarray, sd: np.ndarray, lo: np.ndarray, hi: np.ndarray
                            ) -> tuple[np.ndarray, np.ndarray]:
    """Mean and variance of clip(N(mu, sd^2), lo, hi), by the normal distribution's formulas (scipy.stats)."""
    from scipy.stats import norm

    a, b = (lo - mu) / sd, (hi - mu) / sd
    mass = norm.cdf(b) - norm.cdf(a)
    # inside: the truncated normal's first two moments times its mass; the clipped tails sit on lo and hi
    m1_in = mu * mass - sd * (norm.pdf(b) - norm.pdf(a))
    m2_in = (mu**2 + sd**2) * mass - 2 * mu * sd * (norm.pdf(b) - norm.pdf(a)) - sd**2 * (b * norm.pdf(b)
                                                                                         - a * norm.pdf(a))
    m1 = m1_in + lo * norm.cdf(a) + hi * norm.sf(b)
    m2 = m2_in + lo**2 * norm.cdf(a) + hi**2 * norm.sf(b)
    return m1, m2 - m1**2


def test_sampled_scores_have_the_moments_of_their_distribution(kernels: MotionKernels) -> None:
    """Gaussian sampling draws score s_kl from N(centroid, eigenvalue_kl) clipped to the score box; uniform
    sampling is uniform in the box. With n = 4000 draws the sample mean is within 5 standard errors
    (sd / sqrt(n)) and the sample variance within 5 standard errors (var * sqrt(2 / n), ~11 %) of the exact
    moments, for every one of the 40 scores (a false alarm has probability < 1e-5)."""
    ck, n = kernels.classes_["normal"], 4000
    lo, hi = ck.score_min, ck.score_max
    sd = np.sqrt(ck.eigenvalues)
    g = kernels.sample_scores("normal", n, rng=3, method="gaussian")
    mean, var = _clipped_normal_moments(ck.centroid, sd, lo, hi)
    assert np.all(np.abs(g.mean(axis=0) - mean) <= 5 * sd / np.sqrt(n))
    assert np.all(np.abs(g.var(axis=0, ddof=1) / var - 1) <= 5 * np.sqrt(2 / n))
    # the box clips little: the variance is most of the eigenvalue (sd as variance would give 0.02-0.12)
    assert np.all(var / ck.eigenvalues > 0.6)
    u = kernels.sample_scores("normal", n, rng=4, method="uniform")
    u_sd = (hi - lo) / np.sqrt(12)
    assert np.all(np.abs(u.mean(axis=0) - (lo + hi) / 2) <= 5 * u_sd / np.sqrt(n))
    assert np.all(np.abs(u.var(axis=0, ddof=1) / u_sd**2 - 1) <= 5 * np.sqrt(0.8 / n))  # uniform: var(s^2) = 0.8 var^2
    with pytest.raises(InputError, match="unknown sampling method 'beta'"):
        kernels.sample_scores("normal", 1, method="beta")


def test_class_mean_trajectory_is_the_mean_of_its_recovered_trials(kernels: MotionKernels) -> None:
    ck = kernels.classes_["feminine"]
    recovered = ck.trajectories(ck.scores, kernels.grid_)
    np.testing.assert_allclose(recovered.mean(axis=0), ck.mean_trajectory(kernels.grid_), atol=1e-10)


def test_kernel_set_round_trips_with_a_stable_digest(raises: MotionSet, kernels: MotionKernels,
                                                     tmp_path: Path) -> None:
    ks = KernelSet.from_estimator(kernels, info={"motion": "raise-up-right-hand"})
    ks.save(tmp_path)
    back = KernelSet.load(tmp_path)
    assert back.digest == ks.digest == KernelSet.from_estimator(kernels, info={"motion": "raise-up-right-hand"}).digest
    assert back.labels == ks.labels
    a, b = ks["youthful"], back["youthful"]
    np.testing.assert_array_equal(a.scores, b.scores)
    t = np.linspace(0, 1, 50)
    np.testing.assert_array_equal(a.trajectories(a.scores[:3], t), b.trajectories(b.scores[:3], t))
    other = KernelSet.from_estimator(MotionKernels(n_harmonics=10).fit(raises.subset(range(0, len(raises), 2))))
    assert other.digest != ks.digest


def test_broken_kernel_files_give_our_error(tmp_path: Path) -> None:
    bad = tmp_path / "kernel_set.npz"
    bad.write_bytes(b"not a zip")
    with pytest.raises(InputError, match="not a kernel set file"):
        KernelSet.load(tmp_path)
    with pytest.raises(DataNotFoundError, match="no kernel set here"):
        KernelSet.load(tmp_path / "missing")


def test_a_truncated_kernel_set_is_our_error_naming_the_file(kernels: MotionKernels, tmp_path: Path) -> None:
    data = KernelSet.from_estimator(kernels).to_bytes()
    for cut in (len(data) // 2, len(data) - 30, 100):
        (tmp_path / "kernel_set.npz").write_bytes(data[:cut])
        with pytest.raises(InputError, match="kernel_set.npz.*truncated"):
            KernelSet.load(tmp_path)


def test_digest_ignores_provenance_and_trial_names_but_not_the_kernels(kernels: MotionKernels) -> None:
    ks = KernelSet.from_estimator(kernels, info={"built_at": "2026-12-15T10:00:00Z"})
    later = KernelSet.from_estimator(kernels, info={"built_at": "2027-01-01T00:00:00Z", "dataset": "x"})
    assert ks.digest == later.digest == ks.with_info(note="hello").digest
    back = KernelSet.from_bytes(ks.to_bytes())
    assert back.digest == ks.digest and back.info["built_at"] == "2026-12-15T10:00:00Z"
    assert back["normal"].trial_names == ks["normal"].trial_names
    thresholds = KernelSet(ks.classes, ks.posture_variance_ratio, ks.info, {"thresholds": {"normal": 3.0}})
    assert thresholds.digest != ks.digest
    assert KernelSet.from_bytes(thresholds.to_bytes()).classifier["thresholds"]["normal"] == 3.0


def test_kernel_sets_and_class_kernels_are_immutable(kernels: MotionKernels) -> None:
    ks = KernelSet.from_estimator(kernels, info={"motion": "raise"})
    ck = ks["normal"]
    for array in (ck.scores, ck.postures, ck.mean_posture, ck.centroid, ck.score_min, ck.posture_kernels[0].harmonics,
                  ck.posture_kernels[0].mean, ks.posture_variance_ratio, kernels.grid_):
        assert not array.flags.writeable
        with pytest.raises(ValueError, match="read-only"):
            array[...] = 0.0
    with pytest.raises(TypeError):
        ks.classes["normal"] = ck  # type: ignore[index]
    with pytest.raises(TypeError):
        ks.info["motion"] = "wave"  # type: ignore[index]
    with pytest.raises(TypeError):
        kernels.classes_["x"] = ck  # type: ignore[index]
    with pytest.raises(AttributeError):
        ck.label = "other"  # type: ignore[misc]


def test_fit_rejects_mixed_layouts_and_tiny_sets(raises: MotionSet, kernels: MotionKernels) -> None:
    with pytest.raises(InputError, match="at least 3 trials"):
        MotionKernels().fit(raises.subset([0, 1]))
    renamed = MotionSet(t.__class__(t.data, ("a", "b", "c", "d"), t.units, t.frame_rate) for t in raises.trials[:3])
    with pytest.raises(InputError, match="kernels were learned on"):
        kernels.transform(renamed)


def test_fit_resamples_trials_to_n_frames_and_allows_one_harmonic(raises: MotionSet) -> None:
    """Trials of 75 frames fitted at ``n_frames=40`` are the same as those trials resampled to 40 first."""
    subset = raises.subset(range(0, len(raises), 12))
    direct = MotionKernels(n_harmonics=1, n_basis=20, n_frames=40).fit(subset)
    resampled = MotionKernels(n_harmonics=1, n_basis=20, n_frames=40).fit(length_normalise(subset, 40))
    assert direct.n_frames_ == 40 and direct.pooled_.n_harmonics == 1
    np.testing.assert_allclose(direct.scores_, resampled.scores_, atol=1e-10)
    assert direct.scores_.shape == (len(subset), direct.pooled_.n_postures, 1)


def test_fit_keeps_the_requested_number_of_postures(raises: MotionSet) -> None:
    """``n_postures=2`` on the 4-DOF arm: 2 postures (not the 4 joint-space DOF), and curves built from them."""
    mk = MotionKernels(n_postures=2, n_harmonics=3, n_basis=20).fit(raises.subset(range(0, len(raises), 6)))
    ck = mk.pooled_
    assert ck.postures.shape == (2, 4) and ck.n_postures == 2
    assert ck.mean_trajectory(mk.grid_).shape == (mk.n_frames_, 4)


def test_posture_curves_default_to_the_curves_themselves(raises: MotionSet, kernels: MotionKernels) -> None:
    """Without ``deriv``, posture_curves are mu_k + sum_l s_kl xi_kl: the training trials' projections
    p_k . (x_i(t) - m) recovered to the pooled 10-harmonic error (measured 0.78 deg RMS; bound 1.5 deg),
    not their time derivatives (radians per unit normalised time, tens of degrees at least)."""
    ck = kernels.pooled_
    projected = (raises.as_array() - ck.mean_posture) @ ck.postures.T  # (n, T, K)
    curves = ck.posture_curves(ck.scores, kernels.grid_)
    assert curves.shape == projected.shape
    assert np.degrees(np.sqrt(np.mean((curves - projected) ** 2))) < 1.5


@pytest.mark.parametrize(("params", "message"), [
    ({"n_harmonics": 0}, r"n_harmonics must be an integer >= 1, got 0"),
    ({"order": 7}, r"order must be an integer in \[2, 6\], got 7"),
    ({"order": 1}, r"order must be an integer in \[2, 6\], got 1"),
])
def test_fit_rejects_hyper_parameters_outside_their_documented_ranges(raises: MotionSet, params: dict[str, int],
                                                                      message: str) -> None:
    # the class docstring: n_harmonics >= 1, order in [2, 6]; the parameter is named in the error's field
    with pytest.raises(InputError, match=message) as err:
        MotionKernels(**params).fit(raises.subset(range(0, len(raises), 12)))
    assert err.value.field == next(iter(params))


def test_default_basis_is_thirty_cubic_b_splines(raises: MotionSet) -> None:
    """The documented defaults: n_basis=30 (the thesis's choice, as AnalysisConfig and BuildConfig use) of
    order 4 (cubic). Cubic splines hold t^3 exactly (least-squares residual at rounding, bound 1e-9); splines of
    order 3 hold only piecewise quadratics (residual measured 2e-6 with 30 functions)."""
    mk = MotionKernels(n_harmonics=2).fit(raises.subset(range(0, len(raises), 12)))
    assert mk.basis_.n_basis == 30 and mk.basis_.order == 4
    t = np.linspace(0.0, 1.0, 201)
    design = mk.basis_.design(t)
    coefs = np.linalg.lstsq(design, t**3, rcond=None)[0]
    assert np.max(np.abs(design @ coefs - t**3)) < 1e-9
