"""The planner's ends: where the goal and each start meet the field, kept valid as the world
changes. ``GoalEnds`` owns the goal's anchor and decides; the planner applies its decisions to
the field (a new target, kept warm or restarted)."""

from __future__ import annotations

from collections.abc import Callable
from dataclasses import dataclass

import numpy as np

from neuroplan.service.cspace.occupancy import CSpace
from neuroplan.service.planning.ends import Anchor, EndAnchors
from neuroplan.service.planning.errors import GoalInCollision, NoGoal, StartInCollision
from neuroplan.service.planning.settings import FieldParams


@dataclass(frozen=True)
class Retarget:
    """The field's target moves to ``cell`` (None: no target); ``keep_warm`` when the old
    target is near enough that the field keeps its activity (the old target then decays like
    any free cell)."""

    cell: tuple[int, ...] | None
    keep_warm: bool


@dataclass
class GoalLoan:
    """The live goal, kept aside while the field plans to another (``Planner.lend_goal``);
    whoever holds the loan may replace it with a newer live goal (an anchor, or None)."""

    live: Anchor | None


class GoalEnds:
    def __init__(
        self,
        ends: EndAnchors,
        cspace: CSpace,
        component_labels: Callable[[], np.ndarray],
        params: FieldParams,
    ) -> None:
        """``component_labels``: the free cells' connected components, computed by the
        planner only when an anchor needs them (a join)."""
        self.ends = ends
        self.cspace = cspace
        self.component_labels = component_labels
        self.params = params
        self.anchor: Anchor | None = None  # the goal's

    @property
    def goal(self) -> np.ndarray | None:
        return None if self.anchor is None else self.anchor.q

    @property
    def goal_cell(self) -> tuple[int, ...] | None:
        return None if self.anchor is None else self.anchor.cell

    def start(self, q) -> Anchor:
        """A start's anchor; a joined start only in the goal's component (when set).
        OutOfRange, StartInCollision or Unreachable if unusable."""
        q = np.asarray(q, dtype=float)
        goal_cell = self.goal_cell
        component = None
        if goal_cell is not None and not self.cspace.occupied[goal_cell]:
            component = self._component(lambda labels: int(labels[goal_cell]))
        return self.ends.anchor(q, "start", StartInCollision, component)

    def _component(self, label_of: Callable[[np.ndarray], int]):
        """Labels and one label, computed only if an anchor needs them."""

        def component() -> tuple[np.ndarray, int]:
            labels = self.component_labels()
            return labels, label_of(labels)

        return component

    def goal_anchor(self, q) -> Anchor:
        """A new goal's anchor (GoalInCollision, OutOfRange or Unreachable if unusable)."""
        return self.ends.anchor(np.asarray(q, dtype=float), "goal", GoalInCollision)

    def live(self, start_label: int | None = None) -> tuple[Anchor, Retarget | None]:
        """The goal's anchor in the current world: re-anchored after a world change (its cell
        may be occupied now, or its joining segment cut), or into the start's component; with
        the retarget that asks for when its cell moved."""
        g = self.anchor
        if g is None:
            raise NoGoal("no goal is set")
        if g.revision == self.cspace.revision and start_label is None:
            return g, None
        component = None
        if start_label is not None:
            label = start_label
            component = self._component(lambda _: label)
        new = self.ends.anchor(g.q, "the goal", GoalInCollision, component)
        if new.cell == g.cell:
            self.anchor = new  # same target: the field is untouched
            return new, None
        return new, self.retarget(new)

    def retarget(self, anchor: Anchor | None) -> Retarget:
        """Make ``anchor`` the goal's; how the field follows."""
        previous = self.goal_cell
        self.anchor = anchor
        cell = None if anchor is None else anchor.cell
        near = (
            previous is not None
            and cell is not None
            and max(abs(a - b) for a, b in zip(previous, cell, strict=True))
            <= self.params.warm_goal_cells
        )
        return Retarget(cell, self.params.warm_start and near)
