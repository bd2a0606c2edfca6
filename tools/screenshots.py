"""Screenshots of the Rerun web viewer for the README: the analysis (one per step), an evaluation trial, a single
plan and the NAO task, as a person sees them.

    python tools/screenshots.py [--out docs/img] [--work out/screenshots] [--styles normal elderly ...]

    python tools/screenshots.py --check docs/img/*.png   # only check captures: exit 2 on a welcome/loading page

It records the Bandai raise-up-right-hand analysis and the demo's plans (:mod:`service.demo`), then for each view
serves the recording with ``rerun --serve-web`` on loopback and photographs the page with headless Chromium
(Debian's ``chromium``; the flags that render here are in NOTES.md), driven over the DevTools protocol: it
captures until the page shows the recording and has settled. Stops every process it starts.

A capture of Rerun's welcome page (what the viewer shows for 30-60 s under the software rasterizer before the
recording appears) or of its loading screen is never saved as a screenshot: :func:`capture_problem` compares each
capture with a stored welcome-page signature (``tools/screenshot_signatures/welcome.png``, a 160 x 100 grey
thumbnail), checks for the loading screen's near-empty page and for a page without the time panel (the recording's
static parts drawn, its curves not yet arrived); the tool exits 2 with the reason when the viewer never got past
them.
"""

from __future__ import annotations

import argparse
import base64
import json
import os
import signal
import socket
import subprocess
import sys
import tempfile
import time
import urllib.parse
from collections.abc import Iterator
from contextlib import contextmanager, suppress
from pathlib import Path
from typing import Any

import numpy as np

ROOT = Path(__file__).resolve().parents[1]
sys.path.insert(0, str(ROOT))
from tests.support.service_process import free_port  # noqa: E402 - after the project root is on the path

RERUN = Path(sys.executable).parent / "rerun"
CHROMIUM_BINARY = Path("/usr/lib/chromium/chromium")  # Debian's package
MIN_PNG_BYTES = 60_000  # the loading logo alone is ~20 KB
WINDOW = "1600,1000"
SIGNATURES = ROOT / "tools" / "screenshot_signatures"
THUMBNAIL = (160, 100)  # (width, height) of the grey thumbnails captures are compared at
# Mean absolute grey difference (0..255) to the welcome-page signature over the page below the top bar: 0.1 for a
# welcome-page capture, 8-27 for captures of recordings (measured on the 9 README screenshots, 2026-12-22).
WELCOME_DISTANCE = 3.0
LOADING_INK = 0.02  # the loading screen: under 2 % of the thumbnail darker than light grey (logo and one line)
# and no top bar (empty plots of a loaded recording are as pale, but the top bar is there)
# The time panel's play button, bottom left, is drawn once data on a timeline has arrived: before that the views show
# the recording's static parts only (keys, texts) and empty plots that look settled (two README captures were).
# In the thumbnail its 3 x 6 corner is at most 115 grey with the panel, 250-255 without (measured 2026-12-22).
TIME_PANEL_INK = 200


class CaptureError(RuntimeError):
    """A capture that shows the viewer's welcome page or loading screen, not the recording."""


@contextmanager
def served(files: list[Path], config: Path) -> Iterator[str]:
    """``rerun FILES --serve-web`` on loopback; yields the page URL that opens its stream."""
    grpc, web = free_port(), free_port()
    env = {**os.environ, "XDG_CONFIG_HOME": str(config), "XDG_DATA_HOME": str(config)}
    proc = subprocess.Popen([str(RERUN), *map(str, files), "--serve-web", "--bind", "127.0.0.1", "--port", str(grpc),
                             "--web-viewer-port", str(web)], env=env, stdout=subprocess.DEVNULL,
                            stderr=subprocess.DEVNULL, start_new_session=True)
    try:
        deadline = time.monotonic() + 60
        while time.monotonic() < deadline:
            with socket.socket() as s:
                if s.connect_ex(("127.0.0.1", web)) == 0:
                    break
            time.sleep(0.3)
        time.sleep(2.0)  # the files load into the gRPC server
        source = urllib.parse.quote(f"rerun+http://127.0.0.1:{grpc}/proxy", safe="")
        yield f"http://127.0.0.1:{web}/?url={source}&renderer=webgl"
    finally:
        os.killpg(proc.pid, signal.SIGTERM)
        try:
            proc.wait(timeout=10)
        except subprocess.TimeoutExpired:
            os.killpg(proc.pid, signal.SIGKILL)


