"""Uploaded recordings become a build's motion set with the arm and side its options name (a rig with two
plausible right arms: tests/data/rigs/ambiguous.bvh; finding arms in rigs: tests/fpca/io/test_rigs.py)."""

from __future__ import annotations

from pathlib import Path

import pytest

from fpca.errors import InputError
from fpca.io.arm import ArmJoints
from tests.support.paths import RIGS_DIR as RIGS


def test_a_build_reads_the_arm_and_side_its_options_name(tmp_path: Path) -> None:
    from service.build_worker import _arm
    from service.dataset_files import check_upload, load_uploaded
    from service.schemas import BuildOptions
    from service.settings import Settings

    raw = (RIGS / "ambiguous.bvh").read_bytes()
    settings = Settings(home=tmp_path, host="127.0.0.1", token=None)
    assert check_upload([("ambiguous.bvh", raw)], settings) == [("ambiguous.bvh", raw)]  # its arm is chosen later
    options = BuildOptions.model_validate({"arm": "L_Clavicle2,L_UpperArm2,L_Forearm2,L_Hand2", "side": "left"})
    files = [{"name": "ambiguous.bvh", "sha256": "0" * 64}]
    ms = load_uploaded(files, lambda _sha: RIGS / "ambiguous.bvh", None, None, _arm(options))
    assert ms.dof_names == ("shoulder_x_left", "shoulder_y_left", "shoulder_z_left", "elbow_flexion_left")
    arm = ms[0].meta["arm"]
    assert isinstance(arm, ArmJoints) and arm.hand == "L_Hand2"
    with pytest.raises(InputError, match="ambiguous right arm"):
        load_uploaded(files, lambda _sha: RIGS / "ambiguous.bvh", None, None, _arm(BuildOptions()))
    with pytest.raises(ValueError, match="side"):
        BuildOptions.model_validate({"side": "middle"})
