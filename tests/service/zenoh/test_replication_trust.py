"""Mirrors trust only the primary (``service/zenoh/trust.py``, ``service/zenoh/replication.py``).

In process: the signed statement is the documented canonical byte string; a signature checks only for the same
key, role, node and content, compared with ``hmac.compare_digest`` on bytes; a mirror without the key is refused.

On loopback (a Zenoh router, a primary A holding ``default@1`` and a mirror B, ``fpca serve`` processes with the
deployment's key): a third Zenoh client announces a forged ``default@2`` (unsigned, signed with another key as
if it were A, and with a signature that is not hex) and serves that version's metadata, blob and lists. B ignores
every forged message and counts it in ``/metrics``; the ``default@2`` A then builds reaches B with A's digest.
"""

from __future__ import annotations

import hashlib
import hmac
import json
import os
import subprocess
import sys
from collections.abc import Callable, Iterator
from dataclasses import dataclass
from pathlib import Path
from types import SimpleNamespace
from typing import Any, cast

import pytest
import zenoh

from clients import FpcaClient
from fpca.datasets.bandai import load_bandai
from fpca.errors import InputError
from fpca.kernel_build import build_kernel_set
from service.schemas import KernelSetRef
from service.settings import Settings
from service.store import Store
from service.zenoh.replication import Replicator, Wanted
from service.zenoh.trust import Signatures, Untrusted, announcement_statement, reply_statement, require_key
from service.zenoh_config import zenoh_config
from tests.support.paths import PROJECT_ROOT
from tests.support.service_process import (
    ServiceProcess,
    free_port,
    http_json,
    metric_value,
    wait_until,
)
from tests.support.zenoh_cluster import Router, running_replicas, versions

KEY = "s3cret-replication-key"
DIGEST = "ab" * 32
REJECTED = "fpca_replication_rejected_total"


# ------------------------------------------------------------------------------------------ in process


def test_the_signed_statements_are_the_documented_canonical_bytes() -> None:
    assert announcement_statement("primary", "node-a", "default", 2, DIGEST) == (
        b'["fpca-replication-v1","announcement","primary","node-a","default",2,"' + DIGEST.encode() + b'"]')
    body = b'{"name":"default","version":2}'
    assert reply_statement("mirror", "node-b", "fpca/v1/kernel-sets/default/2", body) == (
        b'["fpca-replication-v1","reply","mirror","node-b","fpca/v1/kernel-sets/default/2","'
        + hashlib.sha256(body).hexdigest().encode() + b'"]')
    attachment = json.loads(Signatures(KEY, "node-a", "primary").sign_announcement("default", 2, DIGEST))
    statement = announcement_statement("primary", "node-a", "default", 2, DIGEST)
    assert attachment == {"node": "node-a", "role": "primary",
                          "signature": hmac.new(KEY.encode(), statement, hashlib.sha256).hexdigest()}


