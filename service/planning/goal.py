"""The planner's ends: where the goal and each start meet the field, kept valid as the world
changes. ``GoalEnds`` owns the goal's anchors and decides; the planner applies its decisions to
the field (new targets, kept warm or restarted).

A goal is a set of configurations: one for joint values, every inverse-kinematics solution for
a pose. Each solution that meets the field is a target cell; the ascent from the start stops at
the first target it reaches, so the path ends at the solution the wave found nearest."""

from __future__ import annotations

from collections.abc import Callable
from dataclasses import dataclass, replace

import numpy as np

from neuroplan.service.cspace.occupancy import CSpace
from neuroplan.service.planning.crossing import Crossings
from neuroplan.service.planning.ends import JOIN_TRIES, Anchor, EndAnchors
from neuroplan.service.planning.errors import (
    GoalInCollision,
    NoGoal,
    PlanningError,
    StartInCollision,
    Unreachable,
)
from neuroplan.service.planning.seed_rules import head_error
from neuroplan.service.planning.settings import FieldParams

# A pose goal's solutions past the first that meets the field: at most this many more become
# targets, each tried against this many join candidates. A 7-joint arm's solutions differ in
# their carried joints, so each joins through a certified turn, the costly part of an anchor.
MORE_TARGETS = 7
MORE_TRIES = 6


@dataclass(frozen=True)
class PoseSolutions:
    """A pose goal as the planner takes it: the configurations that reach the pose (from
    inverse kinematics) and the request, echoed on paths."""

    solutions: tuple[np.ndarray, ...]
    pose: dict


@dataclass(frozen=True)
class GoalSet:
    """The goal's configurations (``solutions``: one, or every solution of a pose) and the
    anchors of those that meet the field in the world of ``revision``; ``pose``: the request
    they solve, echoed on paths."""

    solutions: tuple[np.ndarray, ...]
    anchors: tuple[Anchor, ...]
    revision: int
    pose: dict | None = None

    @property
    def q(self) -> np.ndarray:
        """The first solution that meets the field (for joint values: the goal)."""
        return self.anchors[0].q

    @property
    def cells(self) -> list[tuple[int, ...]]:
        return list(dict.fromkeys(a.cell for a in self.anchors))

    def nearest(self, cell) -> Anchor:
        """The anchor whose cell is nearest ``cell`` (Chebyshev; the first on a tie): the one
        an ascent ending there reached."""
        c = np.asarray(cell)
        return min(self.anchors, key=lambda a: int(np.max(np.abs(np.array(a.cell) - c))))


@dataclass(frozen=True)
class Retarget:
    """The field's targets move to ``cells`` (empty: no target); ``keep_warm`` when an old
    target is near enough to a new one that the field keeps its activity (old targets then
    decay like any free cell)."""

    cells: list[tuple[int, ...]]
    keep_warm: bool


