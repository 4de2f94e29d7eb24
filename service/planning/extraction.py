"""The path out of the live field: the ascent from the start's cell, straightened inside its
tube of free cells, the carried joints turned along it, and the exact ends joined.

The planner owns the field's evolution; this is what it hands a client once the field is
where it is: nothing here changes the field, the world or the goal.
"""

from __future__ import annotations

from collections.abc import Callable
from dataclasses import dataclass
from typing import TYPE_CHECKING

import numpy as np

from neuroplan.service.cspace.grid import Grid
from neuroplan.service.cspace.occupancy import CSpace
from neuroplan.service.planning.carried import CarriedJoints
from neuroplan.service.planning.ends import Anchor, EndAnchors, join_ends, least_clearance
from neuroplan.service.planning.goal import GoalSet
from neuroplan.service.planning.paths import waypoints_along
from neuroplan.service.planning.seed_rules import valid_head

if TYPE_CHECKING:
    from neuroplan.kernels.field import ActivityField


@dataclass(frozen=True)
class Extracted:
    waypoints: np.ndarray  # every path joint, exact ends included
    cells: np.ndarray  # the grid cells the waypoints follow
    reached: bool  # the ascent meets a target (else the path so far, ending at its head)
    goal: Anchor  # the target the ascent reached, or the one nearest its head
    clearance: float  # metres it keeps beyond the covering spheres: the margin, or its ends' less


@dataclass(frozen=True)
class Extraction:
    """The parts a path is read from besides the field; each keeps its own state."""

    grid: Grid
    cspace: CSpace
    carried: CarriedJoints
    ends: EndAnchors
    widths_unit: np.ndarray
    refine_radius: int

    def path(
        self,
        field: ActivityField,
        start: Anchor,
        goals: GoalSet,
        error: Callable[[np.ndarray], float],
    ) -> Extracted:
        """``field``'s path from ``start`` towards ``goals``; ``error``: the seed's e of a
        head cell, for its validity test."""
        cells = field.ascend(start.cell)
        head = cells[-1]
        goal = goals.nearest(head)
        start_full = start.q if start.via is None else start.via
        goal_full = goal.q if goal.via is None else goal.via
        start_point, goal_point = (self.carried.grid_part(x) for x in (start_full, goal_full))
        if tuple(start.cell) == goal.cell:  # one convex cell: the straight segment
            waypoints, reached = np.vstack([start_point, goal_point]), True
        else:
            reached = valid_head(head, goal.cell, error(head), self.widths_unit)
            waypoints, cells = waypoints_along(
                self.cspace.occupied,
                self.grid,
                cells,
                start_point,
                goal_point,
                goal.cell,
                reached,
                self.refine_radius,
            )
        c_goal = self.carried.carried_part(goal_full if reached else start_full)
        waypoints = self.carried.lift(waypoints, self.carried.carried_part(start_full), c_goal)
        waypoints = join_ends(self.ends.model(), waypoints, start, goal if reached else None)
        least = least_clearance(start.clearance, goal.clearance if reached else None)
        clearance = self.ends.chain.sphere_margin if least is None else least
        return Extracted(waypoints, cells, reached, goal, clearance)
