"""Whether a plan's ends are connected through free cells.

A valid path proves it; where none has come, the free cells' connected components decide it
(labelling the whole grid, a few field iterations' time). Where the answer picks the goal's
cell (a joined goal) or the carried joints' interval it is needed before the field evolves;
otherwise it is asked only once the field has had ``LABEL_AFTER`` iterations since the change
without a valid path, past the fewest any wave needs to reach the start (``label_after``): most
warm replans, and most cold plans, never reach that.
"""

from __future__ import annotations

from typing import TYPE_CHECKING

import numpy as np

from neuroplan.service.cspace.occupancy import CSpace
from neuroplan.service.planning.carried import CarriedJoints
from neuroplan.service.planning.errors import Unreachable
from neuroplan.service.planning.goal import GoalSet

if TYPE_CHECKING:
    from neuroplan.kernels.field import ActivityField

LABEL_AFTER = 16  # a round number, not a tuned one


def reachable(
    field: ActivityField, cspace: CSpace, start_cell, goal_cells: list[tuple[int, ...]]
) -> bool:
    """Whether a target cell lies in the start cell's component of free cells: at once where
    the field's ascent (through free cells) meets one, else by labelling them."""
    cspace.settle()  # the field's cells too, before the ascent reads them
    if tuple(field.ascend_head(start_cell)[1]) in goal_cells:
        return True
    labels = cspace.component_labels()
    mine = labels[tuple(start_cell)]
    return bool(mine != 0 and any(labels[c] == mine for c in goal_cells))


def label_after(start_cell, goal_cells: list[tuple[int, ...]]) -> int:
    """Iterations since the change after which a plan without a valid path labels the cells:
    ``LABEL_AFTER`` past the start's Chebyshev distance to the nearest target, since activity
    moves one cell an iteration and no cold wave can give a path sooner than that."""
    start = np.asarray(start_cell)
    return LABEL_AFTER + int(np.abs(np.asarray(goal_cells) - start).max(axis=1).min())


def deferred(carried: CarriedJoints, goal: GoalSet) -> bool:
    """Whether the answer may wait for the field (it picks neither a cell nor an interval)."""
    return not carried.any and all(a.via is None for a in goal.anchors)


def unreachable(goal: GoalSet, start_cell) -> Unreachable:
    return Unreachable(
        f"the goal cell {', '.join(map(str, map(list, goal.cells)))} is not connected "
        f"to the start cell {list(start_cell)} through free cells"
    )
