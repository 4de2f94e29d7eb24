"""Which interval the field's cells hold the carried joints in (planning.carried), and when it
moves: to the goal's values with every goal (the cells then depend on the goal alone, not on the
arm's moving state; the carried joints turn at the start), to the start's when no turn there
is certified (they turn at the goal). Cells over the whole interval between the two would be
nearly all occupied for a 7-joint arm (docs/performance.md, whole-arm motion), so they are not
tried. A move rasterizes the world again; ``rebase`` gives the planner that change of cells."""

from __future__ import annotations

from collections.abc import Callable

import numpy as np

from neuroplan.service.cspace.occupancy import CSpace, CSpaceChange
from neuroplan.service.planning.carried import CarriedJoints, CarryBasis
from neuroplan.service.planning.ends import Anchor
from neuroplan.service.planning.errors import PlanningError, Unreachable
from neuroplan.service.planning.goal import GoalSet


class BasisChoice:
    def __init__(
        self,
        carried: CarriedJoints,
        cspace: CSpace,
        initial: CarryBasis | None,
        rebase: Callable[[CSpaceChange], object],
    ):
        self.carried, self.cspace, self.rebase = carried, cspace, rebase
        self.current = initial

    def use(self, basis: CarryBasis) -> None:
        if basis.same(self.current):
            return
        self.current = basis
        self.rebase(self.cspace.rechain(self.carried.field_chain(basis)))

    def for_goal(self, q: np.ndarray, anchor: Callable[[np.ndarray], GoalSet]) -> GoalSet:
        """The goal's ``anchor`` with the cells holding the carried joints at its values; the
        interval is put back when the goal is unusable."""
        if not self.carried.any:
            return anchor(q)
        before = self.current
        self.use(CarryBasis.at(self.carried.carried_part(q)))
        try:
            return anchor(q)
        except PlanningError:
            assert before is not None
            self.use(before)
            raise

    def connect(
        self,
        start: np.ndarray,
        goal: np.ndarray | None,
        ends: Callable[[], tuple[Anchor, GoalSet]],
    ) -> tuple[Anchor, GoalSet]:
        """``ends()`` (the start's and goal's anchors, connected) in the current interval, else
        with the carried joints held at the start's values; Unreachable naming both tries."""
        try:
            return ends()
        except Unreachable as exc:
            if not self.carried.any or goal is None:
                raise
            first, tried = self.current, [f"the carried joints' current interval: {exc}"]
        assert first is not None
        self.use(CarryBasis.at(self.carried.carried_part(start)))
        try:
            return ends()
        except Unreachable as exc:
            tried.append(f"held at the start's values: {exc}")
        self.use(first)
        raise Unreachable("; ".join(tried))