class Chromium:
    """Headless Chromium driven over the DevTools protocol on a pipe (``--remote-debugging-pipe``: NUL-separated
    JSON on fds 3 and 4), so a capture is taken in real time once the page has drawn the data. The one-shot
    ``--screenshot --virtual-time-budget`` photographed the NAO task while its stream was still loading: virtual
    time ran out before the viewer had drawn anything."""

    def __init__(self, profile: Path) -> None:
        to_chrome, self._send = os.pipe()
        self._receive, from_chrome = os.pipe()

        def on_fds_3_and_4() -> None:  # the pipe ends may already be fds 3 or 4: park them high first
            os.dup2(to_chrome, 100)
            os.dup2(from_chrome, 101)
            os.dup2(100, 3)
            os.dup2(101, 4)

        self.process = subprocess.Popen(  # the binary itself: Debian's /usr/bin/chromium is a shell wrapper
            [str(CHROMIUM_BINARY), "--headless", "--no-sandbox", "--use-gl=angle", "--use-angle=swiftshader",
             "--enable-unsafe-swiftshader", f"--user-data-dir={profile}", f"--window-size={WINDOW}",
             "--remote-debugging-pipe", "about:blank"],
            preexec_fn=on_fds_3_and_4, close_fds=False, stdout=subprocess.DEVNULL, stderr=subprocess.DEVNULL,
            start_new_session=True)
        os.close(to_chrome)
        os.close(from_chrome)
        self._id = 0
        self._pending = b""

    def call(self, method: str, params: dict[str, object] | None = None,
             session: str | None = None) -> dict[str, Any]:  # the reply's JSON "result" object
        self._id += 1
        message: dict[str, object] = {"id": self._id, "method": method, "params": params or {}}
        if session is not None:
            message["sessionId"] = session
        os.write(self._send, json.dumps(message).encode() + b"\0")
        while True:  # events arrive in between: skip to our answer
            while b"\0" not in self._pending:
                chunk = os.read(self._receive, 1 << 20)
                if not chunk:
                    raise RuntimeError(f"chromium exited during {method}")
                self._pending += chunk
            raw, self._pending = self._pending.split(b"\0", 1)
            reply = json.loads(raw)
            if reply.get("id") == self._id:
                if "error" in reply:
                    raise RuntimeError(f"{method}: {reply['error']}")
                return dict(reply["result"])

    def close(self) -> None:
        with suppress(RuntimeError, OSError):
            self.call("Browser.close")
        try:
            self.process.wait(timeout=20)
        except subprocess.TimeoutExpired:
            os.killpg(self.process.pid, signal.SIGKILL)
        os.close(self._send)
        os.close(self._receive)


def shoot(files: list[Path], png: Path, settle_s: float = 20.0, limit_s: float = 900.0) -> Path:
    """A screenshot of the web viewer showing ``files`` (an .rrd, optionally an .rbl that picks the layout): the
    page is captured every ``settle_s / 2`` seconds until it shows the recording (:func:`rendered`) and three
    captures in a row are the same size to 1 % (the last curves and bodies drawn), for at most ``limit_s``."""
    png.parent.mkdir(parents=True, exist_ok=True)
    with tempfile.TemporaryDirectory(prefix="fpca-shot-") as tmp, served(files, Path(tmp) / "config") as url:
        browser = Chromium(Path(tmp) / "profile")
        try:
            target = browser.call("Target.createTarget", {"url": url})["targetId"]
            session = browser.call("Target.attachToTarget", {"targetId": target, "flatten": True})["sessionId"]
            width, height = map(int, WINDOW.split(","))
            browser.call("Emulation.setDeviceMetricsOverride",
                         {"width": width, "height": height, "deviceScaleFactor": 1, "mobile": False}, session)
            start, last, steady = time.monotonic(), 0, 0
            while time.monotonic() - start < limit_s:
                time.sleep(settle_s / 2)
                data = browser.call("Page.captureScreenshot", {"format": "png"}, session)["data"]
                png.write_bytes(base64.b64decode(data))
                size, shows = png.stat().st_size, rendered(png)
                steady = steady + 1 if shows and abs(size - last) <= 0.01 * size else 0
                if steady >= 2:
                    print(f"  {png} ({size // 1024} KB after {time.monotonic() - start:.0f} s)", flush=True)
                    return png
                last = size if shows else 0
        finally:
            browser.close()
    why = capture_problem(png) if png.exists() else "no capture"
    raise CaptureError(f"no settled screenshot of {', '.join(map(str, files))} in {limit_s:.0f} s: "
                       f"{why or 'the page kept changing'}")


