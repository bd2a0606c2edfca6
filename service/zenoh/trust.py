"""What a mirror believes: replication messages signed with ``FPCA_REPLICATION_KEY`` (HMAC-SHA256).

The replicas of one deployment share the key. Every replica that holds it signs what it says about its kernel
sets on Zenoh: its version announcements (``fpca/v1/events/kernel-sets/{name}``) and its replies on
``fpca/v1/kernel-sets[/...]`` (the list of names, a name's versions, a version's metadata). A mirror copies
only what the **primary** signed: a statement signed with role ``primary``. A mirror's own statements (its
re-announcements, its replies) are signed with role ``mirror``: another mirror takes an announcement of a mirror
as a hint to ask the primary, and skips a mirror's replies; everything else (unsigned, a wrong signature, a key
that is not this deployment's) is ignored, logged and counted (``fpca_replication_rejected_total``).

The signed statement is one canonical byte string, the UTF-8 of a compact JSON array (``ensure_ascii``, no
spaces, fixed order; strings and whole numbers only, so there is one way to write it):

- an announcement: ``["fpca-replication-v1", "announcement", role, node, name, version, digest]``
- a reply: ``["fpca-replication-v1", "reply", role, node, key, sha256]`` where ``key`` is the concrete key
  asked (``fpca/v1/kernel-sets/default/2``) and ``sha256`` the hex SHA-256 of the reply's payload (so a
  version's metadata binds its name, version and digest, its provenance and creation time)

``role`` is ``primary`` or ``mirror`` (the signer's ``FPCA_ROLE``), ``node`` the signer's node id (the id in its
liveliness token ``fpca/v1/nodes/{id}``). The signature travels in the Zenoh attachment of the publication or
reply, as JSON ``{"node": ..., "role": ..., "signature": <64 lowercase hex digits>}``: the payloads stay the
HTTP bodies, byte for byte. Signatures are compared with :func:`hmac.compare_digest` on bytes.

The key proves membership of the deployment, not which replica spoke: a replica holding the key could sign as
the primary. What it binds: the announcement's and the metadata's node id is the one the primary signed, and a
mirror never takes a mirror's word for a version. The blob itself is checked against the signed digest.
"""

from __future__ import annotations

import hashlib
import hmac
import json
from collections.abc import Callable
from dataclasses import dataclass
from typing import Literal

from fpca.errors import InputError
from service.settings import Settings

TAG = "fpca-replication-v1"
Role = Literal["primary", "mirror"]
ROLES: tuple[Role, ...] = ("primary", "mirror")
MAX_ATTACHMENT_BYTES = 1024
_Statement = Callable[[str, str], bytes]  # (claimed role, claimed node) -> the statement they would have signed


class Untrusted(Exception):
    """A replication message that is not signed by a replica of this deployment (the reason, for the log)."""


@dataclass(frozen=True)
class Signer:
    """Who signed a message that verified: a replica's node id and its role."""

    node: str
    role: Role


def require_key(settings: Settings) -> None:
    """A mirror must have ``FPCA_REPLICATION_KEY``: without it, it could not tell the primary's versions from
    anyone's. InputError (one line) otherwise."""
    if settings.role == "mirror" and not settings.replication_key:
        raise InputError("a mirror (FPCA_ROLE=mirror) needs FPCA_REPLICATION_KEY, the key its primary signs "
                         "versions with: set the same secret on every replica", field="replication_key")


def announcement_statement(role: str, node: str, name: str, version: int, digest: str) -> bytes:
    return _canonical([TAG, "announcement", role, node, name, version, digest])


def reply_statement(role: str, node: str, key: str, payload: bytes) -> bytes:
    return _canonical([TAG, "reply", role, node, key, hashlib.sha256(payload).hexdigest()])


def _canonical(items: list[str | int]) -> bytes:
    return json.dumps(items, ensure_ascii=True, separators=(",", ":")).encode("ascii")


class Signatures:
    """Signing and checking with one replica's key, node id and role."""

    def __init__(self, key: str, node: str, role: Role) -> None:
        self._key = key.encode("utf-8")
        self.node = node
        self.role = role

    @classmethod
    def of(cls, settings: Settings) -> Signatures | None:
        """The replica's signatures, or None when it has no key (then it signs nothing)."""
        if not settings.replication_key:
            return None
        return cls(settings.replication_key, settings.node_id, settings.role)

    def _mac(self, statement: bytes) -> bytes:
        return hmac.new(self._key, statement, hashlib.sha256).digest()

    def _attachment(self, statement: bytes) -> bytes:
        return json.dumps({"node": self.node, "role": self.role,
                           "signature": self._mac(statement).hex()}, separators=(",", ":")).encode()

    # ------------------------------------------------------------------ signing (this replica speaks)
    def sign_announcement(self, name: str, version: int, digest: str) -> bytes:
        """The attachment of this replica's announcement of ``name@version`` (``digest``)."""
        return self._attachment(announcement_statement(self.role, self.node, name, version, digest))

    def sign_reply(self, key: str, payload: bytes) -> bytes:
        """The attachment of this replica's reply ``payload`` to a query of ``key``."""
        return self._attachment(reply_statement(self.role, self.node, key, payload))

    # ------------------------------------------------------------------ checking (another replica spoke)
    def check_announcement(self, attachment: bytes | None, name: str, version: int, digest: str) -> Signer:
        """Who signed this announcement; Untrusted when nobody of this deployment did."""
        return self._check(attachment, lambda role, node: announcement_statement(role, node, name, version, digest))

    def check_reply(self, attachment: bytes | None, key: str, payload: bytes) -> Signer:
        """Who signed this reply to ``key``; Untrusted when nobody of this deployment did."""
        return self._check(attachment, lambda role, node: reply_statement(role, node, key, payload))

    def _check(self, attachment: bytes | None, statement: _Statement) -> Signer:
        if not attachment:
            raise Untrusted("unsigned (no attachment)")
        if len(attachment) > MAX_ATTACHMENT_BYTES:
            raise Untrusted(f"an attachment of {len(attachment)} bytes (a signature is about 120)")
        try:
            doc = json.loads(attachment)
        except (ValueError, RecursionError):
            raise Untrusted("the attachment is not the signature's JSON") from None
        if not isinstance(doc, dict) or set(doc) != {"node", "role", "signature"}:
            raise Untrusted("the attachment is not {\"node\", \"role\", \"signature\"}")
        node, role, signature = doc["node"], doc["role"], doc["signature"]
        if not isinstance(node, str) or not node or role not in ROLES or not isinstance(signature, str):
            raise Untrusted("the attachment's node, role or signature is malformed")
        try:
            given = bytes.fromhex(signature)
        except ValueError:
            raise Untrusted("the signature is not hexadecimal") from None
        if not hmac.compare_digest(self._mac(statement(role, node)), given):
            raise Untrusted(f"a wrong signature (claiming {role} node {node[:40]}): not this deployment's key, or "
                            "the message was changed")
        return Signer(node, role)

