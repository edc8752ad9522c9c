"""What a flight returns, and how a mission step fails."""

from __future__ import annotations

from dataclasses import dataclass, field
from typing import Any


class ServiceError(RuntimeError):
    """A mission step failed; ``str()`` is one line telling the user what happened and what to check."""


@dataclass
class FlightResult:
    """What :meth:`offboard.service.service.OffboardService.fly` returns."""

    ok: bool
    message: str
    metrics: dict[str, Any] = field(default_factory=dict)
