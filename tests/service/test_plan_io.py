"""Plan requests in files and plans written out: every malformed field is named by its path, units and free
joints are honoured, results are written as JSON and CSV."""

from __future__ import annotations

import json
from pathlib import Path

import numpy as np
import pytest

from fpca.errors import InputError
from fpca.kernel_set import KernelSet
from fpca.planning import Planner
from service.cli.plan import read_request, request_from_file
from service.core.wire import plan_document
from service.plan_io import result_csv, write_result
from service.schemas import KernelSetRef

CONSTRAINTS: list[dict[str, object]] = [
    {"kind": "position", "frame": 0, "values": [0.1, 0.2, 0.3, 0.4], "name": "start"},
    {"kind": "velocity", "time": 0.5, "values": [0, None, 0, 0]},
    {"kind": "position", "frame": 49, "values": [0.2, 0.1, 0.0, 0.5], "name": "end"}]
GOOD = {"class": "normal", "n_frames": 50, "frame_rate": 30, "objective": "velocity", "score_bounds": False,
        "constraints": CONSTRAINTS}


@pytest.fixture(scope="module")
def kernel_set(data_root: Path) -> KernelSet:
    """Small real kernels of one class, 'normal' (10 Bandai raises, 4 arm DOF)."""
    from fpca import MotionKernels, Preprocessor, load_bandai

    trials = Preprocessor().fit_transform(load_bandai(data_root, styles=["normal"]).subset(range(10)))
    return KernelSet.from_estimator(MotionKernels(n_harmonics=8).fit(trials))


def written(tmp_path: Path, doc: object, name: str = "req.json") -> Path:
    path = tmp_path / name
    path.write_text(json.dumps(doc))
    return path


def test_a_good_request_becomes_a_plan_request(kernel_set: KernelSet, tmp_path: Path) -> None:
    label, req = request_from_file(written(tmp_path, GOOD), kernel_set)
    assert label == "normal" and req.n_frames == 50 and req.objective == "velocity" and not req.score_bounds
    assert req.constraints[0].name == "start" and req.constraints[1].time == 0.5
    assert np.isnan(req.constraints[1].values[1])


def test_the_default_objective_is_map(kernel_set: KernelSet, tmp_path: Path) -> None:
    doc = {k: v for k, v in GOOD.items() if k != "objective"}
    assert read_request(written(tmp_path, doc)).objective == "map"
    assert request_from_file(written(tmp_path, doc), kernel_set)[1].objective == "map"


def test_the_class_flag_overrides_the_file(kernel_set: KernelSet, tmp_path: Path) -> None:
    doc = {k: v for k, v in GOOD.items() if k != "class"}
    assert request_from_file(written(tmp_path, doc), kernel_set, "normal")[0] == "normal"
    with pytest.raises(InputError, match=r"^--class: unknown motion class 'clumsy'"):
        request_from_file(written(tmp_path, doc), kernel_set, "clumsy")


def test_degrees_are_converted_to_radians(kernel_set: KernelSet, tmp_path: Path) -> None:
    doc = {**GOOD, "units": "deg", "joint_limits": [[-90, 90]] * 4}
    _, req = request_from_file(written(tmp_path, doc), kernel_set)
    np.testing.assert_allclose(req.constraints[0].values, np.radians([0.1, 0.2, 0.3, 0.4]))
    assert req.joint_limits is not None
    np.testing.assert_allclose(req.joint_limits[0], np.radians([-90, 90]))


def with_constraint(i: int, **change: object) -> dict[str, object]:
    constraints = [dict(c) for c in CONSTRAINTS]
    constraints[i].update(change)
    return {"constraints": constraints}


