"""Plan requests on the wire: every malformed field is named, units and free joints are honoured."""

from __future__ import annotations

import json
from pathlib import Path

import numpy as np
import pytest

from fpca.errors import InputError
from service.plan_io import read_request, request_from_dict

GOOD = {"class": "normal", "n_frames": 50, "frame_rate": 30, "objective": "map", "score_bounds": False,
        "constraints": [{"kind": "position", "frame": 0, "values": [0.1, 0.2, 0.3, 0.4], "name": "start"},
                        {"kind": "velocity", "time": 0.5, "values": [0, None, 0, 0]}]}


def test_a_good_request_becomes_a_plan_request() -> None:
    label, req = request_from_dict(GOOD, 4)
    assert label == "normal" and req.n_frames == 50 and req.objective == "map" and not req.score_bounds
    assert req.constraints[0].name == "start" and req.constraints[1].time == 0.5
    assert np.isnan(req.constraints[1].values[1])


def test_degrees_are_converted_to_radians() -> None:
    doc = {**GOOD, "units": "deg", "joint_limits": [[-90, 90]] * 4}
    _, req = request_from_dict(doc, 4)
    np.testing.assert_allclose(req.constraints[0].values, np.radians([0.1, 0.2, 0.3, 0.4]))
    assert req.joint_limits is not None
    np.testing.assert_allclose(req.joint_limits[0], np.radians([-90, 90]))


@pytest.mark.parametrize("change, message", [
    ({"n_frames": "fifty"}, "n_frames must be an integer"),
    ({"speed": 3}, "unknown field(s) ['speed']"),
    ({"units": "grad"}, "units must be 'rad' or 'deg'"),
    ({"constraints": [{"kind": "position", "frame": 0, "values": [1, 2, 3]}]},
     "constraints[0].values must be a list of 4"),
    ({"constraints": [{"kind": "snap", "frame": 0, "values": [1, 2, 3, 4]}]}, "constraints[0].kind must be one of"),
    ({"constraints": [{"frame": 1.5, "values": [1, 2, 3, 4]}]}, "constraints[0].frame must be an integer"),
    ({"constraints": [{"frame": 0, "values": [1, "x", 3, 4]}]}, "constraints[0].values[1] must be a number"),
    ({"joint_limits": [[0, 1]]}, "joint_limits must be 4 [lower, upper] pairs"),
    ({"joint_limits": "nao"}, "joint_limits 'nao' needs kernels in NAO joints"),
    ({"objective": "fast"}, "objective must be one of"),
    ({"frame_rate": True}, "frame_rate must be a number"),
])
def test_each_malformed_field_is_named(change: dict[str, object], message: str) -> None:
    with pytest.raises(InputError) as info:
        request_from_dict({**GOOD, **change}, 4, source="req.json")
    assert message in str(info.value) and str(info.value).startswith("req.json")


def test_invalid_json_names_the_line(tmp_path: Path) -> None:
    path = tmp_path / "req.json"
    path.write_text('{\n  "n_frames": 50,\n  "constraints": [,]\n}\n')
    with pytest.raises(InputError, match=r"req.json, line 3: not valid JSON"):
        read_request(path, 4)
    path.write_text(json.dumps(GOOD))
    assert read_request(path, 4)[0] == "normal"
