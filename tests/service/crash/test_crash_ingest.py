"""Ingest, interrupted at every write: a frame batch's transaction, a trial's end (its last frames and its state
in one transaction), the seal.

After the restart (the recorder ends every trial left ``receiving`` as ``incomplete``) each trial holds exactly
the frames of the transactions that committed, in order, and its ``n_frames`` says so; only ended trials read
``complete``; a dataset is sealed with the digest of its complete trials or not at all. The digest is computed
here from the frames and the start documents, as documented."""

from __future__ import annotations

import hashlib
import json
from pathlib import Path

import numpy as np
import pytest

from fpca.datasets.bandai import list_bandai
from fpca.io.arm import read_arm_trial
from tests.service.crash.conftest import restarted, write
from tests.service.crash.writers import INGEST_DATASET, T1_BATCHES, ingest_start


@pytest.fixture(scope="module")
def frames_file(tmp_path_factory: pytest.TempPathFactory, data_root: Path) -> Path:
    """A real raise's arm frames (n, 4) rad: t1 takes the first 40, t2 the rest."""
    data = read_arm_trial(str(list_bandai(data_root, styles=["normal"])[0].path), label="normal").data
    assert len(data) > T1_BATCHES[-1] + 5
    path = tmp_path_factory.mktemp("ingest") / "frames.npy"
    np.save(path, data)
    return path


def sealed_digest(frames: np.ndarray) -> str:
    """The documented digest of the dataset once sealed: SHA-256 over [trial, SHA-256 of its sorted-keys start
    document then its frames as little-endian float64] of its complete trials (only t1), in name order."""
    h = hashlib.sha256(json.dumps(ingest_start(frames.shape[1]), sort_keys=True).encode())
    h.update(np.ascontiguousarray(frames[:T1_BATCHES[-1]], dtype="<f8").tobytes())
    return hashlib.sha256(json.dumps([["t1", h.hexdigest()]]).encode()).hexdigest()


def served(home: Path) -> dict[str, tuple[str, np.ndarray]]:
    """{trial: (state, frames)} of the ingest dataset as the restarted service serves it."""
    with restarted(home) as service:
        out = service.ingest.dataset_out(INGEST_DATASET)
        if out is None:
            return {}
        result: dict[str, tuple[str, np.ndarray]] = {}
        for t in out.trials:
            frames = service.ingest.frames_of(service.ingest.storage.trial(INGEST_DATASET, t.trial))  # type: ignore[arg-type]
            assert t.n_frames == len(frames)  # the count and the frames committed together
            result[t.trial] = (t.state, frames)
        return result


# point -> frames of t1 kept, t1's state, frames of t2 kept (None: t2 never begun; -1: all it was sent)
CASES = {
    "ingest.batch": (0, "incomplete", None),  # t1's first batch rolled back
    "ingest.batch#2": (12, "incomplete", None),  # the second rolled back, the first kept
    "ingest.end": (25, "incomplete", None),  # the end's last frames and 'complete' rolled back together
    "ingest.batch#3": (40, "complete", 0),  # t2's batch rolled back
    "ingest.end#2": (40, "complete", -1),  # t2's end (incomplete) rolled back: the restart ends it
}


@pytest.mark.parametrize("point", sorted(CASES))
def test_an_interrupted_stream_keeps_exactly_its_committed_frames(tmp_path: Path, frames_file: Path,
                                                                  point: str) -> None:
    frames = np.load(frames_file)
    kept, state, t2_kept = CASES[point]
    write("ingest", tmp_path, frames_file, crash_at=point)
    trials = served(tmp_path)
    t1_state, t1_frames = trials["t1"]
    assert t1_state == state
    np.testing.assert_array_equal(t1_frames, frames[:kept])
    if t2_kept is None:
        assert "t2" not in trials
    else:
        t2_state, t2_frames = trials["t2"]
        assert t2_state == "incomplete"
        np.testing.assert_array_equal(t2_frames, frames[T1_BATCHES[-1]:] if t2_kept < 0 else frames[:0])


def test_a_crash_in_the_seal_leaves_the_dataset_open_and_the_seal_names_its_complete_trials(
        tmp_path: Path, frames_file: Path) -> None:
    frames = np.load(frames_file)
    write("ingest", tmp_path, frames_file, crash_at="ingest.seal")
    with restarted(tmp_path) as service:
        out = service.ingest.dataset_out(INGEST_DATASET)
        assert out is not None and not out.sealed and out.id is None and out.digest is None
        sealed = service.ingest.seal(INGEST_DATASET)
    assert sealed.sealed and sealed.digest == sealed_digest(frames) and sealed.id == f"ds-{sealed.digest[:16]}"


def test_a_whole_stream_is_sealed_over_its_complete_trials_only(tmp_path: Path, frames_file: Path) -> None:
    frames = np.load(frames_file)
    write("ingest", tmp_path, frames_file)
    trials = served(tmp_path)
    assert trials["t1"][0] == "complete" and trials["t2"][0] == "incomplete"
    np.testing.assert_array_equal(trials["t2"][1], frames[T1_BATCHES[-1]:])
    with restarted(tmp_path) as service:
        out = service.ingest.dataset_out(INGEST_DATASET)
        assert out is not None and out.sealed and out.digest == sealed_digest(frames)