def test_a_signature_checks_only_for_the_same_key_signer_and_content(monkeypatch: pytest.MonkeyPatch) -> None:
    primary, mirror = Signatures(KEY, "node-a", "primary"), Signatures(KEY, "node-b", "mirror")
    signed = primary.sign_announcement("default", 2, DIGEST)
    signer = mirror.check_announcement(signed, "default", 2, DIGEST)
    assert (signer.node, signer.role) == ("node-a", "primary")
    reply = primary.sign_reply("fpca/v1/kernel-sets/default/2", b"{}")
    assert mirror.check_reply(reply, "fpca/v1/kernel-sets/default/2", b"{}").role == "primary"

    def doc(**changes: Any) -> bytes:
        return json.dumps({**json.loads(signed), **changes}).encode()

    refused: list[tuple[bytes | None, str, int, str]] = [
        (None, "default", 2, DIGEST), (b"", "default", 2, DIGEST),  # unsigned
        (Signatures("another key", "node-a", "primary").sign_announcement("default", 2, DIGEST), "default", 2,
         DIGEST),  # as if it were A, with another key
        (signed, "default", 3, DIGEST), (signed, "other", 2, DIGEST), (signed, "default", 2, "cd" * 32),  # changed
        (doc(node="node-c"), "default", 2, DIGEST), (doc(role="mirror"), "default", 2, DIGEST),  # another signer
        (doc(signature="zz" * 32), "default", 2, DIGEST), (doc(signature=""), "default", 2, DIGEST),
        (doc(role="admin"), "default", 2, DIGEST), (doc(extra=1), "default", 2, DIGEST),
        (b"not json", "default", 2, DIGEST), (b"[" * 100_000, "default", 2, DIGEST), (b"[]", "default", 2, DIGEST)]
    for attachment, name, version, digest in refused:
        with pytest.raises(Untrusted):
            mirror.check_announcement(attachment, name, version, digest)
    with pytest.raises(Untrusted):
        mirror.check_reply(reply, "fpca/v1/kernel-sets/default/2", b"{ }")  # another payload
    with pytest.raises(Untrusted):
        mirror.check_reply(reply, "fpca/v1/kernel-sets/default/3", b"{}")  # another key

    compared: list[tuple[object, object]] = []
    real = hmac.compare_digest

    def spy(a: bytes, b: bytes) -> bool:
        compared.append((a, b))
        return real(a, b)

    monkeypatch.setattr("service.zenoh.trust.hmac.compare_digest", spy)
    mirror.check_announcement(signed, "default", 2, DIGEST)
    assert compared and all(isinstance(a, bytes) and isinstance(b, bytes) for a, b in compared)


def test_a_mirror_without_the_key_is_refused_naming_it(tmp_path: Path) -> None:
    with pytest.raises(InputError, match="FPCA_REPLICATION_KEY"):
        require_key(Settings(home=tmp_path, role="mirror", replication_key=None))
    with pytest.raises(InputError, match="FPCA_REPLICATION_KEY"):
        require_key(Settings(home=tmp_path, role="mirror", replication_key=""))  # empty is none
    require_key(Settings(home=tmp_path, role="mirror", replication_key=KEY))
    require_key(Settings(home=tmp_path, role="primary", replication_key=None))  # a primary may sign nothing
    assert Signatures.of(Settings(home=tmp_path, role="primary")) is None


def test_fpca_serve_as_a_mirror_without_the_key_does_not_start(tmp_path: Path) -> None:
    env = {k: v for k, v in os.environ.items() if not k.startswith("FPCA_")}
    port = free_port()
    env.update({"FPCA_HOME": str(tmp_path / "home"), "FPCA_ROLE": "mirror", "FPCA_PORT": str(port),
                "FPCA_ZENOH_LISTEN": f"tcp/127.0.0.1:{free_port()}", "FPCA_RERUN_LIVE": "none",
                "FPCA_BUILD_DEFAULT": "false"})
    done = subprocess.run([sys.executable, "-m", "service.cli", "serve"], cwd=PROJECT_ROOT, capture_output=True,
                          text=True, timeout=120, env=env)
    assert done.returncode == 2, done.stderr[-2000:]
    lines = done.stderr.strip().splitlines()
    assert len(lines) == 1 and "needs FPCA_REPLICATION_KEY" in lines[0], done.stderr[-2000:]  # one line, no traceback
    assert not (tmp_path / "home").exists()  # refused before the store is opened


class _Bytes:
    def __init__(self, data: bytes) -> None:
        self.data = data

    def to_bytes(self) -> bytes:
        return self.data


@dataclass
class _Announcement:
    """What ``Replicator._on_announcement`` reads of a zenoh.Sample."""

    key_expr: str
    payload: _Bytes
    attachment: _Bytes | None


def announcement(signer: Signatures, name: str, version: int, digest: str) -> Any:
    body = KernelSetRef(name=name, version=version, digest=digest).model_dump_json().encode()
    return _Announcement(f"fpca/v1/events/kernel-sets/{name}", _Bytes(body),
                         _Bytes(signer.sign_announcement(name, version, digest)))


