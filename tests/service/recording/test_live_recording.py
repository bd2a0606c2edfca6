"""The live paths arrive at a viewer-side process: an analysis streamed by ``fpca analyze --rerun rerun+http://...``
and a plan made through the service with ``"record": true`` (watched on the service's live stream).

The receiving side is the ``rerun`` binary of rerun-sdk, which saves what it receives (``--save``): as a gRPC
server the CLI streams to (``--serve-grpc``), and as a client of the service's gRPC server (``rerun URL``). The
test reads the saved stream back with ``RrdReader`` (a stream still being written has no footer: ``stream()``).
"""

from __future__ import annotations

import contextlib
import os
import re
import signal
import subprocess
import sys
import warnings
from collections.abc import Iterator
from pathlib import Path

import datafusion  # noqa: F401,E402  (rerun-sdk[catalog]: RrdReader reads the .rrd back)
import httpx
import numpy as np
import pytest
import rerun as rr  # noqa: E402
from rerun.chunk import ChunkStore, RrdReader  # noqa: E402

from fpca.kernel_set import KernelSet  # noqa: E402
from fpca.preprocess import length_normalise  # noqa: E402
from tests.service.recording.test_recording import frame_series  # noqa: E402
from tests.support.paths import PROJECT_ROOT
from tests.support.service_process import ServiceProcess, free_port, wait_until  # noqa: E402


@contextlib.contextmanager
def receiver(args: list[str], saved: Path, home: Path) -> Iterator[subprocess.Popen[bytes]]:
    """``rerun ARGS --save SAVED`` in its own process group (stopped at the end), on loopback only."""
    env = {**os.environ, "XDG_CONFIG_HOME": str(home / "config"), "XDG_DATA_HOME": str(home / "data")}
    log = open(home / "receiver.log", "wb")  # noqa: SIM115 - closed below
    proc = subprocess.Popen([sys.executable, "-m", "rerun_cli", *args, "--save", str(saved)], env=env,
                            stdout=log, stderr=subprocess.STDOUT, start_new_session=True)
    try:
        yield proc
    finally:
        with contextlib.suppress(ProcessLookupError):
            os.killpg(proc.pid, signal.SIGKILL)
        proc.wait(10)
        log.close()


def received(saved: Path) -> ChunkStore:
    with warnings.catch_warnings():
        warnings.simplefilter("ignore")  # "no footer": the receiver is still writing
        return RrdReader(saved).stream().collect()


def entity_arrived(saved: Path, entity: str) -> ChunkStore | None:
    if not saved.exists() or saved.stat().st_size == 0:
        return None
    store = received(saved)
    return store if entity in store.schema().entity_paths() else None


def test_analysis_streamed_with_rerun_url_arrives_at_the_viewer(data_root: Path, tmp_path: Path) -> None:
    port = free_port()
    saved = tmp_path / "received.rrd"
    url = f"rerun+http://127.0.0.1:{port}/proxy"
    with receiver(["--serve-grpc", "--bind", "127.0.0.1", "--port", str(port)], saved, tmp_path):
        wait_until(lambda: "Listening" in (tmp_path / "receiver.log").read_text(errors="replace"), 60,
                   message="the receiving viewer listens")
        env = {**os.environ, "FPCA_DATA": str(data_root)}
        done = subprocess.run([sys.executable, "-m", "service.cli", "analyze", "bandai", "--styles", "elderly",
                               "--no-recognition", "--n-harmonics", "6", "--out", str(tmp_path / "kernels"),
                               "--rerun", url], cwd=PROJECT_ROOT, env=env, capture_output=True, text=True,
                              timeout=600)
        assert done.returncode == 0, done.stderr
        assert f"streamed to {url}" in done.stderr
        entity = "/analysis/fpca/pooled/posture_0/harmonic_0"
        store = wait_until(lambda: entity_arrived(saved, "/analysis/recognition"), 60,
                           message="the analysis arrives")
    assert {entity, "/analysis/data/normalised/elderly", "/analysis/data/raw/elderly", "/analysis/clusters/by_class",
            "/analysis/pca/variance"} <= set(store.schema().entity_paths())
    kernel_set = KernelSet.load(tmp_path / "kernels")  # what the same run wrote with --out
    pooled = kernel_set["*"]
    grid = np.linspace(0.0, 1.0, int(kernel_set.info["parameters"]["n_frames"]))
    mean = pooled.posture_curves(np.zeros((pooled.n_postures, pooled.n_harmonics)), grid)[:, 0]
    np.testing.assert_allclose(frame_series(store, entity)[:, 0], mean, rtol=0, atol=1e-9)


