"""The screenshot tool refuses captures of Rerun's welcome page or loading screen (it saved the welcome page as
five of six README screenshots and printed success). Stored small captures; no browser needed."""

from __future__ import annotations

import subprocess
import sys
from pathlib import Path

import numpy as np
from PIL import Image

HERE = Path(__file__).parent
WELCOME = HERE / "rerun_welcome_capture.png"  # the web viewer's welcome page, 1600 x 1000 capture scaled to 400 x 250
RECORDING = HERE / "rerun_recording_capture.png"  # an evaluation trial as the viewer shows it, scaled the same way
# the waves' data tab captured before its curves arrived (keys and texts drawn, plots empty, no time panel); the tool
# had saved it as a screenshot
PARTIAL = HERE / "rerun_partial_capture.png"
TOOL = Path(__file__).resolve().parents[2] / "tools" / "screenshots.py"


def check(*pngs: Path) -> subprocess.CompletedProcess[str]:
    """``tools/screenshots.py --check PNG...`` (the tool is a script, run as one)."""
    return subprocess.run([sys.executable, str(TOOL), "--check", *map(str, pngs)], capture_output=True, text=True,
                          timeout=120, check=False)


def test_a_welcome_page_capture_fails_the_tool_with_a_message() -> None:
    done = check(WELCOME)
    assert done.returncode == 2
    assert "welcome page" in done.stderr


def test_a_capture_of_the_recording_passes_the_check() -> None:
    done = check(RECORDING)
    assert done.returncode == 0, done.stderr
    assert done.stderr == ""


def test_one_welcome_page_among_good_captures_fails_the_run() -> None:
    done = check(RECORDING, WELCOME, RECORDING)
    assert done.returncode == 2
    assert done.stderr.count("error:") == 1


def test_a_full_size_welcome_page_fails_too(tmp_path: Path) -> None:
    big = tmp_path / "welcome.png"  # at full size, so the file-size rule alone cannot reject it
    with Image.open(WELCOME) as image:
        array = np.asarray(image.convert("RGB").resize((1600, 1000)))
    noise = np.random.default_rng(0).integers(0, 2, array.shape, dtype=np.uint8)  # defeats PNG compression
    Image.fromarray(np.clip(array.astype(np.int16) - noise, 0, 255).astype(np.uint8)).save(big)
    assert big.stat().st_size > 60_000
    done = check(big)
    assert done.returncode == 2
    assert "welcome page" in done.stderr


def test_a_near_empty_page_is_the_loading_screen(tmp_path: Path) -> None:
    page = np.full((1000, 1600, 3), 250, dtype=np.uint8)
    page[470:530, 690:910] = 0  # the logo
    png = tmp_path / "loading.png"
    Image.fromarray(page).save(png)
    done = check(png)
    assert done.returncode == 2
    assert "loading screen" in done.stderr


def test_a_capture_before_the_curves_arrived_fails_the_tool() -> None:
    done = check(PARTIAL)
    assert done.returncode == 2
    assert "before its data on the timelines arrived" in done.stderr