def thumbnail(png: Path) -> Any:
    """The capture as a grey thumbnail, array (100, 160) of 0..255 (any capture size: it is resized)."""
    from PIL import Image

    with Image.open(png) as image:
        return np.asarray(image.convert("L").resize(THUMBNAIL, Image.Resampling.BILINEAR), dtype=np.float64)


def capture_problem(png: Path) -> str | None:
    """Why the capture is not a picture of the recording (the welcome page, the loading screen, the recording
    before its data on the timelines arrived), or None."""
    grey = thumbnail(png)
    below_top_bar = slice(4, None)  # the top bar (about 40 of 1000 px) is the same on every page
    welcome = thumbnail(SIGNATURES / "welcome.png")
    distance = float(np.abs(grey[below_top_bar] - welcome[below_top_bar]).mean())
    if distance < WELCOME_DISTANCE:
        return f"{png} shows Rerun's welcome page, not the recording (grey distance {distance:.1f} < " \
               f"{WELCOME_DISTANCE} to {SIGNATURES / 'welcome.png'})"
    ink = float(np.mean(grey < 200))
    top_left = grey[:3, :8]  # where the viewer's top bar has its logo; blank on the loading screen
    if ink < LOADING_INK and float(top_left.min()) > 200:
        return f"{png} shows the viewer's loading screen (only {100 * ink:.1f} % of the page drawn, no top bar)"
    if float(grey[-3:, :6].min()) > TIME_PANEL_INK:
        return f"{png} shows the recording before its data on the timelines arrived (no time panel: keys and texts " \
               f"only, the plots empty)"
    return None


def rendered(png: Path) -> bool:
    """Whether the capture shows the recording: a full-size file, not the welcome page or loading screen
    (:func:`capture_problem`), and not caught fading in (the logo top left is black once drawn)."""
    if not png.exists() or png.stat().st_size < MIN_PNG_BYTES or capture_problem(png) is not None:
        return False
    from PIL import Image

    with Image.open(png) as image:
        rgb = np.asarray(image.convert("RGB"), dtype=np.int64)  # (height, width, 3)
    return int(rgb[10:28, 14:75].min()) < 80


ANALYSIS_TABS = ("data", "principal postures", "functional PCA", "motion kernels", "clusters", "recognition")


def record_analysis_tabs(work: Path, prefix: str, motion: str, styles: list[str] | None, repetitions: int,
                         dtw: bool) -> dict[str, Path]:
    """One motion's analysis recording and a blueprint per tab (the clusters tab on the ``k`` timeline)."""
    from fpca.analysis import AnalysisConfig, analyze, preprocess
    from fpca.datasets.bandai import load_bandai
    from service.recording import APPLICATION_ID, analysis_blueprint, record_analysis

    ms = load_bandai(None, motion, styles=tuple(styles) if styles else None)
    config = AnalysisConfig(n_harmonics=20, repetitions=repetitions, dtw=dtw)
    report = analyze(ms, config)
    prepared = preprocess(ms, config)
    out = {prefix: record_analysis(report, prepared, raw=ms, path=work / f"{prefix}.rrd")}
    for tab in ANALYSIS_TABS:
        rbl = work / f"{prefix}_{tab.replace(' ', '_')}.rbl"
        timeline = "k" if tab == "clusters" else None
        analysis_blueprint(report, prepared, ms, active_tab=tab, timeline=timeline).save(APPLICATION_ID, rbl)
        out[f"{prefix}:{tab}"] = rbl
    return {k: v for k, v in out.items() if v is not None}


