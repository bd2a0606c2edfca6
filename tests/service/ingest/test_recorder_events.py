"""The ingest recorder's events and its best-effort live view, in-process over a real store (no Zenoh, no
data): ``stored`` counts the frames of a trial stored so far (a stream's batches and a whole trial alike), a
removed sink hears nothing more (removing it twice is harmless), an error event carries the wire's error body
without empty fields, and a live view that fails loses no frame."""

from __future__ import annotations

import json
from collections.abc import Iterator
from pathlib import Path
from typing import Any

import numpy as np
import pytest

from service.core.errors import conflict
from service.core.service import Service, build_service
from service.settings import Settings

START = {"dof_names": ["a", "b", "c", "d"], "units": ["rad"] * 4, "frame_rate": 30.0}
FRAMES = np.linspace(0.0, 1.0, 40 * 4).reshape(40, 4)


@pytest.fixture
def service(tmp_path: Path) -> Iterator[Service]:
    s = build_service(Settings(home=tmp_path / "home"), jobs_enabled=False, live_enabled=False)
    try:
        yield s
    finally:
        s.close()


def listen(service: Service) -> tuple[list[tuple[str, dict[str, Any]]], Any]:
    heard: list[tuple[str, dict[str, Any]]] = []
    remove = service.ingest.add_sink(lambda key, payload: heard.append((key, json.loads(payload))))
    return heard, remove


def stored_counts(heard: list[tuple[str, dict[str, Any]]]) -> list[int]:
    return [doc["stored"] for key, doc in heard if "/events/ingest/" in key]


def test_stored_counts_the_frames_of_a_stream_so_far(service: Service) -> None:
    heard, _ = listen(service)
    t = service.ingest.begin("lab", "s1", START, check_token=False)
    service.ingest.store([(t, 0, FRAMES[:10])])
    service.ingest.store([(t, 10, FRAMES[10:25])])
    event = service.ingest.end(t, True, last=[(25, FRAMES[25:])])
    assert stored_counts(heard) == [10, 25, 40]
    assert event.n_frames == 40 and event.state == "complete"
    np.testing.assert_array_equal(service.ingest.frames_of(service.ingest.storage.trial("lab", "s1")), FRAMES)  # type: ignore[arg-type]


def test_a_whole_trial_is_one_batch_from_frame_zero(service: Service) -> None:
    heard, _ = listen(service)
    out = service.ingest.post_trial("lab", {"trial": "w1", "start": START, "frames": FRAMES.tolist()})
    assert out.n_frames == 40 and out.state == "complete"
    assert stored_counts(heard) == [40]


def test_a_removed_sink_hears_nothing_more(service: Service) -> None:
    heard, remove = listen(service)
    remove()
    remove()  # twice: harmless
    t = service.ingest.begin("lab", "s2", START, check_token=False)
    service.ingest.store([(t, 0, FRAMES[:5])])
    assert heard == []


def test_an_error_event_carries_the_error_body_without_empty_fields(service: Service) -> None:
    heard, _ = listen(service)
    service.ingest.error("lab", "s3", conflict("trial key lab/s3 was used before"))
    [(key, doc)] = heard
    assert key.endswith("/events/errors/lab/s3")
    assert doc == {"code": "conflict", "message": "trial key lab/s3 was used before", "dataset": "lab",
                   "trial": "s3"}


def test_a_failing_live_view_loses_no_frame(service: Service, monkeypatch: pytest.MonkeyPatch) -> None:
    def broken(*_args: object) -> None:
        raise RuntimeError("the viewer went away")

    monkeypatch.setattr(service.ingest._live, "send", broken)
    t = service.ingest.begin("lab", "s4", START, check_token=False)
    service.ingest.store([(t, 0, FRAMES[:12])])
    row = service.ingest.storage.trial("lab", "s4")
    assert row is not None and row.n_frames == 12
