"""The planner and the service around it, one subpackage per concern.

``robot`` (URDF, geometry, sphere covering), ``cspace`` (grid, obstacles, occupancy),
``planning`` (the pure planner library), ``runtime`` (typed commands, the core, the server
loop), ``zenoh_adapter`` (wire messages to commands and back), ``view`` (Rerun, PyBullet
playback, figures) and ``sim`` (the simulated arm and the demo).

The planner library's names are importable from here; they load on first use, so importing a
small module such as ``neuroplan.service.cspace.obstacles`` stays cheap, and Taichi starts only
when a field is allocated.
"""

from __future__ import annotations

import importlib
from typing import TYPE_CHECKING, Any

if TYPE_CHECKING:
    from neuroplan.service.planning.errors import (
        GoalInCollision,
        InvalidObstacle,
        NoGoal,
        NoSolution,
        OutOfRange,
        PlanningError,
        StartInCollision,
        Unreachable,
    )
    from neuroplan.service.planning.planner import Planner
    from neuroplan.service.planning.result import PlanResult
    from neuroplan.service.planning.settings import FieldParams, PlannerSettings

_EXPORTS = {
    "Planner": "planning.planner",
    "PlanResult": "planning.result",
    "FieldParams": "planning.settings",
    "PlannerSettings": "planning.settings",
    "PlanningError": "planning.errors",
    "StartInCollision": "planning.errors",
    "GoalInCollision": "planning.errors",
    "Unreachable": "planning.errors",
    "NoGoal": "planning.errors",
    "NoSolution": "planning.errors",
    "InvalidObstacle": "planning.errors",
    "OutOfRange": "planning.errors",
}

__all__ = [
    "FieldParams",
    "GoalInCollision",
    "InvalidObstacle",
    "NoGoal",
    "NoSolution",
    "OutOfRange",
    "PlanResult",
    "Planner",
    "PlannerSettings",
    "PlanningError",
    "StartInCollision",
    "Unreachable",
]


def __getattr__(name: str) -> Any:
    module = _EXPORTS.get(name)
    if module is None:
        raise AttributeError(f"module {__name__!r} has no attribute {name!r}")
    return getattr(importlib.import_module(f"{__name__}.{module}"), name)