def live_plan_entities(store: ChunkStore) -> list[str]:
    """The live plans' entity roots (``/plan/<title>``) in the order of their numbers."""
    roots = {p.removesuffix("/legend") for p in store.schema().entity_paths()
             if p.startswith("/plan/") and p.endswith("/legend")}  # every plan has one legend
    return sorted(roots, key=lambda r: int(re.search(r"#(\d+)", r).group(1)))  # type: ignore[union-attr]


def plans_logged(saved: Path, n: int) -> ChunkStore | None:
    store = entity_arrived(saved, "/plans")
    if store is None:
        return None
    rows = store.reader(index="plan", contents="/plans").to_pandas()
    return store if len(rows) >= n and len(live_plan_entities(store)) >= n else None


def test_recorded_plans_made_through_the_service_arrive_on_its_live_stream_titled_with_baselines_and_a_history(
        served_kernel_set: ServiceProcess, data_root: Path, tmp_path: Path) -> None:
    from fpca.datasets.bandai import load_bandai

    svc = served_kernel_set
    saved = tmp_path / "live.rrd"
    n = 75
    trial = length_normalise(load_bandai(data_root, styles=["normal"])[0], n).data
    frames = (0, n // 2, n - 1)
    task = {"class": "normal", "n_frames": n, "frame_rate": 30.0, "record": True,
            "constraints": [{"kind": "position", "frame": f, "values": trial[f].tolist(), "name": name}
                            for f, name in zip(frames, ("start", "top", "end"), strict=True)]}
    with receiver([svc.live_url, "--bind", "127.0.0.1", "--port", str(free_port())], saved, tmp_path):
        plans = []
        for _ in range(3):
            r = httpx.post(f"{svc.base_url}/v1/kernel-sets/default/versions/latest/plan", json=task, timeout=120)
            assert r.status_code == 200, r.text
            plans.append(r.json())
            assert plans[-1]["recording"].startswith("/v1/recordings/")  # the stored blob stays
        store = wait_until(lambda: plans_logged(saved, 3), 60, message="three plans arrive on the live stream")
    roots = live_plan_entities(store)
    assert len(roots) == 3, "each plan keeps its own entity: a history, not a replacement"
    titles = [rr.escape_entity_path_part(f"#{i} default@1/normal") for i in (1, 2, 3)]
    for root, title in zip(roots, titles, strict=True):  # numbered, kernel set @ version / class, then the time
        assert root.startswith(f"/plan/{title}\\ ") and root.endswith("\\ UTC")
    log = store.reader(index="plan", contents="/plans").to_pandas().sort_values("plan")
    assert log["plan"].tolist() == [1, 2, 3]
    texts = [v[0] for v in log["/plans:TextLog:text"]]
    assert all(t.startswith(f"#{i} default@1/normal ") for i, t in zip((1, 2, 3), texts, strict=True))
    base, plan, dof = roots[-1], plans[-1], plans[-1]["dof_names"]
    trajectory, velocities = np.array(plan["trajectory"]), np.array(plan["velocities"])
    for j, name in enumerate(dof):
        np.testing.assert_allclose(frame_series(store, f"{base}/position/{name}/plan")[:, 0], trajectory[:, j],
                                   rtol=0, atol=1e-9)
        np.testing.assert_allclose(frame_series(store, f"{base}/velocity/{name}/plan")[:, 0], velocities[:, j],
                                   rtol=0, atol=1e-9)
        for method in ("quintic", "promp", "mean"):  # the plan beside its baselines
            assert frame_series(store, f"{base}/position/{name}/{method}").shape == (n, 1)
    quintic = frame_series(store, f"{base}/position/{dof[0]}/quintic")[:, 0]
    np.testing.assert_allclose(quintic[list(frames)], trial[list(frames), 0], rtol=0, atol=1e-9)


def test_rerun_option_takes_a_file_or_a_live_viewer_url() -> None:
    from fpca.errors import InputError
    from service.cli.options import recording_target

    assert recording_target(None, False) is None
    to_file = recording_target("out/a.rrd", False)
    assert to_file is not None and to_file.path == Path("out/a.rrd") and to_file.url is None
    live = recording_target("rerun+http://127.0.0.1:9876/proxy", True)
    assert live is not None and live.url == "rerun+http://127.0.0.1:9876/proxy" and live.path is None and live.spawn
    with pytest.raises(InputError, match="ends in /proxy"):
        recording_target("rerun+http://127.0.0.1:9876", False)


def test_fpca_view_serves_the_web_viewer_on_loopback_only(tmp_path: Path) -> None:
    from service.cli import build_parser
    from service.cli.view import ViewOptions

    rrd = tmp_path / "a.rrd"
    rrd.write_bytes(b"")
    opts = ViewOptions.from_args(build_parser().parse_args(["view", str(rrd), "--port", "9111", "--web-port", "9222"]))
    cmd = opts.command()
    assert cmd[cmd.index("--bind") + 1] == "127.0.0.1" and str(rrd) in cmd and "--serve-web" in cmd
    assert opts.page() == "http://127.0.0.1:9222/?url=rerun%2Bhttp%3A%2F%2F127.0.0.1%3A9111%2Fproxy"
    live = ViewOptions.from_args(build_parser().parse_args(["view", "rerun+http://127.0.0.1:9877/proxy"]))
    assert "--port" not in live.command()  # a live source: only the web viewer is served, pointed at it
    assert live.page().endswith("url=rerun%2Bhttp%3A%2F%2F127.0.0.1%3A9877%2Fproxy")


def test_plan_remote_with_rerun_is_refused_with_the_way_to_record(tmp_path: Path) -> None:
    done = subprocess.run([sys.executable, "-m", "service.cli", "plan", "default", "--remote", "http://127.0.0.1:9",
                           "--n-frames", "10", "--start", "0,0,0,0", "--end", "0,0,0,0",
                           "--rerun", str(tmp_path / "p.rrd")], cwd=PROJECT_ROOT, capture_output=True, text=True,
                          timeout=120)
    assert done.returncode == 2 and '"record": true' in done.stderr


def test_fpca_view_stops_the_viewers_process_group_on_ctrl_c_and_leaves_an_ended_one_alone(
        monkeypatch: pytest.MonkeyPatch) -> None:
    """Ctrl-C ends the viewer it started (SIGTERM to its process group: no orphan left serving); a viewer that ended
    by itself gives its exit status and nothing is signalled."""
    from service.cli.view import ViewOptions, run

    popen = subprocess.Popen  # service.cli.view's subprocess is this module: patched below for the test's duration
    started: list[subprocess.Popen[bytes]] = []

    class InterruptedWait(subprocess.Popen[bytes]):
        def wait(self, timeout: float | None = None) -> int:
            if timeout is not None:  # run's own wait for the stopped viewer
                return int(super().wait(timeout))
            started.append(self)
            raise KeyboardInterrupt  # Ctrl-C while run waits for the viewer

    monkeypatch.setattr(ViewOptions, "command", lambda self: [sys.executable, "-c", "import time; time.sleep(60)"])
    monkeypatch.setattr("service.cli.view.subprocess.Popen", InterruptedWait)
    assert run(ViewOptions()) == 130
    assert popen.wait(started[0], timeout=30) == -signal.SIGTERM

    killed: list[int] = []
    monkeypatch.setattr("service.cli.view.os.killpg", lambda pid, sig: killed.append(pid))
    monkeypatch.setattr(ViewOptions, "command", lambda self: [sys.executable, "-c", "raise SystemExit(3)"])
    monkeypatch.setattr("service.cli.view.subprocess.Popen", popen)
    assert run(ViewOptions()) == 3 and killed == []


def test_fpca_view_tells_where_to_stream_only_when_it_serves_no_recording(
        monkeypatch: pytest.MonkeyPatch, capsys: pytest.CaptureFixture[str], tmp_path: Path) -> None:
    """Without a source the viewer waits for SDKs, and ``fpca view`` prints the ``--rerun`` URL to stream to (its
    gRPC port); showing a file or a live stream, it prints the page only."""
    from service.cli.view import ViewOptions, run

    monkeypatch.setattr(ViewOptions, "command", lambda self: [sys.executable, "-c", "raise SystemExit(0)"])
    assert run(ViewOptions(port=9111, web_port=9222)) == 0
    waiting = capsys.readouterr().out
    assert "  stream to it with --rerun rerun+http://127.0.0.1:9111/proxy\n" in waiting
    assert waiting.startswith("Rerun web viewer: open http://127.0.0.1:9222")
    rrd = tmp_path / "plan.rrd"
    rrd.write_bytes(b"")
    for source in (str(rrd), "rerun+http://127.0.0.1:9877/proxy"):
        assert run(ViewOptions(source=source, port=9111, web_port=9222)) == 0
        shown = capsys.readouterr().out
        assert "stream to it" not in shown and "(Ctrl-C stops it)" in shown
