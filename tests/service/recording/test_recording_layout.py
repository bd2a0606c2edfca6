"""The recordings' drawing helpers frame what they draw: every legend entry and every labelled bar lies inside the
2D view made for it (a key cut at its last row or a chart missing its first bar was seen in captures), and the
class palette is Vega's category10 (matplotlib's tab10), the colours people know from their plots."""

from __future__ import annotations

from pathlib import Path
from typing import Any

import numpy as np
import pytest
import rerun.blueprint as rrb
from rerun.chunk import RrdReader

from service.recording.stream import (
    PALETTE,
    bars_view,
    finish,
    legend_view,
    log_labelled_bars,
    log_legend,
    make_recording,
)
from tests.service.recording.test_recording import static_column

# category10 (d3 / Vega; matplotlib's tab10), in its order with its grey moved last
CATEGORY10 = ["1f77b4", "ff7f0e", "2ca02c", "d62728", "9467bd", "8c564b", "e377c2", "bcbd22", "17becf", "7f7f7f"]


def test_the_class_palette_is_category10() -> None:
    assert [f"{r:02x}{g:02x}{b:02x}" for r, g, b in PALETTE] == CATEGORY10


def bounds(view: rrb.Spatial2DView) -> tuple[list[float], list[float]]:
    box_archetype: Any = view.properties["VisualBounds2D"]
    (box,) = box_archetype.range.as_arrow_array().to_pylist()
    return box["x_range"], box["y_range"]


def logged(tmp_path: Path, draw: object) -> object:
    rec = make_recording("fpca-layout-test", recording_id="layout")
    rec.set_log_time_enabled(False)
    rrd = tmp_path / "layout.rrd"
    rec.save(rrd)
    draw(rec)  # type: ignore[operator]
    finish(rec)
    return RrdReader(rrd).store().stream().collect()


@pytest.mark.parametrize(("n", "columns", "step_x"), [(1, 1, 2.0), (4, 1, 2.0), (7, 1, 2.0), (7, 4, 2.0),
                                                      (5, 5, 5.0), (9, 2, 3.0)])
def test_every_legend_entry_lies_inside_its_view(tmp_path: Path, n: int, columns: int, step_x: float) -> None:
    names = [f"entry {i}" for i in range(n)]
    store = logged(tmp_path, lambda rec: log_legend(rec, "/key", names, PALETTE[:n] if n <= 10 else PALETTE,
                                                    columns=columns, step_x=step_x))
    points = np.asarray(static_column(store, "/key", "Points2D:positions"))  # type: ignore[arg-type]
    assert points.shape == (n, 2)
    (x0, x1), (y0, y1) = bounds(legend_view("/key", n, columns=columns, step_x=step_x))
    assert (x0 < points[:, 0]).all() and (points[:, 0] < x1).all(), (points, x0, x1)
    assert (y0 < points[:, 1]).all() and (points[:, 1] < y1).all(), (points, y0, y1)  # labels sit under the dots
    assert np.isclose(points[:, 0].min() - x0, x1 - points[:, 0].max())  # centred


@pytest.mark.parametrize("values", [[0.5, 0.3, 0.15, 0.05], [0.48, 0.24, -0.36, 0.77], [-1.0, -0.2], [2.0]])
def test_every_labelled_bar_lies_inside_its_view(tmp_path: Path, values: list[float]) -> None:
    v = np.asarray(values)
    store = logged(tmp_path, lambda rec: log_labelled_bars(rec, "/bars", v, [f"dof {i}" for i in range(v.size)]))
    centres = np.asarray(static_column(store, "/bars", "Boxes2D:centers"))  # type: ignore[arg-type]
    half = np.asarray(static_column(store, "/bars", "Boxes2D:half_sizes"))  # type: ignore[arg-type]
    (x0, x1), (y0, y1) = bounds(bars_view("/bars", v.size, v, "bars"))
    assert (x0 < (centres - half)[:, 0]).all() and ((centres + half)[:, 0] < x1).all()
    assert (y0 < (centres - half)[:, 1]).all() and ((centres + half)[:, 1] < y1).all()
    assert np.allclose(np.sign(-centres[:, 1]), np.sign(v))  # up for positive values (2D views point y down)