def test_a_mirror_queues_every_other_replicas_announcement_and_skips_only_its_own() -> None:
    """Node ids that sort before and after the mirror's own are all heard; the primary's carries its digest and
    node (and makes it the known primary), a mirror's only the version (the primary's metadata decides)."""
    rejected_messages: list[str] = []
    mirror = Signatures(KEY, "node-m", "mirror")
    replicator = Replicator(cast(Any, SimpleNamespace(store=None)), cast(Any, None), mirror,
                            rejected=rejected_messages.append)
    for signer, version in ((Signatures(KEY, "node-z", "primary"), 2), (Signatures(KEY, "node-a", "primary"), 3),
                            (Signatures(KEY, "node-b", "mirror"), 4), (Signatures(KEY, "node-y", "mirror"), 5),
                            (mirror, 6)):
        replicator._on_announcement(announcement(signer, "default", version, DIGEST))
    queued = []
    while not replicator._todo.empty():
        queued.append(replicator._todo.get_nowait())
    assert queued == [Wanted("default", 2, DIGEST, "node-z"), Wanted("default", 3, DIGEST, "node-a"),
                      Wanted("default", 4), Wanted("default", 5)]
    assert replicator.primary == "node-a" and rejected_messages == []


def test_copying_a_version_held_already_copies_nothing_and_keeps_the_held_bytes(
        tmp_path: Path, caplog: pytest.LogCaptureFixture) -> None:
    """``copy`` counts 0 for a version the mirror holds, whatever digest was announced for it (versions never
    change), and asks no replica for anything (the session is never touched)."""
    store = Store(tmp_path)
    blob = store.put_blob(b"held kernel set", "kernel-set")
    assert store.insert_version("default", 1, DIGEST, blob, {"dataset": "test"}, {}, "2026-12-22T00:00:00Z")
    replicator = Replicator(cast(Any, SimpleNamespace(store=store)), cast(Any, None),
                            Signatures(KEY, "node-m", "mirror"))
    assert replicator.copy(Wanted("default", 1, DIGEST, "node-a")) == 0
    assert replicator.copy(Wanted("default", 1)) == 0
    with caplog.at_level("ERROR", logger="fpca.replication"):
        assert replicator.copy(Wanted("default", 1, "cd" * 32, "node-a")) == 0
    assert "keeping the held one" in caplog.text
    held = store.version("default", 1)
    assert held is not None and held.digest == DIGEST and store.get_blob(held.blob) == b"held kernel set"
    store.close()


def test_rejections_are_warned_at_most_once_a_second_and_the_next_warning_counts_the_unlogged(
        monkeypatch: pytest.MonkeyPatch, caplog: pytest.LogCaptureFixture) -> None:
    """A flood of forged messages costs one warning a second: the first is logged, the next ones within
    ``REJECT_LOG_INTERVAL_S`` are only counted (each one reaches the metric), and the first warning after the
    interval says how many were not logged."""
    from service.zenoh import replication

    clock = SimpleNamespace(now=100.0)
    monkeypatch.setattr(replication, "time", SimpleNamespace(monotonic=lambda: clock.now))
    counted: list[str] = []
    replicator = Replicator(cast(Any, SimpleNamespace(store=None)), cast(Any, None),
                            Signatures(KEY, "node-m", "mirror"), rejected=counted.append)
    forged = Signatures("another key", "node-a", "primary")
    with caplog.at_level("WARNING", logger="fpca.replication"):
        for step in (0.0, 0.2, 0.3, 0.4):  # one warning, three counted only
            clock.now = 100.0 + step
            replicator._on_announcement(announcement(forged, "default", 2, DIGEST))
        clock.now = 100.0 + replication.REJECT_LOG_INTERVAL_S + 0.01
        replicator._on_announcement(announcement(forged, "default", 3, DIGEST))
    warnings = [r.getMessage() for r in caplog.records if r.levelname == "WARNING"]
    assert len(warnings) == 2 and counted == ["announcement"] * 5
    assert "more rejected" not in warnings[0] and "default@2" in warnings[0]
    assert warnings[1].endswith("(3 more rejected since the last warning)") and "default@3" in warnings[1]


# ------------------------------------------------------------------------------------------ on loopback


