"""The command line, run in-process: outputs people and machines read, and errors without tracebacks."""

from __future__ import annotations

import json
import os
import shutil
import stat
from pathlib import Path

import numpy as np
import pytest

from fpca.fda_report import fda_report
from fpca.kernel_set import KernelSet
from service.cli import main
from service.cli.plan import PlanOptions, request_from_flags
from tests.support.paths import MALFORMED_DIR


def test_analyze_writes_kernels_and_reports_every_table(data_root: Path, tmp_path: Path,
                                                         capsys: pytest.CaptureFixture[str]) -> None:
    out = tmp_path / "kernels"
    code = main(["analyze", "bandai", "--data", str(data_root), "--styles", "elderly", "exhausted", "normal",
                 "--repetitions", "3", "--out", str(out)])
    text = capsys.readouterr().out
    assert code == 0
    for heading in ("Principal postures", "Functional PCA per principal posture", "Recovery RMS error",
                    "Outliers", "Recognition by nearest class centroid", "seen class", "unseen class",
                    "10-fold CV", "final-pose PCA", "k-means groups"):
        assert heading in text, heading
    ks = KernelSet.load(out)
    assert set(ks.labels) == {"elderly", "exhausted", "normal"}
    summary = json.loads((out / "analysis.json").read_text())
    assert summary["kernel_set_digest"] == ks.digest
    ratios = [r["variance_ratio"] for r in summary["principal_postures"]]
    assert sum(ratios) == pytest.approx(1.0) and ratios == sorted(ratios, reverse=True)


def test_analyze_json_is_machine_readable(data_root: Path, capsys: pytest.CaptureFixture[str]) -> None:
    code = main(["analyze", "bandai", "--data", str(data_root), "--styles", "elderly", "feminine",
                 "--no-recognition", "--dtw", "--json"])
    assert code == 0
    result = json.loads(capsys.readouterr().out)
    assert result["n_trials"] == 36 + 55 and result["classes"] == ["elderly", "feminine"]
    rec = result["recovery_rms_by_harmonics"]
    assert all(b < a for a, b in zip(rec, rec[1:], strict=False))


def test_fda_json_has_the_documented_fields(data_root: Path, capsys: pytest.CaptureFixture[str]) -> None:
    csv = data_root / "fda" / "pinch_N.csv"
    code = main(["fda", str(csv), "--domain", "0", "0.3", "--n-basis", "25", "--lam", "1e-6", "--components", "3",
                 "--grid", "31", "--json"])
    assert code == 0
    result = json.loads(capsys.readouterr().out)
    grid = np.array(result["grid"])
    assert grid[0] == 0.0 and grid[-1] == 0.3 and len(grid) == 31
    assert np.array(result["harmonics"]).shape == (3, 31)
    assert np.array(result["scores"]).shape == (20, 3) and len(result["mean"]) == 31
    assert 0.5 < result["explained_variance_ratio"][0] < 1.0
    assert result["eigenvalues"] == sorted(result["eigenvalues"], reverse=True)
    # the options as documented: cubic B-splines (order 4) unless --order says otherwise
    assert result == json.loads(json.dumps(fda_report(csv, domain=(0.0, 0.3), n_basis=25, order=4, lam=1e-6,
                                                      gcv=False, components=3, grid=31)))


@pytest.mark.parametrize("argv, message", [
    (["analyze", "/nonexistent/folder"], "/nonexistent/folder: no such file or folder"),
    (["analyze", str(MALFORMED_DIR / "truncated_frames.bvh")], "truncated_frames.bvh, line 46: truncated"),
    (["fda", str(MALFORMED_DIR / "glove_empty.csv"), "--domain", "0", "1", "--n-basis", "5", "--components", "2"],
     "glove_empty.csv"),
    (["fda", "x.csv", "--domain", "0", "1", "--n-basis", "5", "--components", "2", "--lam", "1", "--gcv"],
     "either --lam or --gcv"),
])
def test_bad_input_is_one_error_line_and_exit_2(argv: list[str], message: str,
                                                capsys: pytest.CaptureFixture[str]) -> None:
    code = main(argv)
    err = capsys.readouterr().err
    assert code == 2
    assert err.startswith("error: ") and message in err and "Traceback" not in err


# ------------------------------------------------------------------------------------------ plan