def record_cli_plan(work: Path, ms: Any) -> Path:
    """``fpca plan --reference --rerun`` on a held-out raise: a kernel set learned without it, the task its own
    start, via (the hand's highest frame) and end poses with zero velocity, its BVH as the reference."""
    from fpca.kernel_set import KernelSet
    from fpca.motion_kernels import MotionKernels
    from fpca.planning.evaluation import holdout_split, reach_task
    from fpca.preprocess import length_normalise

    train, test = holdout_split(ms.of_class("normal"), 0.2, 0)
    n = int(np.median([t.n_frames for t in train]))
    kernels = MotionKernels(n_harmonics=20, n_basis=30, n_frames=n).fit(length_normalise(train, n))
    ks_dir = KernelSet.from_estimator(kernels).save(work / "cli_kernels")
    trial = test[0]
    task = reach_task(trial)
    start, via, end = (",".join(f"{v:.6f}" for v in pose) for pose in task.poses)
    reference = next(Path(os.environ.get("FPCA_DATA", "/work/shared/data")).rglob(f"{trial.name}.bvh*"))
    rrd = work / "cli_plan.rrd"
    subprocess.run([sys.executable, "-m", "service.cli", "plan", str(ks_dir), "--class", "normal", "--n-frames",
                    str(trial.n_frames), "--frame-rate", str(trial.frame_rate), f"--start={start}",
                    f"--via={task.frames[1]}:{via}", f"--end={end}", "--zero-velocity", "--reference", str(reference),
                    "--rerun", str(rrd), "--out", str(work / "cli_plan.json")], check=True, cwd=ROOT)
    return rrd


def record_live_plans(work: Path, ms: Any, n_plans: int = 3) -> Path:
    """What the service's live stream holds after ``n_plans`` recorded plans (:class:`LivePlanHistory`, the
    service's code path), written to a file: one plan per class of a kernel set learned from the raises."""
    from fpca.kernel_set import KernelSet
    from fpca.motion_kernels import MotionKernels
    from fpca.planning import ClassPlanner, PlanRequest
    from fpca.planning.evaluation import reach_task
    from fpca.preprocess import length_normalise
    from service.live import APPLICATION_ID as LIVE_ID
    from service.recording import LivePlanHistory, make_recording
    from service.recording.stream import finish

    n = int(np.median([t.n_frames for t in ms]))
    ks = KernelSet.from_estimator(MotionKernels(n_harmonics=20, n_basis=30, n_frames=n).fit(length_normalise(ms, n)))
    rrd = work / "live_plans.rrd"
    rec = make_recording(LIVE_ID)
    rec.save(rrd)
    history = LivePlanHistory()
    for label in list(ms.classes)[:n_plans]:
        trial = ms.of_class(label)[0]
        request = PlanRequest(trial.n_frames, reach_task(trial).constraints, frame_rate=trial.frame_rate,
                              score_bounds=False)
        history.log(rec, ClassPlanner.of(ks, label).plan(request), f"raises@1/{label}", ks[label])
    finish(rec)
    return rrd


