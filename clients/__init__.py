"""What outside programs use: the protocol, the client library, the CLI and scenarios.

``PlannerClient`` and its errors load on first use, so ``import neuroplan.clients.protocol``
loads no Zenoh; nothing here imports Taichi, PyBullet or Rerun.
"""

from __future__ import annotations

import importlib
from typing import TYPE_CHECKING, Any

if TYPE_CHECKING:
    from .client import (
        OutcomeTimeout,
        PlannerClient,
        PlannerError,
        PlannerUnavailable,
        SeveralServices,
    )

__all__ = [
    "OutcomeTimeout",
    "PlannerClient",
    "PlannerError",
    "PlannerUnavailable",
    "SeveralServices",
]


def __getattr__(name: str) -> Any:
    if name in __all__:
        return getattr(importlib.import_module(f"{__name__}.client"), name)
    raise AttributeError(f"module {__name__!r} has no attribute {name!r}")