@dataclass
class Pair:
    router: Router
    a: ServiceProcess
    b: ServiceProcess


@pytest.fixture(scope="module")
def pair(tmp_path_factory: pytest.TempPathFactory, data_root: Path) -> Iterator[Pair]:
    with running_replicas(tmp_path_factory.mktemp("trust"), data_root, mirrors=1) as (router, (a, b)):
        yield Pair(router, a, b)


def rejected(svc: ServiceProcess, message: str) -> float:
    return metric_value(svc, REJECTED, {"message": message}) or 0.0


def _answer(payload: bytes) -> Callable[[zenoh.Query], None]:
    def reply(query: zenoh.Query) -> None:
        with query:
            query.reply(query.key_expr, payload, encoding=zenoh.Encoding.APPLICATION_JSON)

    return reply


def test_a_forged_version_is_ignored_and_counted_and_the_primarys_still_arrives(pair: Pair, data_root: Path) -> None:
    wait_until(lambda: versions(pair.b) == versions(pair.a) != [], 120, message="B holding A's default@1")
    forged_set = build_kernel_set(load_bandai(data_root, styles=["elderly"]))  # a real kernel set, not A's
    forged = forged_set.digest
    status, meta = http_json(f"{pair.a.base_url}/v1/kernel-sets/default/versions/1")
    assert status == 200
    _, health = http_json(f"{pair.a.base_url}/v1/health")
    a_node = health["node"]
    forged_meta = {**meta, "version": 2, "digest": forged, "provenance": {"dataset": "forged"}}
    forged_ref = {"name": "default", "version": 2, "digest": forged}
    announcement = json.dumps(forged_ref).encode()
    as_a = Signatures("not the deployment's key", a_node, "primary")  # claims A's node id, with another key
    not_hex = json.dumps({"node": a_node, "role": "primary", "signature": "not hex"}).encode()
    attachments = [None, as_a.sign_announcement("default", 2, forged), not_hex]
    before = rejected(pair.b, "announcement")
    with zenoh.open(zenoh_config(mode="client", connect=[pair.router.endpoint])) as forger:
        served = [  # what the forger served: the version's metadata, its blob and lists naming it
            forger.declare_queryable(f"fpca/v1/blobs/{forged}", _answer(forged_set.to_bytes())),
            forger.declare_queryable("fpca/v1/kernel-sets/default/2", _answer(json.dumps(forged_meta).encode())),
            forger.declare_queryable("fpca/v1/kernel-sets/default", _answer(json.dumps({
                "name": "default", "versions": [{"name": "default", "version": 1, "digest": meta["digest"]},
                                                forged_ref]}).encode())),
        ]
        for attachment in attachments:
            forger.put("fpca/v1/events/kernel-sets/default", announcement, encoding=zenoh.Encoding.APPLICATION_JSON,
                       attachment=attachment)
        wait_until(lambda: rejected(pair.b, "announcement") >= before + len(attachments), 60,
                   message="B counting the forged announcements as rejected")
        assert [v["version"] for v in versions(pair.b)] == [1]  # ignored: B holds no default@2

        with FpcaClient(pair.a.base_url, timeout=60) as api:  # A's real default@2
            job = api.build("default", "bandai-namco-2/raise-up-right-hand", styles=["normal"], report=False)
            done = api.wait(job.id, timeout=900)
        assert done.state == "succeeded" and done.result is not None and done.result.version == 2, done
        real = done.result.digest
        assert real != forged
        got = wait_until(lambda: [v for v in versions(pair.b) if v["version"] == 2], 120,
                         message="B holding A's default@2")
        assert got == [{"name": "default", "version": 2, "digest": real}]
        assert rejected(pair.b, "reply") >= 1  # B asked default@2's metadata: the forger's reply was rejected
        for queryable in served:
            queryable.undeclare()
    status, held = http_json(f"{pair.b.base_url}/v1/kernel-sets/default/versions/2")
    assert status == 200 and held["digest"] == real and held["provenance"] != {"dataset": "forged"}
    log = pair.b.log()
    assert "ignoring the announcement of default@2" in log and "keeping the held one" not in log
