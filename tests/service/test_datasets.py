"""Uploaded recordings become a build's motion set with the arm and side its options name (a rig with two
plausible right arms: tests/data/rigs/ambiguous.bvh; finding arms in rigs: tests/fpca/io/test_rigs.py), and the
check of an upload is bounded: in frames per recording, in time and in memory (a child process,
service.dataset_files.check_isolated)."""

from __future__ import annotations

import gzip
from pathlib import Path
from typing import Any

import pytest

from fpca.errors import InputError
from fpca.io.arm import ArmJoints
from service.dataset_files import DatasetError, is_server_side, safe_name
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


# ------------------------------------------------------------------------------------------ bounded checks


def long_bvh(source: Path, n_frames: int, declared: int | None = None) -> bytes:
    """A valid ``.bvh.gz`` of ``n_frames`` frames: the hierarchy of a real recording (``source``, a ``.bvh.gz``)
    and its frames repeated; ``declared`` (default ``n_frames``) is the header's frame count."""
    text = gzip.decompress(source.read_bytes()).decode()
    head, _, motion = text.partition("MOTION")
    frames = motion.strip().splitlines()[2:]
    body = "\n".join(frames[i % len(frames)] for i in range(n_frames))
    frame_time = motion.strip().splitlines()[1].partition(":")[2].strip()
    count = declared if declared is not None else n_frames
    doc = f"{head}MOTION\nFrames:\t{count}\nFrame Time:\t{frame_time}\n{body}\n"
    return gzip.compress(doc.encode(), 6)


def tiny_bvh(n_frames: int) -> bytes:
    """A BVH of one joint and three channels (a few bytes a frame: how 940,000 frames fit in 326 KB)."""
    lines = ["HIERARCHY", "ROOT Hips", "{", "\tOFFSET 0 0 0", "\tCHANNELS 3 Xposition Yposition Zposition",
             "\tEnd Site", "\t{", "\t\tOFFSET 0 1 0", "\t}", "}", "MOTION", f"Frames:\t{n_frames}",
             "Frame Time:\t0.0333333"]
    return gzip.compress(("\n".join(lines) + "\n" + "0 0 0\n" * n_frames).encode(), 9)


@pytest.fixture(scope="module")
def bandai_file(data_root: Path) -> Path:
    from fpca.datasets.bandai import list_bandai

    return list_bandai(data_root, styles=["normal"])[0].path


def _upload_folder(settings: Any, files: list[tuple[str, bytes]]) -> Any:
    from service.dataset_files import UploadFolder

    folder = UploadFolder(settings)
    for name, data in files:
        folder.add_bytes(name, data)
    return folder


def test_a_recording_of_too_many_frames_is_refused_before_it_is_parsed(tmp_path: Path) -> None:
    from service.dataset_files import MAX_UPLOAD_FRAMES, DatasetError, check_isolated
    from service.settings import Settings

    settings = Settings(home=tmp_path, host="127.0.0.1", token=None)
    attack = tiny_bvh(940_000)
    assert len(attack) < 400_000  # within every byte limit
    for name, data in (("attack.bvh.gz", attack), ("lying.bvh", b"".join(  # a header that declares too many
            [gzip.decompress(tiny_bvh(10)).replace(b"Frames:\t10", f"Frames:\t{MAX_UPLOAD_FRAMES + 1}".encode())])),
                       ("rows.csv", b"t,a\n" + b"0.1,2\n" * (MAX_UPLOAD_FRAMES + 5))):
        with _upload_folder(settings, [(name, data)]) as folder, pytest.raises(DatasetError) as caught:
            check_isolated(folder)
        assert caught.value.status == 413 and caught.value.field == "files", (name, caught.value)
        assert str(caught.value).startswith(f"{name}: ") and str(MAX_UPLOAD_FRAMES) in str(caught.value)
    with _upload_folder(settings, [("small.bvh.gz", tiny_bvh(1000))]) as folder:
        check_isolated(folder)  # within the limit: a readable recording (its arm is chosen at the build)