def record_everything(work: Path, styles: list[str] | None, repetitions: int, plans: bool = True) -> dict[str, Path]:
    """The recordings the screenshots show: the raises' analysis and the waves' with DTW (+ one blueprint per
    tab), an evaluation trial, the demo's plan, a CLI plan with --reference, the NAO task, the live plans."""
    from fpca.datasets.bandai import load_bandai
    from fpca.planning.evaluation import evaluate, holdout_split
    from service.demo import demo_nao_task, novel_motion
    from service.recording import record_evaluation_trial

    work.mkdir(parents=True, exist_ok=True)
    out = record_analysis_tabs(work, "analysis", "raise-up-right-hand", styles, repetitions, dtw=False)
    out |= record_analysis_tabs(work, "waves", "wave-right-hand", styles, repetitions, dtw=True)
    if not plans:
        return out
    ms = load_bandai(None, "raise-up-right-hand", styles=tuple(styles) if styles else None)
    train, test = holdout_split(ms, 0.3, 0)  # the demo's split; only its first held-out trial is shown
    out["evaluation"] = work / f"evaluation_{test[0].name}.rrd"
    record_evaluation_trial(evaluate(train, test.subset([0])).trials[0], test[0], out["evaluation"])
    out["plan"] = Path(novel_motion(ms, work)["bvh"]).with_suffix(".rrd")
    out["cli_plan"] = record_cli_plan(work, ms)
    demo_nao_task(ms, work)
    out["nao"] = work / "nao_task.rrd"
    out["live"] = record_live_plans(work, ms)
    return out


def main() -> int:
    p = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    p.add_argument("--out", default=str(ROOT / "docs" / "img"), help="where the PNGs go")
    p.add_argument("--work", default=str(ROOT / "out" / "screenshots"), help="where the recordings go")
    p.add_argument("--styles", nargs="+", help="Bandai styles (default: all seven)")
    p.add_argument("--repetitions", type=int, default=5, help="seen-class recognition splits")
    p.add_argument("--only", nargs="+", help="shoot only these (analysis:data, evaluation, plan, nao, ...)")
    p.add_argument("--reuse", action="store_true", help="shoot the recordings already in --work")
    p.add_argument("--limit-s", type=float, default=900.0,
                   help="seconds to wait for each view to show the recording (the analysis needs long on a loaded "
                        "machine)")
    p.add_argument("--check", nargs="+", type=Path, metavar="PNG",
                   help="only check these captures; exit 2 if any shows the welcome page or loading screen")
    args = p.parse_args()
    if args.check:
        problems = [why for png in args.check if (why := capture_problem(png)) is not None]
        for why in problems:
            print(f"error: {why}", file=sys.stderr)
        return 2 if problems else 0
    try:
        return shoot_all(args)
    except CaptureError as exc:
        print(f"error: {exc}", file=sys.stderr)
        return 2


def shoot_all(args: argparse.Namespace) -> int:
    """Record (or reuse) the recordings and shoot each view; raises CaptureError on a capture that never showed
    the recording."""
    work, out = Path(args.work), Path(args.out)
    if args.reuse:
        found = {"analysis": [work / "analysis.rrd"], "waves": [work / "waves.rrd"], "nao": [work / "nao_task.rrd"],
                 "evaluation": sorted(work.glob("evaluation_*.rrd")), "plan": sorted(work.glob("novel_*.rrd")),
                 "cli_plan": [work / "cli_plan.rrd"], "live": [work / "live_plans.rrd"]}
        files = {name: paths[0] for name, paths in found.items() if paths and paths[0].exists()}
        for prefix in ("analysis", "waves"):
            if prefix in files:
                files |= {f"{prefix}:{r.stem.removeprefix(prefix + '_').replace('_', ' ')}": r
                          for r in work.glob(f"{prefix}_*.rbl")}
    else:
        only_analysis = bool(args.only) and all(name.startswith(("analysis", "waves")) for name in args.only)
        files = record_everything(work, args.styles, args.repetitions, plans=not only_analysis)
    shots = {name: [files[name.split(":")[0]], rbl] for name, rbl in files.items() if ":" in name}
    shots |= {name: [files[name]] for name in ("evaluation", "plan", "cli_plan", "nao", "live") if name in files}
    failed = []
    for name, inputs in shots.items():
        if args.only and name not in args.only:
            continue
        try:
            shoot(inputs, out / f"rerun_{name.replace(':', '_').replace(' ', '_')}.png", limit_s=args.limit_s)
        except CaptureError as exc:  # the other views are still worth shooting; the run fails at the end
            print(f"error: {exc}", file=sys.stderr, flush=True)
            failed.append(name)
    if failed:
        raise CaptureError(f"{len(failed)} view(s) never showed the recording: {', '.join(failed)}")
    return 0


if __name__ == "__main__":
    sys.exit(main())
