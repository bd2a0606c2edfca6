"""Where a recording goes and how curves go into it: streams, sinks, bulk curves, labelled bars, legends.

Every recording kind (:mod:`.analysis`, :mod:`.plans`) logs through these helpers so the three timelines mean
the same everywhere: ``frame`` (the frame index), ``phase`` (normalised time, 0 at the first frame and 1 at
the last) and ``t`` (seconds from the first frame, when the frame rate is known).
"""

from __future__ import annotations

import itertools
from collections.abc import Callable, Sequence
from dataclasses import dataclass
from pathlib import Path

import numpy as np
import rerun as rr
import rerun.blueprint as rrb

from fpca.arrays import FloatArray
from fpca.errors import InputError

FRAME = "frame"
PHASE = "phase"
TIME = "t"
LIVE_SCHEMES = ("rerun://", "rerun+http://", "rerun+https://")
SPAWN_URL = "rerun+http://127.0.0.1:9876/proxy"  # where ``rerun`` spawned by ``--spawn`` listens

Colour = tuple[int, int, int]
# Tableau 10: ten hues people tell apart on the viewer's dark background (grey stays for the recording).
PALETTE: tuple[Colour, ...] = ((31, 119, 180), (255, 127, 14), (44, 160, 44), (214, 39, 40), (148, 103, 189),
                               (140, 86, 75), (227, 119, 194), (188, 189, 34), (23, 190, 207), (127, 127, 127))
GREY: Colour = (128, 128, 128)  # readable on the viewer's light and dark themes
BLACK: Colour = (0, 0, 0)  # the recorded motion: thick black on the viewer's (light) plot background
# One colour per method, the same in every recording (evaluation, CLI and demo plans, live plans); the recorded
# motion is thick black. Chosen apart in hue and dark enough on white (no olive, no light grey; ProMP magenta, not
# a gold beside map's orange).
METHOD_COLOURS: dict[str, Colour] = {
    "plan": (31, 119, 180), "optimal": (31, 119, 180), "map": (255, 127, 14), "mix": (44, 160, 44),
    "warp": (148, 103, 189), "warp_timed": (0, 139, 139), "quintic": (214, 39, 40), "cubic": (227, 119, 194),
    "linear": (140, 86, 75), "mean": (110, 110, 110), "promp": (204, 0, 204), "velocity": (31, 119, 180),
    "real": BLACK}
REAL_WIDTH, PLAN_WIDTH, OTHER_WIDTH = 4.0, 3.0, 1.5  # px: recorded, the plan shown first, the rest
LEGEND_STEP_X, LEGEND_STEP_Y = 2.0, 1.0  # legend entries apart, in the legend view's units
BAR_STEP = 3.5  # bar centres apart, in bar widths (1.0): room for the labels under them (2.5 overlapped at 4 DOF)


def colour(index: int) -> Colour:
    return PALETTE[index % len(PALETTE)]


def method_colours(methods: Sequence[str]) -> dict[str, Colour]:
    """Each method's colour (:data:`METHOD_COLOURS`); methods without one take palette hues no listed method
    among ``methods`` uses."""
    taken = {METHOD_COLOURS[m] for m in methods if m in METHOD_COLOURS}
    spare = itertools.cycle([c for c in PALETTE[:9] if c not in taken] or PALETTE[:9])
    return {m: METHOD_COLOURS[m] if m in METHOD_COLOURS else next(spare) for m in methods}


def make_recording(application_id: str, recording_id: str | None = None) -> rr.RecordingStream:
    """A recording stream of its own (never the global one), so concurrent jobs cannot mix their data."""
    return rr.RecordingStream(application_id, recording_id=recording_id)


@dataclass(frozen=True)
class RecordingTarget:
    """Where the CLI sends a recording: a file, a live viewer's gRPC URL (``rerun+http://HOST:PORT/proxy``),
    and/or a viewer it spawns."""

    path: Path | None = None
    url: str | None = None
    spawn: bool = False

    @classmethod
    def parse(cls, where: str | Path | None, spawn: bool = False) -> RecordingTarget | None:
        """``--rerun PATH|URL`` and ``--spawn`` as a target; None when neither asks for a recording."""
        if where is None and not spawn:
            return None
        text = None if where is None else str(where)
        if text is not None and text.startswith(LIVE_SCHEMES):
            if not text.rstrip("/").endswith("/proxy"):
                raise InputError(f"{text!r}: a live viewer's URL ends in /proxy (rerun+http://HOST:PORT/proxy)",
                                 field="rerun")
            return cls(url=text, spawn=spawn)
        return cls(path=None if text is None else Path(text), spawn=spawn)

    def describe(self) -> str:
        parts = [str(p) for p in (self.path, self.url) if p is not None] + (["a spawned viewer"] if self.spawn else [])
        return " and ".join(parts)


