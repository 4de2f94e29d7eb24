"""What a plan returns: the path, how the field got there, and what it cost."""

from __future__ import annotations

from dataclasses import dataclass, field

import numpy as np


@dataclass
class PlanResult:
    waypoints: np.ndarray  # (n, K) radians: exact start, cell centres, exact goal
    cells: np.ndarray  # (m, K) the cells of the ascent
    reached: bool
    length: float  # joint-space length of the waypoint polyline, radians
    iterations: int  # field iterations since the field last started from zero
    iterations_to_valid: int | None  # since the last change, when this plan() found it
    converged: bool
    mu: float
    world_version: int
    goal: np.ndarray
    # metres the path keeps from every obstacle beyond the covering spheres: the margin, or
    # ``min_clearance`` where an end or a crossing passes closer (planning/ends.py)
    clearance: float
    timings: dict[str, float] = field(default_factory=dict)  # seconds
    iterations_since_change: int = 0  # field iterations since the last world or goal change
    goal_pose: dict | None = None  # the pose request ``goal`` solves, for a pose goal
    kept: bool = False  # the last path, which the changes since left valid (planning/standing.py)
