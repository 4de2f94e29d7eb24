"""The service's limits: what one client may make it hold or do, each a setting with a default."""

from __future__ import annotations

from dataclasses import dataclass

from neuroplan.clients.protocol import MAX_PAYLOAD_BYTES
from neuroplan.service.cspace.obstacles import DEFAULT_MAX_POINTS


@dataclass(frozen=True)
class Limits:
    """Each one a setting (``limits`` in the planner config) with a default for one arm."""

    max_payload_bytes: int = MAX_PAYLOAD_BYTES
    max_obstacles: int = 1024
    max_points: int = DEFAULT_MAX_POINTS  # per point-cloud obstacle
    rate_hz: float = 100.0  # per input key
    max_pending_queries: int = 64

    @classmethod
    def from_settings(cls, settings: dict) -> Limits:
        unknown = set(settings) - set(cls.__dataclass_fields__)
        if unknown:
            raise ValueError(f"limits: unknown settings {sorted(unknown)}")
        limits = cls(**settings)
        for name in cls.__dataclass_fields__:
            value = getattr(limits, name)
            if isinstance(value, bool) or not isinstance(value, (int, float)) or value <= 0:
                raise ValueError(f"limits.{name}: expected a positive number, got {value!r}")
        return limits