@pytest.fixture(scope="module")
def kernels_dir(data_root: Path, tmp_path_factory: pytest.TempPathFactory) -> Path:
    """A small real kernel set (12 Bandai 'normal' raises, 4 arm DOF) saved as `fpca analyze --out` does."""
    from fpca import MotionKernels, Preprocessor, load_bandai

    raw = load_bandai(data_root, styles=["normal"])
    trials = Preprocessor().fit_transform(raw.subset(range(12)))
    out = tmp_path_factory.mktemp("kernels")
    KernelSet.from_estimator(MotionKernels(n_harmonics=10).fit(trials)).save(out)
    return out


START, END = "0.1,-0.2,0.3,0.4", "-0.02,-1.3,0.2,0.3"


def plan_argv(kernels: Path, *extra: str) -> list[str]:
    return ["plan", str(kernels), "--n-frames", "60", "--frame-rate", "30", "--start", START, "--end", END, *extra]


def test_plan_accepts_poses_starting_with_a_minus(kernels_dir: Path, tmp_path: Path,
                                                  capsys: pytest.CaptureFixture[str]) -> None:
    out = tmp_path / "plan.json"
    assert main(plan_argv(kernels_dir, "--via", "30:-0.5,-0.9,nan,0.8", "--out", str(out))) == 0
    doc = json.loads(out.read_text())
    trajectory = np.array(doc["trajectory"])
    np.testing.assert_allclose(trajectory[-1], [-0.02, -1.3, 0.2, 0.3], atol=1e-8)
    np.testing.assert_allclose(trajectory[30, [0, 1, 3]], [-0.5, -0.9, 0.8], atol=1e-8)
    assert "planned 60 frames for 'normal'" in capsys.readouterr().out


def test_plan_prints_a_summary_unless_asked_for_json(kernels_dir: Path, capsys: pytest.CaptureFixture[str]) -> None:
    """Without --out or --json a plan is a few lines (not the 20-30 KB document): the objective and method, each
    constraint's largest miss, and how to get the trajectory; --json prints the plan document."""
    assert main(plan_argv(kernels_dir, "--zero-velocity")) == 0
    out = capsys.readouterr().out
    lines = out.splitlines()
    assert lines[0].startswith("planned 60 frames for 'normal' on ") and "map objective" in lines[0]
    assert [x.split(":")[0].strip() for x in lines[1:-1]] == ["start", "end", "start velocity", "end velocity"]
    assert "--out" in lines[-1] and "--json" in lines[-1] and len(out) < 1000
    assert main(plan_argv(kernels_dir, "--json")) == 0
    assert len(json.loads(capsys.readouterr().out)["trajectory"]) == 60


def test_plan_residuals_name_constraints_without_quotes(kernels_dir: Path, tmp_path: Path) -> None:
    out = tmp_path / "plan.json"
    assert main(plan_argv(kernels_dir, "--zero-velocity", "--out", str(out))) == 0
    names = {r["constraint"] for r in json.loads(out.read_text())["residuals"]}
    assert names == {"start", "end", "start velocity", "end velocity"}


def test_plan_output_is_readable_by_others(kernels_dir: Path, tmp_path: Path) -> None:
    out = tmp_path / "plan.json"
    previous = os.umask(0o022)
    try:
        assert main(plan_argv(kernels_dir, "--out", str(out))) == 0
    finally:
        os.umask(previous)
    assert stat.S_IMODE(out.stat().st_mode) == 0o644


def test_plan_from_flags_uses_the_map_objective_by_default(kernels_dir: Path) -> None:
    ks = KernelSet.load(kernels_dir)
    opts = PlanOptions(kernels=kernels_dir, n_frames=50, start=(0.0, 0.0, 0.0, 0.0), end=(0.1, 0.1, None, 0.1))
    label, request = request_from_flags(opts, ks)
    assert label == "normal" and request.objective == "map" and not request.score_bounds
    assert np.isnan(request.constraints[1].values[2])


