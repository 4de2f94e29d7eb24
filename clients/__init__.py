"""What outside programs use: the protocol, the client library, the CLI and scenarios.

``PlannerClient`` loads on first use, so ``import neuroplan.clients.protocol`` (and the errors)
load no Zenoh; nothing here imports Taichi, PyBullet or Rerun.
"""

from __future__ import annotations

import importlib
from typing import TYPE_CHECKING, Any

if TYPE_CHECKING:
    from .client import PlannerClient
    from .errors import OutcomeTimeout, PlannerError, PlannerUnavailable, SeveralServices

__all__ = [
    "OutcomeTimeout",
    "PlannerClient",
    "PlannerError",
    "PlannerUnavailable",
    "SeveralServices",
]


def __getattr__(name: str) -> Any:
    if name in __all__:
        module = "client" if name == "PlannerClient" else "errors"
        return getattr(importlib.import_module(f"{__name__}.{module}"), name)
    raise AttributeError(f"module {__name__!r} has no attribute {name!r}")
