"""What readiness reports beyond the store itself: the store check's problems at start and whether the Zenoh
node is up (set by the Zenoh adapter when it opens and closes)."""

from __future__ import annotations

from dataclasses import dataclass, field


@dataclass
class ServiceStatus:
    store_problems: list[str] = field(default_factory=list)
    zenoh_up: bool = False
