"""The held-out evaluation with sampled plans: every test trial's samples scored against the real motion
(energy score, closest sample, jerk, lateral hand speed), beside ProMP's conditional samples and the point plans;
nothing of it without ``samples``."""

from __future__ import annotations

from pathlib import Path

import numpy as np
import pytest

from fpca.datasets.bandai import load_bandai
from fpca.motion import MotionSet
from fpca.planning.evaluation import EvaluationConfig, energy_score, evaluate, holdout_split, lateral_axis

KEYS = {"es_map_samples", "es_map_point", "es_promp_samples", "es_promp_point", "closest_sse_map",
        "closest_sse_promp", "jerk_map", "jerk_promp", "jerk_real", "lateral_speed_map", "lateral_speed_promp",
        "lateral_speed_real", "lateral_speed_map_plan", "max_sample_residual", "max_sample_violation"}


@pytest.fixture(scope="module")
def split(data_root: Path) -> tuple[MotionSet, MotionSet]:
    train, test = holdout_split(load_bandai(data_root, "wave-right-hand", styles=("feminine",)), 0.2, seed=0)
    return train, test.subset([0, 1])


def test_sampled_plans_are_scored_as_forecasts(split):
    train, test = split
    config = EvaluationConfig(samples=8, sample_seed=5, warp=False)
    report = evaluate(train, test, config)
    for t in report.trials:
        assert set(t.sampling) == KEYS
        assert t.sampling["max_sample_residual"] <= 1e-9 and t.sampling["max_sample_violation"] == 0.0
        # a positive closest SSE (the samples are not the real motion), finite energy scores
        assert t.sampling["closest_sse_map"] > 0 and np.isfinite(t.sampling["es_map_samples"])
        # a point mass's energy score is its RMS-over-frames distance: its SSE over the frames, square-rooted
        assert t.sampling["es_map_point"] == pytest.approx(np.sqrt(t.sse["map"] / t.n_frames))
    summary = report.sampling_summary()
    assert summary["n_samples"] == 8 and summary["n_trials"] == 2
    assert summary["es_gain_vs_promp"] == pytest.approx(1 - summary["mean_es_map_samples"]
                                                        / summary["mean_es_promp_samples"])
    assert "sampling" in report.to_dict() and "feminine" in report.sampling_table()
    again = evaluate(train, test, config)  # the same seed: the same samples, the same scores
    assert [t.sampling for t in again.trials] == [t.sampling for t in report.trials]


def test_without_samples_nothing_is_sampled(split):
    train, test = split
    report = evaluate(train, test.subset([0]), EvaluationConfig(warp=False))
    assert report.trials[0].sampling == {} and "sampling" not in report.to_dict()
    assert "sampling" not in report.trials[0].to_dict() and report.sampling_table() == ""


def test_the_lateral_axis_is_horizontal_and_across_the_body(split):
    _, test = split
    axis = lateral_axis(test[0])
    assert axis is not None and np.linalg.norm(axis) == pytest.approx(1.0) and axis[1] == 0.0  # Y is up
    assert energy_score(test[0].data[None], test[0].data) == 0.0