@dataclass
class GoalLoan:
    """The live goal, kept aside while the field plans to another (``Planner.lend_goal``);
    whoever holds the loan may replace it with a newer live goal (a goal set, or None)."""

    live: GoalSet | None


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
        self.crossings = Crossings(ends, params.refine_radius)
        self.anchor: GoalSet | None = None  # the goal's

    @property
    def goal(self) -> np.ndarray | None:
        return None if self.anchor is None else self.anchor.q

    @property
    def goal_cell(self) -> tuple[int, ...] | None:
        return None if self.anchor is None else self.anchor.anchors[0].cell

    def error(self, head: np.ndarray) -> float:
        """The seed's e of a path head to its nearest target (``seed_rules.head_error``)."""
        assert self.anchor is not None
        g = self.anchor.nearest(head)
        target = self.ends.carried.grid_part(g.q if g.via is None else g.via)
        return head_error(self.ends.grid.centre(head), target, self.params.unit)

    def start(self, q) -> Anchor:
        """A start's anchor: a joined start in the goal's component where it can be (when the
        goal is set), else in the free cells of its own pocket, from which the plan crosses
        to the goal's (planning/crossing.py) or finds it unreachable. OutOfRange,
        StartInCollision or Unreachable if unusable."""
        q = np.asarray(q, dtype=float)
        goal_cell = self.goal_cell
        if goal_cell is None or self.cspace.occupied[goal_cell]:
            return self.ends.anchor(q, "start", StartInCollision)
        component = self._component(lambda labels: int(labels[goal_cell]))
        try:
            return self.ends.anchor(q, "start", StartInCollision, component)
        except Unreachable:  # no join into the goal's free cells: into its own
            return self.ends.anchor(q, "start", StartInCollision)

    def _component(self, label_of: Callable[[np.ndarray], int]):
        """Labels and one label, computed only if an anchor needs them."""

        def component() -> tuple[np.ndarray, int]:
            labels = self.component_labels()
            return labels, label_of(labels)

        return component

    def goal_anchor(self, goal) -> GoalSet:
        """A new goal's anchors, of joint values or of a pose's solutions (``PoseSolutions``):
        GoalInCollision, OutOfRange or Unreachable if unusable."""
        if isinstance(goal, PoseSolutions):
            return self.goal_set(goal.solutions, goal.pose)
        q = np.asarray(goal, dtype=float)
        anchor = self.ends.anchor(q, "goal", GoalInCollision)
        return GoalSet((q,), (anchor,), self.cspace.revision)

    def goal_set(self, solutions, pose: dict | None = None, component=None) -> GoalSet:
        """The solutions that meet the field (the first fully, then up to ``MORE_TARGETS``
        more, those whose carried joints lie nearest the first's first); when none does, the
        error says why for the first (GoalInCollision naming the link and obstacle when every
        one collides)."""
        solutions = tuple(np.asarray(q, dtype=float) for q in solutions)
        anchors: list[Anchor] = []
        errors: list[PlanningError] = []
        pending = list(solutions)
        while pending and len(anchors) <= MORE_TARGETS:
            q = pending.pop(0)
            tries = JOIN_TRIES if not anchors else MORE_TRIES
            try:
                anchors.append(self.ends.anchor(q, "goal", GoalInCollision, component, tries))
            except PlanningError as exc:
                errors.append(exc)
                continue
            if len(anchors) == 1:  # the others by how far their carried joints must turn
                carried = self.ends.carried.carried_part
                pending.sort(
                    key=lambda s: float(np.max(np.abs(carried(s) - carried(q)), initial=0))
                )
        if not anchors:
            if not errors:
                raise GoalInCollision("the goal has no configuration")
            if len(errors) == 1:
                raise errors[0]
            same = all(type(e) is GoalInCollision for e in errors)
            kind = GoalInCollision if same else Unreachable
            raise kind(f"none of the {len(errors)} solutions meets the field: {errors[0].detail}")
        return GoalSet(solutions, tuple(anchors), self.cspace.revision, pose)

    def live(self, start_label: int | None = None) -> tuple[GoalSet, Retarget | None]:
        """The goal's anchors in the current world: anchored again after a world change (a
        cell may be occupied now, a joining segment cut, a blocked solution freed), or into
        the start's component; with the retarget that asks for when the cells moved."""
        g = self.anchor
        if g is None:
            raise NoGoal("no goal is set")
        if g.revision == self.cspace.revision and start_label is None:
            return g, None
        new = (
            self.goal_set(g.solutions, g.pose)
            if start_label is None
            else self._into(g, start_label)
        )
        if new.cells == g.cells:
            self.anchor = new  # same targets: the field is untouched
            return new, None
        return new, self.retarget(new)

    def _into(self, g: GoalSet, label: int) -> GoalSet:
        """The goal's anchors with one in the start's component ``label`` where it can be:
        joined to one of its free cells, else over a crossing (planning/crossing.py)."""
        try:
            new = self.goal_set(g.solutions, g.pose, self._component(lambda _: label))
        except Unreachable:  # no join into it: anchored in their own components
            new = self.goal_set(g.solutions, g.pose)
        labels = self.component_labels()
        if any(labels[a.cell] == label for a in new.anchors):
            return new
        for k, a in enumerate(new.anchors):
            crossed = self.crossings.join(a, labels, label)
            if crossed is not None:
                rest = new.anchors[:k] + new.anchors[k + 1 :]
                return replace(new, anchors=(crossed, *rest))
        return new

    def retarget(self, goal: GoalSet | None) -> Retarget:
        """Make ``goal`` the goal; how the field follows."""
        previous = [] if self.anchor is None else self.anchor.cells
        self.anchor = goal
        cells = [] if goal is None else goal.cells
        near = any(
            max(abs(a - b) for a, b in zip(p, c, strict=True)) <= self.params.warm_goal_cells
            for p in previous
            for c in cells
        )
        return Retarget(cells, self.params.warm_start and near)
