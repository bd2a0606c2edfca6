"""The held-out evaluation protocol on real raises (the `fpca evaluate` / `fpca plan` commands: in
tests/service/cli/test_evaluate_and_plan.py)."""

from __future__ import annotations

import gzip
from pathlib import Path

import bvhio  # a declared test dependency (the peers extra)
import numpy as np
import pytest

from fpca.datasets.bandai import load_bandai
from fpca.errors import InputError
from fpca.motion import MotionSet, Trial
from fpca.planning.evaluation import EvaluationConfig, evaluate, holdout_split, reach_task


@pytest.fixture(scope="module")
def split(data_root: Path) -> tuple[MotionSet, MotionSet]:
    ms = load_bandai(data_root, "raise-up-right-hand", styles=("elderly", "feminine"))
    return holdout_split(ms, 0.3, seed=0)


def test_holdout_split_is_per_class_and_disjoint(split: tuple[MotionSet, MotionSet]) -> None:
    train, test = split
    assert {t.name for t in train}.isdisjoint({t.name for t in test})
    assert test.labels.count("elderly") == round(0.3 * 36) and test.labels.count("feminine") == round(0.3 * 55)


def _bvhio_hand(path: str, tmp_path: Path) -> np.ndarray:
    """The right hand's world positions (n_frames, 3), cm, by bvhio (an independent BVH reader)."""
    plain = tmp_path / Path(path).name.removesuffix(".gz")
    plain.write_bytes(gzip.decompress(Path(path).read_bytes()))
    hierarchy = bvhio.readAsHierarchy(str(plain))
    hand = hierarchy.filter("Hand_R")[0]
    out = []
    for f in range(len(hand.Keyframes)):
        hierarchy.loadPose(f)
        out.append([hand.PositionWorld.x, hand.PositionWorld.y, hand.PositionWorld.z])
    return np.array(out)


def _forearm_length_cm(path: str) -> float:
    """|OFFSET| of Hand_R in the file: the forearm's length (cm, the Bandai files' unit)."""
    lines = gzip.decompress(Path(path).read_bytes()).decode().splitlines()
    at = next(i for i, line in enumerate(lines) if line.split()[-1:] == ["Hand_R"])
    offset = next(line for line in lines[at:] if line.strip().startswith("OFFSET"))
    return float(np.linalg.norm([float(v) for v in offset.split()[1:4]]))


def test_reach_task_takes_the_frame_of_maximal_hand_height(split: tuple[MotionSet, MotionSet], tmp_path: Path) -> None:
    """Bandai is Y-up: the via frame is where the hand (by bvhio) is highest in Y, on trials whose frame of
    maximal X (or Z) is another one."""
    checked = 0
    for trial in split[1].trials[:4]:
        hand = _bvhio_hand(trial.source, tmp_path)
        task = reach_task(trial)
        assert task.frames == (0, min(max(int(np.argmax(hand[:, 1])), 1), trial.n_frames - 2), trial.n_frames - 1)
        np.testing.assert_array_equal(task.poses, trial.data[list(task.frames)])
        assert [c.kind for c in task.constraints].count("velocity") == 3
        checked += int(np.argmax(hand[:, 0]) != task.frames[1] != np.argmax(hand[:, 2]))
    assert checked >= 3


def test_hand_error_is_in_cm(split: tuple[MotionSet, MotionSet], monkeypatch: pytest.MonkeyPatch) -> None:
    """A plan that is the recorded motion with the elbow bent 0.2 rad more moves the hand on a circle about
    the elbow: by the chord 2 L sin(0.1) on every frame, L the forearm's length in the file (22.3 cm), so the
    hand RMSE is that chord in cm (4.45), not in mm or m."""
    import fpca.planning.evaluation as evaluation
    from fpca.planning.baselines import baseline as original  # the function evaluation imports and calls

    train, test = split
    trial = test.subset([0])[0]
    bend = np.array([0.0, 0.0, 0.0, 0.2])

    def bent_linear(name, frames, poses, n, derivative=0, frame_rate=None):
        if name != "linear":
            return original(name, frames, poses, n, derivative=derivative, frame_rate=frame_rate)
        return trial.data + bend if derivative == 0 else np.zeros_like(trial.data)

    monkeypatch.setattr(evaluation, "baseline", bent_linear)
    report = evaluate(train.of_class(trial.label), test.subset([0]), EvaluationConfig(peers=False))
    expected = 2 * _forearm_length_cm(trial.source) * np.sin(0.1)
    assert report.trials[0].hand_rmse_cm["linear"] == pytest.approx(expected, rel=1e-6)
    assert report.summary()["linear"]["median_hand_rmse_cm"] == pytest.approx(expected, rel=1e-6)


def test_planners_meet_the_task_and_beat_the_polynomials(split: tuple[MotionSet, MotionSet]) -> None:
    train, test = split
    report = evaluate(train, test, EvaluationConfig())
    s = report.summary()
    assert set(report.methods) >= {"optimal", "map", "quintic", "cubic", "linear", "mean", "promp"}
    for m in ("optimal", "map"):
        assert s[m]["max_residual"] <= 1e-8  # positions and zero velocities met
        assert s[m]["sse_vs_quintic"] < 0.2 and s[m]["median_sse"] < s["mean"]["median_sse"]
    # ProMP conditions positions only: its velocities at the constraints are not zero.
    assert s["promp"]["max_residual"] > 0.1
    # Quintic is rest-to-rest per segment; the planners keep the early human velocity peak.
    assert s["optimal"]["median_peak_time"] < s["quintic"]["median_peak_time"]
    assert all(np.isfinite(t.hand_rmse_cm["map"]) for t in report.trials)
    # Minimum jerk is the quintic's defining property; linear segments kink at the via point.
    assert s["quintic"]["median_jerk"] < s["optimal"]["median_jerk"] < s["linear"]["median_jerk"]


def test_evaluation_of_glove_grasps_without_a_skeleton(data_root: Path) -> None:
    """23-DOF CyberGlove grasps: all postures are kept so joint-space constraints can be met; no hand FK."""
    from fpca.datasets.west import load_west

    ms = load_west(data_root)
    two = ms.subset([i for i, label in enumerate(ms.labels) if label in ("scissors", "zip tie")])
    train, test = holdout_split(two, 0.2, seed=1)
    report = evaluate(train, test, EvaluationConfig(peers=False))
    s = report.summary()
    assert s["optimal"]["max_residual"] <= 1e-8 and s["map"]["max_residual"] <= 1e-8
    assert s["optimal"]["sse_vs_quintic"] < 1.0 and not np.isfinite(s["map"]["median_hand_rmse_cm"])
    assert "-" in report.table()


def _synthetic_set(counts: dict[str, int]) -> MotionSet:
    trials = [Trial(np.zeros((5, 1)), ("a",), ("rad",), 30.0, label=label, source=f"s/{label}{i}.csv")
              for label, n in counts.items() for i in range(n)]
    return MotionSet(trials)


def test_holdout_split_needs_four_trials_per_class() -> None:
    # The docstring: at least one held out and 3 kept to train, so 4 trials is the smallest class that splits
    # (one test, three train) and 3 trials must be refused.
    train, test = holdout_split(_synthetic_set({"a": 4, "b": 4}), 0.3, seed=0)
    assert test.labels.count("a") == 1 and train.labels.count("a") == 3 and test.labels.count("b") == 1
    with pytest.raises(InputError, match="need at least 4"):
        holdout_split(_synthetic_set({"a": 4, "b": 3}), 0.3, seed=0)
