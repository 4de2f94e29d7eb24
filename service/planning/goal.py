"""The planner's ends: where the goal and each start meet the field, kept valid as the world
changes (a mixin of ``Planner``, which owns the field, the grid and the anchors)."""

from __future__ import annotations

import math
from collections.abc import Callable, Iterator
from contextlib import contextmanager
from typing import TYPE_CHECKING, Any

import numpy as np

from neuroplan.service.planning.ends import Anchor
from neuroplan.service.planning.errors import GoalInCollision, NoGoal, StartInCollision


class GoalEnds:
    # what Planner provides
    goal_anchor: Anchor | None
    ends: Any
    cspace: Any
    field: Any
    params: Any
    warm: Any
    settling: Any
    iterations: int
    changed_at: int
    last_delta: float

    if TYPE_CHECKING:

        def _restart(self) -> None: ...

        def component_labels(self) -> np.ndarray: ...

    @property
    def goal(self) -> np.ndarray | None:
        return None if self.goal_anchor is None else self.goal_anchor.q

    @property
    def goal_cell(self) -> tuple[int, ...] | None:
        return None if self.goal_anchor is None else self.goal_anchor.cell

    def _start_anchor(self, q) -> Anchor:
        """The start's anchor; a joined start only in the goal's component (when set)."""
        q = np.asarray(q, dtype=float)
        goal_cell = self.goal_cell
        component = None
        if goal_cell is not None and not self.cspace.occupied[goal_cell]:
            component = self._component(lambda labels: int(labels[goal_cell]))
        return self.ends.anchor(q, "start", StartInCollision, component, escape=True)

    def _component(self, label_of: Callable[[np.ndarray], int]):
        """Labels and one label, computed only if an anchor needs them (a join)."""

        def component() -> tuple[np.ndarray, int]:
            labels = self.component_labels()
            return labels, label_of(labels)

        return component

    def start_cell(self, q) -> tuple[int, ...]:
        """The cell a start configuration plans from: its own free cell or a joined one;
        OutOfRange, StartInCollision or Unreachable if unusable."""
        return self._start_anchor(q).cell

    def set_goal(self, q) -> None:
        q = np.asarray(q, dtype=float)
        self._retarget(self.ends.anchor(q, "goal", GoalInCollision))

    def _live_goal(self, start_label: int | None = None) -> Anchor:
        """The goal's anchor in the current world: re-anchored after a world change (its cell
        may be occupied now, or its joining segment cut), or into the start's component."""
        g = self.goal_anchor
        if g is None:
            raise NoGoal("no goal is set")
        if g.revision == self.cspace.revision and start_label is None:
            return g
        component = None
        if start_label is not None:
            label = start_label
            component = self._component(lambda _: label)
        new = self.ends.anchor(g.q, "the goal", GoalInCollision, component)
        if new.cell == g.cell:
            self.goal_anchor = new  # same target: the field is untouched
        else:
            self._retarget(new)
        return new

    def _retarget(self, anchor: Anchor | None) -> None:
        self.settling.changed()
        previous = self.goal_cell
        self.goal_anchor = anchor
        cell = None if anchor is None else anchor.cell
        self.field.set_target(cell)
        near = (
            previous is not None
            and cell is not None
            and max(abs(a - b) for a, b in zip(previous, cell, strict=True))
            <= self.params.warm_goal_cells
        )
        if self.params.warm_start and near:
            # The old target now decays like any free cell; nothing else changed.
            self.warm.kept()
            self.last_delta = math.inf
            self.changed_at = self.iterations
        else:
            self._restart()

    @contextmanager
    def borrowed_goal(self, q) -> Iterator[None]:
        """Plan to another goal for a while, then give the field back to the live goal as it
        was (even one that a world change has since put in an occupied cell): what a plan
        query to its own goal does, without touching the live goal."""
        live = self.goal_anchor
        self.set_goal(q)
        try:
            yield
        finally:
            self._retarget(live)

    def clear_goal(self) -> None:
        self.goal_anchor = None
        self.field.set_target(None)
        self._restart()