def open_target(target: RecordingTarget, application_id: str, blueprint: rrb.Blueprint,
                recording_id: str | None = None) -> rr.RecordingStream:
    """A new stream writing to every destination of ``target``, ``blueprint`` as its default layout."""
    rec = make_recording(application_id, recording_id)
    sinks: list[rr.FileSink | rr.GrpcSink] = []
    if target.path is not None:
        sinks.append(rr.FileSink(str(target.path)))
    if target.url is not None:
        sinks.append(rr.GrpcSink(target.url))
    if target.spawn:
        rec.spawn(connect=False, hide_welcome_screen=True)
        sinks.append(rr.GrpcSink(SPAWN_URL))
    rec.set_sinks(*sinks, default_blueprint=blueprint)
    return rec


def record_to(target: RecordingTarget, application_id: str, blueprint: rrb.Blueprint,
              write: Callable[[rr.RecordingStream], object]) -> None:
    """Open a stream on ``target``, let ``write`` log into it, and finish it (files closed, live data flushed)."""
    rec = open_target(target, application_id, blueprint)
    try:
        write(rec)
    finally:
        finish(rec)


def open_stream(blueprint: rrb.Blueprint, caller: str, path: str | Path | None, rec: rr.RecordingStream | None,
                application_id: str, recording_id: str | None = None) -> tuple[rr.RecordingStream, Path | None]:
    """The stream to log into, writing to ``path`` if given, with ``blueprint`` as its default layout."""
    if path is None and rec is None:
        raise InputError(f"{caller} needs a file path or a recording stream to log into", field="path")
    stream = rec if rec is not None else make_recording(application_id, recording_id)
    target = Path(path) if path is not None else None
    if target is not None:
        stream.save(target, default_blueprint=blueprint)
    else:
        stream.send_blueprint(blueprint, make_active=False, make_default=True)
    return stream, target


def close_stream(stream: rr.RecordingStream, target: Path | None) -> Path | None:
    """Finish the file, if there is one; a caller's own stream without a file is left open."""
    if target is None:
        return None
    finish(stream)
    return target


def finish(stream: rr.RecordingStream) -> None:
    """Flush and close every sink (closing a file sink writes the footer RrdReader.store() needs)."""
    stream.flush()
    stream.disconnect()


def stream_bytes(application_id: str, blueprint: rrb.Blueprint, write: Callable[[rr.RecordingStream], object]
                 ) -> bytes:
    """The bytes of a finished ``.rrd`` (``blueprint`` its default layout) that ``write(stream)`` logs, encoded in
    memory: no file, so a full disk cannot stop the encoder half-way (Rerun's file writer, stopped by EFBIG, left
    the next flush waiting forever: a plan asked with ``record: true`` never answered)."""
    rec = make_recording(application_id)
    binary = rr.binary_stream(rec)
    rec.send_blueprint(blueprint, make_active=False, make_default=True)
    write(rec)
    rec.flush()
    data = binary.read(flush=True) or b""
    rec.disconnect()
    return data + (binary.read(flush=True) or b"")


def send_curves(rec: rr.RecordingStream, entity: str, values: FloatArray, names: Sequence[str],
                colours: Sequence[Colour] | None = None, frame_rate: float | None = None,
                widths: Sequence[float] | None = None) -> None:
    """Curves ``values`` (n_frames, n_series) as one wide entity in bulk on ``frame`` and ``phase``, and on ``t``
    (seconds) when ``frame_rate`` (Hz) is given. Names, colours and widths are logged once, static."""
    n_frames, n_series = values.shape
    rec.log(entity, rr.SeriesLines(names=list(names), colors=None if colours is None else list(colours),
                                   widths=None if widths is None else list(widths)), static=True)
    rec.send_columns(entity, indexes=time_columns(np.arange(n_frames), n_frames, frame_rate),
                     columns=rr.Scalars.columns(scalars=np.ascontiguousarray(values, dtype=np.float64).reshape(-1))
                     .partition([n_series] * n_frames))


def send_markers(rec: rr.RecordingStream, entity: str, frames: Sequence[int], values: Sequence[float],
                 n_frames: int, name: str, marker_colour: Colour, frame_rate: float | None = None) -> None:
    """Points (one series) at ``frames``: constraint targets drawn on top of the curves."""
    rec.log(entity, rr.SeriesPoints(names=[name], colors=[marker_colour], markers=["Circle"], marker_sizes=[5.0]),
            static=True)
    rec.send_columns(entity, indexes=time_columns(np.asarray(frames), n_frames, frame_rate),
                     columns=rr.Scalars.columns(scalars=np.asarray(values, dtype=np.float64)))


