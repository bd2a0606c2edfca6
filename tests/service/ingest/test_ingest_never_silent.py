"""No ingest message fails silently: every failure is published on ``fpca/v1/events/errors/{dataset}/{trial}``
(the wire's error body: code, message, field) and stops that trial as ``incomplete`` with the reason.

Against a real ``fpca serve`` (default message size limit): a frame value of 10^400 (a whole number no float64
holds) and a ``values`` array nested 50,000 deep, each sent in the middle of a trial that then sends its end. In
process: a failure nobody foresaw (a bug, a failing store) while a message is handled is a 500 error event, and the
trial stops all the same. A message on a key that names no one trial (a wildcard) is dropped and logged: no
traceback, no error event on a wildcard key (which every trial's subscribers would receive).
"""

from __future__ import annotations

import json
from collections.abc import Iterator
from pathlib import Path
from typing import Any

import pytest

from service.core.service import build_service
from service.settings import Settings
from service.zenoh.ingest import EXPIRE_INTERVAL_S, FLUSH_INTERVAL_S, idle_wait
from service.zenoh.streams import TrialStreams
from tests.support.ingest_rig import Rig
from tests.support.service_process import ServiceProcess, http_json, start

GLOVE = {"dof_names": [f"s{i}" for i in range(3)], "units": ["rad"] * 3, "frame_rate": 100.0}
HUGE = b'{"seq": 1, "values": [1' + b"0" * 400 + b', 0.5, 0.25]}'  # 10^400
DEEP = b'{"seq": 1, "values": ' + b"[" * 50_000 + b"]" * 50_000 + b"}"


@pytest.fixture(scope="module")
def served(tmp_path_factory: pytest.TempPathFactory) -> Iterator[ServiceProcess]:
    svc = start(tmp_path_factory.mktemp("fpca-home"), None, {"FPCA_BUILD_DEFAULT": "false"})
    try:
        yield svc
    finally:
        svc.stop()


def stream_with(rig: Rig, trial: str, bad: bytes) -> tuple[dict[str, Any], dict[str, Any]]:
    """A trial of one good frame, the ``bad`` message, then its end: (the error event, the trial event)."""
    rig.send(trial, {"start": GLOVE})
    rig.send(trial, {"seq": 0, "values": [0.1, 0.2, 0.3]})
    rig.send(trial, bad)
    rig.send(trial, {"end": True})
    return rig.next("errors", trial), rig.next("trials", trial)


def test_a_value_of_ten_to_the_400_is_reported_and_stops_the_trial(served: ServiceProcess, rig: Rig) -> None:
    logged = len(served.log())
    error, ended = stream_with(rig, "huge", HUGE)
    assert (error["code"], error["field"], error["trial"]) == ("invalid_request", "values[0]", "huge"), error
    assert "frame seq 1" in error["message"] and "float64" in error["message"]
    assert ended["state"] == "incomplete" and ended["n_frames"] == 1 and ended["reason"] == error["message"]
    status, doc = http_json(f"{served.base_url}/v1/datasets/{rig.dataset}/trials/huge")
    assert status == 200 and doc["state"] == "incomplete" and doc["reason"] == error["message"]
    assert rig.next("errors", "huge")["code"] == "conflict"  # the end came after the trial stopped: said once
    assert "message failed" not in served.log()[logged:]  # handled, not only logged


def test_values_nested_50000_deep_are_reported_and_stop_the_trial(served: ServiceProcess, rig: Rig) -> None:
    logged = len(served.log())
    error, ended = stream_with(rig, "deep", DEEP)
    assert (error["code"], error["trial"], error["dataset"]) == ("malformed_json", "deep", rig.dataset), error
    assert "nested too deeply" in error["message"] and "field" not in error  # no part of it parsed to name
    assert ended["state"] == "incomplete" and ended["n_frames"] == 1 and ended["reason"] == error["message"]
    rig.send("after", {"start": GLOVE})  # the node goes on
    rig.send("after", {"seq": 0, "values": [[0.1, 0.2, 0.3], [0.4, 0.5, 0.6]]})
    rig.send("after", {"end": True})
    assert rig.next("trials", "after")["state"] == "complete"
    new = served.log()[logged:]
    assert "message failed" not in new and "Traceback" not in new


def test_a_message_on_a_wildcard_key_is_dropped_without_a_traceback_or_an_event(served: ServiceProcess,
                                                                                rig: Rig) -> None:
    logged = len(served.log())
    start = json.dumps({"start": GLOVE}).encode()
    for key in ("fpca/v1/ingest/**", f"fpca/v1/ingest/{rig.dataset}/*", f"fpca/v1/ingest/{rig.dataset}/t$*"):
        rig.session.put(key, start)
    token = rig.session.liveliness().declare_token("fpca/v1/ingest/**")
    token.undeclare()
    rig.send("good", {"start": GLOVE})
    rig.send("good", {"seq": 0, "values": [0.1, 0.2, 0.3]})
    rig.send("good", {"end": True})
    assert rig.next("trials", "good")["state"] == "complete"  # after the wildcard puts, in order
    assert rig.backlog == [] and rig.events.empty()  # no event about "*" (nor any other)
    status, doc = http_json(f"{served.base_url}/v1/datasets/{rig.dataset}")
    assert status == 200 and [t["trial"] for t in doc["trials"]] == ["good"]
    new = served.log()[logged:]
    assert "Traceback" not in new and "callback error" not in new, new[-2000:]
    assert "not one trial's key" in new


def test_an_unforeseen_failure_is_a_500_error_event_and_stops_the_trial(tmp_path: Path,
                                                                         monkeypatch: pytest.MonkeyPatch) -> None:
    svc = build_service(Settings(home=tmp_path, rerun_live="none"), jobs_enabled=False, live_enabled=False)
    try:
        events: list[tuple[str, dict[str, Any]]] = []
        svc.ingest.add_sink(lambda key, payload: events.append((key, json.loads(payload))))
        streams = TrialStreams(svc.ingest, timeout_s=10, max_message_bytes=1_000_000)
        streams.message("ds", "t", json.dumps({"start": GLOVE}).encode(), False, 0.0)

        def broken(*_args: object) -> None:
            raise RuntimeError("a bug")

        monkeypatch.setattr(streams, "_frames", broken)
        streams.message("ds", "t", json.dumps({"seq": 0, "values": [1.0, 2.0, 3.0]}).encode(), False, 0.0)  # no raise
        errors = [body for key, body in events if key == "fpca/v1/events/errors/ds/t"]
        assert [e["code"] for e in errors] == ["internal"]
        assert "RuntimeError" in errors[0]["message"]
        trials = [body for key, body in events if key == "fpca/v1/events/trials/ds/t"]
        assert [(t["state"], t["reason"]) for t in trials] == [("incomplete", errors[0]["message"])]
        assert ("ds", "t") not in streams.open
    finally:
        svc.close()


def test_the_idle_ingest_worker_waits_only_until_its_next_flush_or_expiry_check() -> None:
    """Buffered frames are written within one flush interval of arriving, however long the worker was idle: it
    never sleeps past the earlier of its next flush and expiry check (monotonic clock values of a long uptime)."""
    now = 86_400.0 * 30
    assert idle_wait(now + FLUSH_INTERVAL_S, now + EXPIRE_INTERVAL_S, now) == pytest.approx(FLUSH_INTERVAL_S)
    assert idle_wait(now + 0.9, now + 0.2, now) == pytest.approx(0.2)
    assert idle_wait(now - 1.0, now + 0.2, now) == 0.0  # a flush overdue: no wait