def test_a_check_past_its_deadline_or_memory_is_stopped_and_names_the_file(tmp_path: Path, bandai_file: Path,
                                                                          monkeypatch: pytest.MonkeyPatch) -> None:
    import service.dataset_files as files
    from service.settings import Settings

    big = long_bvh(bandai_file, 20_000)  # 26 MB of BVH text: about a second and 200 MB to parse
    settings = Settings(home=tmp_path, host="127.0.0.1", token=None, upload_timeout_s=0.05,
                        max_upload_file_bytes=len(big) + 1)
    with _upload_folder(settings, [("long.bvh.gz", big)]) as folder, pytest.raises(files.DatasetError) as caught:
        files.check_isolated(folder)
    assert caught.value.status == 413 and str(caught.value).startswith("long.bvh.gz: "), caught.value
    assert "longer than 0.05 s" in str(caught.value) and "FPCA_UPLOAD_TIMEOUT_S" in str(caught.value)
    monkeypatch.setattr(files, "CHECK_MEMORY_BYTES", 64 << 20)
    settings = settings.model_copy(update={"upload_timeout_s": 120.0})
    with _upload_folder(settings, [("long.bvh.gz", big)]) as folder, pytest.raises(files.DatasetError) as caught:
        files.check_isolated(folder)
    assert caught.value.status == 413 and str(caught.value).startswith("long.bvh.gz: "), caught.value
    assert "64 MiB" in str(caught.value)
    monkeypatch.setattr(files, "CHECK_MEMORY_BYTES", 2 << 30)
    with _upload_folder(settings, [("long.bvh.gz", big)]) as folder:
        files.check_isolated(folder)  # the same file, within both bounds


@pytest.mark.parametrize(("name", "says"), [
    ("a" * 100 + "/..", "not a file name: " + repr(("a" * 100 + "/..")[:80])),  # the name shown cut at 80
    ("", "not a file name: ''"),
    ("x/\x07bell.bvh", "file name " + repr("\x07bell.bvh") + " holds control characters"),
    ("d/" + "é" * 101, f"file name {'é' * 40!r}... is 101 characters long; at most 200 bytes (UTF-8)"),
])
def test_an_upload_name_no_file_can_have_is_refused_naming_it(name: str, says: str) -> None:
    with pytest.raises(DatasetError) as caught:
        safe_name(name)
    assert (caught.value.status, caught.value.field, str(caught.value)) == (422, "files", says)
    assert safe_name("../up/" + "é" * 100) == "é" * 100  # 200 bytes: the longest name kept, its directories not


@pytest.mark.parametrize(("spec", "server_side"), [
    ("bandai-namco-2", True), ("bandai-namco-2/raise-up-right-hand", True), ("west", True), ("west/a/b", True),
    ("3f2a9c1d5e7b", False), ("bandai-namco-2x/raise", False), ("my/bandai-namco-2", False)])
def test_a_dataset_reference_is_server_side_by_its_first_segment(spec: str, server_side: bool) -> None:
    assert is_server_side(spec) is server_side


def test_a_glove_csv_may_hold_its_header_and_the_frame_limit_and_no_row_more() -> None:
    """_check_frames counts a CSV's lines before parsing: a header line and MAX_UPLOAD_FRAMES frames pass, one row
    more is a 413 naming the file and the limit."""
    from service.dataset_files import MAX_UPLOAD_FRAMES, _check_frames

    rows = b"t,a\n" + b"0,0\n" * MAX_UPLOAD_FRAMES
    _check_frames("hand.csv", rows)
    with pytest.raises(DatasetError) as caught:
        _check_frames("HAND.CSV", rows + b"0,0\n")
    assert caught.value.status == 413 and str(caught.value) == (
        f"HAND.CSV: {MAX_UPLOAD_FRAMES + 2} rows; at most {MAX_UPLOAD_FRAMES} frames per recording")


@pytest.mark.parametrize(("spec", "motion", "field", "says"), [
    ("bandai-namco-2/..", None, "dataset", "dataset 'bandai-namco-2/..': '.' and '..' are not dataset names"),
    ("./bandai-namco-2", None, "dataset", "dataset './bandai-namco-2': '.' and '..' are not dataset names"),
    ("bandai-namco-2", "..", "options.motion", "motion '..': '.' and '..' are not motion names"),
    ("bandai-namco-2", ".", "options.motion", "motion '.': '.' and '..' are not motion names")])
def test_a_server_side_reference_with_a_dot_segment_is_a_422_naming_the_field(
        spec: str, motion: str | None, field: str, says: str) -> None:
    from service.dataset_files import check_server_side

    with pytest.raises(DatasetError) as caught:
        check_server_side(spec, motion)
    assert (caught.value.status, caught.value.field, str(caught.value)) == (422, field, says)
    check_server_side("bandai-namco-2", "raise-up-right-hand")  # names are fine