@pytest.mark.parametrize("change, message", [
    ({"n_frames": "fifty"}, 'n_frames: Input should be a valid integer, got "fifty"'),
    ({"n_frames": 1}, "n_frames: Input should be greater than or equal to 2"),
    ({"speed": 3}, "speed: Extra inputs are not permitted"),
    ({"units": "grad"}, "units: Input should be 'rad' or 'deg'"),
    ({"class": "no such/class"}, "class: String should match pattern"),
    ({"class": "clumsy"}, "class: no motion class 'clumsy' in this kernel set (known: normal)"),
    (with_constraint(2, values=[1, 2, 3]), "constraints[2].values: 3 values for 4 joints"),
    (with_constraint(2, frame=50), "constraints[2].frame: frame 50 is outside 0..49"),
    (with_constraint(0, kind="snap"), "constraints[0].kind: Input should be 'position', 'velocity' or 'acceleration'"),
    (with_constraint(0, frame=1.5), "constraints[0].frame: Input should be a valid integer, got 1.5"),
    (with_constraint(2, values=[1, "x", 3, 4]), "constraints[2].values[1]: Input should be a valid number"),
    (with_constraint(1, frame=3), "constraints[1]: give exactly one of frame or time"),
    ({"joint_limits": [[0, 1]]}, "joint_limits: 1 pairs for 4 joints"),
    ({"joint_limits": [[1, 0]] * 4}, "joint_limits[0]: lower 1.0 > upper 0.0"),
    ({"joint_limits": "nao"}, "joint_limits: joint_limits 'nao' needs kernels in NAO joints"),
    ({"velocity_limits": [1, 1, 0, 1]}, "velocity_limits[2]: Input should be greater than 0"),
    ({"objective": "fast"}, "objective: Input should be 'map', 'velocity', 'mix' or 'warp'"),
    ({"frame_rate": True}, "frame_rate: Input should be a valid number, got true"),
    ({"duration": 2.0}, "body: give frame_rate or duration, not both"),
])
def test_each_malformed_field_is_named(kernel_set: KernelSet, tmp_path: Path, change: dict[str, object],
                                       message: str) -> None:
    path = written(tmp_path, {**GOOD, **change})
    with pytest.raises(InputError) as info:
        request_from_file(path, kernel_set)
    text = str(info.value)
    assert text.startswith(f"{path}: ") and message in text, text
    assert "Value error" not in text  # pydantic's wording around our validators' messages is not shown


def test_invalid_json_names_the_line(kernel_set: KernelSet, tmp_path: Path) -> None:
    path = tmp_path / "req.json"
    path.write_text('{\n  "n_frames": 50,\n  "constraints": [,]\n}\n')
    with pytest.raises(InputError, match=r"req.json, line 3: not valid JSON"):
        read_request(path)
    with pytest.raises(InputError, match=r"missing.json: file not found"):
        read_request(tmp_path / "missing.json")
    with pytest.raises(InputError, match=r"req.json: body: Input should be an object"):
        read_request(written(tmp_path, [GOOD]))


def test_a_plan_is_written_as_json_or_csv(kernel_set: KernelSet, tmp_path: Path) -> None:
    label, request = request_from_file(written(tmp_path, GOOD), kernel_set)
    result = Planner(kernel_set[label]).plan(request)
    document = plan_document(result, label, KernelSetRef(name="test", digest=kernel_set.digest))
    assert write_result(result, document, tmp_path / "plan.json").read_bytes() == document  # the plan document
    doc = json.loads(document)
    assert len(doc["trajectory"]) == 50 and doc["max_residual"] <= 1e-8
    rows = write_result(result, document, tmp_path / "plan.csv").read_text().splitlines()
    assert rows == result_csv(result).splitlines() and len(rows) == 51
    assert rows[0] == "time," + ",".join(kernel_set.dof_names) and rows[2].startswith(f"{1 / 30:.6f},")
    with pytest.raises(InputError, match=r"plan.txt: output must end in .json, .csv"):
        write_result(result, document, tmp_path / "plan.txt")
    with pytest.raises(InputError, match=r"needs --reference"):
        write_result(result, document, tmp_path / "plan.bvh")