def test_a_truncated_kernel_set_is_an_input_error(kernels_dir: Path, tmp_path: Path,
                                                  capsys: pytest.CaptureFixture[str]) -> None:
    broken = tmp_path / "broken"
    shutil.copytree(kernels_dir, broken)
    npz = broken / "kernel_set.npz"
    npz.write_bytes(npz.read_bytes()[: npz.stat().st_size // 2])
    code = main(plan_argv(broken))
    err = capsys.readouterr().err
    assert code == 2, err
    assert err.startswith("error: ") and "kernel_set.npz" in err and "truncated" in err
    assert "internal error" not in err


@pytest.mark.parametrize("extra, message", [
    (["--class", "a b"], "error: --class: String should match pattern"),
    (["--class", "clumsy"], "error: --class: unknown motion class 'clumsy'"),
    (["--start", "0,0,0"], "error: --start: 3 values for 4 joints"),
    (["--start", "0,x,0,0"], "error: --start: not a number: 'x'"),
    (["--via", "99:0,0,0,0"], "error: --via: frame 99 is outside 0..59"),
    (["--via", "x:0,0,0,0"], "error: --via: 'x:0,0,0,0': expected FRAME:v1,v2"),
    (["--joint-limits", "nao"], "error: --joint-limits: joint_limits 'nao' needs kernels in NAO joints"),
    (["--frame-rate", "0"], "error: --frame-rate must be > 0, got 0"),
    (["--frame-rate", "inf"], "error: --frame-rate must be a finite number > 0, got inf"),
    (["--n-frames", "-3"], "error: --n-frames must be > 0, got -3"),
    (["--request", "r.json"], "error: give --request FILE or the task as flags, not both"),
])
def test_plan_flag_errors_name_the_flag(kernels_dir: Path, extra: list[str], message: str,
                                        capsys: pytest.CaptureFixture[str]) -> None:
    code = main(plan_argv(kernels_dir, *extra))
    err = capsys.readouterr().err
    assert code == 2 and err.startswith(message), err
    assert "field '" not in err and err.count("\n") == 1


def test_a_text_file_named_npz_is_not_a_kernel_set(kernels_dir: Path, tmp_path: Path,
                                                    capsys: pytest.CaptureFixture[str]) -> None:
    """numpy's advice to load it "unsafely using allow_pickle=" is never shown for bytes that are not an archive."""
    fake = tmp_path / "kernels.npz"
    fake.write_text("these are my notes, not kernels\n")
    assert main(plan_argv(fake)) == 2
    err = capsys.readouterr().err
    assert err == f"error: {fake}: not a kernel set file: a kernel set is an .npz (zip) archive, and this file is " \
                  "not one\n"


def test_plan_request_file_errors_name_the_file_and_field(kernels_dir: Path, tmp_path: Path,
                                                          capsys: pytest.CaptureFixture[str]) -> None:
    request = tmp_path / "req.json"
    request.write_text(json.dumps({"n_frames": 50, "constraints": [
        {"frame": 0, "values": [0, 0, 0, 0]}, {"frame": 49, "values": [0, 0, 0, 0]}, {"frame": 20, "values": [1, 2]}]}))
    code = main(["plan", str(kernels_dir), "--request", str(request)])
    err = capsys.readouterr().err
    assert code == 2 and err.startswith(f"error: {request}: constraints[2].values: 2 values for 4 joints"), err


def test_analyze_counts_must_be_positive(capsys: pytest.CaptureFixture[str]) -> None:
    assert main(["analyze", "bandai", "--n-frames", "0"]) == 2
    assert capsys.readouterr().err == "error: --n-frames must be > 0, got 0\n"


def test_library_errors_about_an_option_name_the_flag(data_root: Path, capsys: pytest.CaptureFixture[str]) -> None:
    assert main(["analyze", "bandai", "--data", str(data_root), "--styles", "clumsy"]) == 2
    assert capsys.readouterr().err.startswith("error: --styles: unknown style(s) ['clumsy']")


# ------------------------------------------------------------------------------------------ fda, data


def test_fda_finds_a_path_relative_to_the_data_root(data_root: Path, tmp_path: Path,
                                                    monkeypatch: pytest.MonkeyPatch,
                                                    capsys: pytest.CaptureFixture[str]) -> None:
    monkeypatch.chdir(tmp_path)
    monkeypatch.setenv("FPCA_DATA", str(data_root))
    code = main(["fda", "fda/pinch_N.csv", "--domain", "0", "0.3", "--n-basis", "25", "--gcv", "--components", "2"])
    csv = data_root / "fda" / "pinch_N.csv"  # the CLI names the file it found
    expected = fda_report(str(csv), domain=(0.0, 0.3), n_basis=25, order=4, lam=None,
                          gcv=True, components=2, grid=101)
    first, second = expected["explained_variance_ratio"]
    assert code == 0 and capsys.readouterr().out == (
        f"{csv}: 20 curves, lambda {expected['lam']:.4g}; explained variance {100 * first:.2f}%, "
        f"{100 * second:.2f}%\n")
    assert 50 < 100 * first < 100 and 0 < 100 * second < 100 - 100 * first  # percentages of the total variance


@pytest.fixture()
def fda_only_root(data_root: Path, tmp_path: Path) -> Path:
    """A data root with the whole fda dataset and an empty (incomplete) west-cyberglove folder."""
    root = tmp_path / "data"
    shutil.copytree(data_root / "fda", root / "fda")
    (root / "west-cyberglove").mkdir()
    return root


def test_data_verify_checks_only_the_named_dataset(fda_only_root: Path, capsys: pytest.CaptureFixture[str]) -> None:
    assert main(["data", "verify", "fda", "--data", str(fda_only_root)]) == 0
    assert "fda under" in capsys.readouterr().out
    assert main(["data", "verify", "--data", str(fda_only_root)]) == 1  # everything present: west is incomplete
    assert "west-cyberglove/" in capsys.readouterr().out


def test_data_verify_of_an_unknown_dataset_names_the_known_ones(capsys: pytest.CaptureFixture[str]) -> None:
    assert main(["data", "verify", "bandai-namco-3"]) == 2
    err = capsys.readouterr().err
    assert err.startswith("error: unknown dataset 'bandai-namco-3'")
    assert all(name in err for name in ("bandai-namco-2", "west-cyberglove", "fda"))


def test_data_fetch_leaves_a_complete_dataset_alone(fda_only_root: Path, monkeypatch: pytest.MonkeyPatch,
                                                    capsys: pytest.CaptureFixture[str]) -> None:
    import fpca.datasets.location as location

    def no_download(*_args: object, **_kwargs: object) -> Path:
        raise AssertionError("fetch must not download a complete dataset")

    monkeypatch.setattr(location, "fetch", no_download)
    monkeypatch.setenv("FPCA_DATA", str(fda_only_root))
    assert main(["data", "fetch", "fda"]) == 0
    captured = capsys.readouterr()
    assert "fda is already complete" in captured.err and captured.out.strip() == str(fda_only_root)


def test_replay_prints_a_refused_trial_once_and_does_not_wait_for_it(capsys: pytest.CaptureFixture[str]) -> None:
    """A replay onto a used trial key: the service says `conflict` for the start and again for the frames that
    follow; the command prints it once and ends at once (exit 1), instead of twice and a 10 s wait."""
    import queue
    import typing

    from service.cli.replay import follow

    conflict = {"dataset": "lab", "trial": "t1", "code": "conflict", "message": "trial 't1' exists in 'lab'"}
    done = {"dataset": "lab", "trial": "t2", "state": "complete", "n_frames": 75,
            "classification": {"class": "normal"}}
    events: queue.Queue[dict[str, typing.Any]] = queue.Queue()
    for event in (conflict, dict(conflict), done):
        events.put(event)
    # a follow that still waited for t1 would find the queue empty and say "no word from the service"
    assert follow(events, ["t1", "t2"], wait=0.01) == 1
    assert capsys.readouterr().out.splitlines() == [
        "error lab/t1: conflict: trial 't1' exists in 'lab'", "lab/t2: complete, 75 frames, class normal"]


def test_a_folder_with_an_unlabelled_file_names_the_file(data_root: Path, tmp_path: Path,
                                                         capsys: pytest.CaptureFixture[str]) -> None:
    """Four labelled Bandai raises and one file whose name carries no style: the error names that file (it used
    to be "class 'all' has 1 trial(s)", naming nothing)."""
    source = data_root / "bandai-namco-2" / "raise-up-right-hand"
    for f in sorted(source.glob("*_normal_0*.bvh.gz"))[:4]:
        shutil.copy(f, tmp_path / f.name)
    shutil.copy(sorted(source.glob("*_elderly_0*.bvh.gz"))[0], tmp_path / "my-take.bvh.gz")
    assert main(["analyze", str(tmp_path), "--no-recognition"]) == 2
    err = capsys.readouterr().err
    assert err.startswith(f"error: {tmp_path}: my-take.bvh.gz: no class in the file name") and "other 4" in err