def time_columns(frames: Sequence[int] | np.ndarray, n_frames: int,
                 frame_rate: float | None = None) -> list[rr.TimeColumn]:
    """``frame``, ``phase`` (frame / (n_frames - 1)) and, with a frame rate, ``t`` in seconds."""
    frames = np.asarray(frames)
    out = [rr.TimeColumn(FRAME, sequence=frames),
           rr.TimeColumn(PHASE, duration=frames / max(n_frames - 1, 1))]
    if frame_rate is not None:
        out.append(rr.TimeColumn(TIME, duration=frames / frame_rate))
    return out


def log_legend(rec: rr.RecordingStream, entity: str, names: Sequence[str], colours: Sequence[Colour],
               columns: int = 1, step_x: float = LEGEND_STEP_X) -> None:
    """A legend drawn as coloured, labelled dots in ``columns`` columns ``step_x`` apart (for a small 2D view beside
    the plots; a wide, short key row needs a larger step): the plots themselves keep no legend, so nothing covers
    the curves."""
    n = len(names)
    i = np.arange(n)
    positions = np.column_stack([step_x * (i % columns), LEGEND_STEP_Y * (i // columns)]).astype(np.float64)
    rec.log(entity, rr.Points2D(positions, radii=0.12, colors=list(colours), labels=list(names), show_labels=True),
            static=True)


def legend_view(entity: str, n: int, name: str = "legend", columns: int = 1,
                step_x: float = LEGEND_STEP_X) -> rrb.Spatial2DView:
    """The 2D view framing :func:`log_legend`'s grid (labels are centred under their dots; the same ``step_x``)."""
    rows = -(-n // columns)
    return rrb.Spatial2DView(origin=entity, name=name, visual_bounds=rrb.VisualBounds2D(
        x_range=[-step_x * 0.6, step_x * (columns - 0.4)],
        y_range=[-0.4 * LEGEND_STEP_Y, LEGEND_STEP_Y * (rows - 0.2)]))


def log_labelled_bars(rec: rr.RecordingStream, entity: str, values: FloatArray, labels: Sequence[str],
                      value_format: str = "{:.3f}", colours: Sequence[Colour] | None = None) -> None:
    """A bar chart whose bars carry category names (``rr.BarChart`` has a numeric axis only): boxes in a 2D
    view, up for positive values, each labelled ``name: value``, filled (``{entity}/fill``: one thick line per
    bar) above a zero line (``{entity}/zero``). Also logs ``rr.BarChart`` (the values) on ``{entity}/values``
    for readers of the file."""
    values = np.asarray(values, dtype=np.float64)
    n = values.size
    heights = values * _bar_scale(values, n)
    centres = np.column_stack([BAR_STEP * np.arange(n, dtype=np.float64), -heights / 2])  # 2D views point y down
    half = np.column_stack([np.full(n, 0.5), np.maximum(np.abs(heights) / 2, 1e-3)])
    text = [f"{lab.replace('_', ' ')}: {value_format.format(v)}" for lab, v in zip(labels, values, strict=True)]
    tints = list(colours or [colour(0)] * n)
    rec.log(entity, rr.Boxes2D(centers=centres, half_sizes=half, colors=tints, labels=text, show_labels=True),
            static=True)
    x = BAR_STEP * np.arange(n, dtype=np.float64)
    rec.log(f"{entity}/fill", rr.LineStrips2D([[[xi, 0.0], [xi, -hi]] for xi, hi in zip(x, heights, strict=True)],
                                              radii=0.5, colors=tints), static=True)
    rec.log(f"{entity}/zero", rr.LineStrips2D([[[-0.8, 0.0], [BAR_STEP * (n - 1) + 0.8, 0.0]]], radii=0.04,
                                              colors=[BLACK]), static=True)
    rec.log(f"{entity}/values", rr.BarChart(values), static=True)


def _bar_scale(values: FloatArray, n: int) -> float:
    """Bar height per unit of value: the tallest bar 0.3 x the chart's width, so the chart is wider than tall and
    fills a view's width (at 0.6 it was letterboxed to half a view and the labels under the bars overlapped)."""
    return 0.3 * n * BAR_STEP / max(float(np.abs(values).max()), 1e-12)


def bars_view(entity: str, n: int, values: FloatArray, name: str) -> rrb.Spatial2DView:
    """The 2D view that frames :func:`log_labelled_bars`' chart."""
    values = np.asarray(values, dtype=np.float64)
    scale = _bar_scale(values, n)
    top, bottom = float(-max(values.max(), 0.0) * scale), float(-min(values.min(), 0.0) * scale)
    pad = 0.2 * n * BAR_STEP  # room for the labels, most of it below (labels sit under their boxes)
    bounds = rrb.VisualBounds2D(x_range=[-0.8 * BAR_STEP, BAR_STEP * (n - 0.2)], y_range=[top - 0.5 * pad,
                                                                                          bottom + 1.8 * pad])
    return rrb.Spatial2DView(origin=entity, contents=["$origin", "$origin/fill", "$origin/zero"], name=name,
                             visual_bounds=bounds)
