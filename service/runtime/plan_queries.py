"""The ``plan`` queries the core is answering: from the live field once it has a valid path,
or, for a goal of the query's own, on the field lent to it a tick at a time, so the loop goes
on (status, other inputs) while such a query plans."""

from __future__ import annotations

import time
from collections.abc import Callable
from dataclasses import dataclass, field

import numpy as np

from neuroplan.service.planning.errors import (
    GoalInCollision,
    NoGoal,
    PlanningError,
    StartInCollision,
    Unreachable,
)
from neuroplan.service.planning.goal import GoalLoan, PoseSolutions
from neuroplan.service.planning.planner import Planner
from neuroplan.service.planning.result import PlanResult
from neuroplan.service.runtime import messages
from neuroplan.service.runtime.commands import PlanQuery, Reply
from neuroplan.service.runtime.wire_errors import error_reply

# (result, start, since, goal_id) -> the path message (it numbers every path the core sends)
PathMessage = Callable[[PlanResult, np.ndarray, float, str | None], messages.Path]


@dataclass
class PendingPlan:
    """A plan query waiting for a valid path of the live field."""

    reply: Reply
    start: np.ndarray
    arrived: float
    deadline: float


@dataclass
class LoanedPlan:
    """A plan query to a goal of its own; queries of this kind take turns on the field."""

    reply: Reply
    start: np.ndarray
    goal: np.ndarray | PoseSolutions
    arrived: float
    deadline: float
    loan: GoalLoan | None = None  # while it plans


@dataclass
class PlanQueries:
    planner: Planner
    path_message: PathMessage
    tick_iterations: int
    timeout_s: float
    tick_s: float
    pending: list[PendingPlan] = field(default_factory=list)
    loaned: list[LoanedPlan] = field(default_factory=list)  # the first one plans

    @property
    def busy(self) -> bool:
        return bool(self.pending or self.loaned)

    @property
    def loan(self) -> GoalLoan | None:
        """The loan of the field, while a query to its own goal plans on it."""
        return self.loaned[0].loan if self.loaned else None

    @property
    def live_goal(self) -> np.ndarray | None:
        """The goal the arm is planned to: the planner's, or the one kept aside on loan."""
        if self.loan is not None:
            return None if self.loan.live is None else self.loan.live.q
        return self.planner.goal

    @property
    def live_goal_pose(self) -> dict | None:
        """The live goal's pose request, when it is a pose goal."""
        goal = self.loan.live if self.loan is not None else self.planner.goals.anchor
        return None if goal is None else goal.pose

    def take(
        self,
        query: PlanQuery,
        reply: Reply,
        goal_id: str | None,
        pose: PoseSolutions | None = None,
    ) -> None:
        """Queue a query (``pose``: the solutions of its pose goal), and answer what can be
        answered now; a start or goal that cannot be used raises its planning error before
        anything is queued."""
        arrived = time.perf_counter()
        p = self.planner
        deadline = arrived + self.timeout_s
        live = self.live_goal
        start = np.array(query.start)
        goal: np.ndarray | PoseSolutions | None = pose
        if goal is None and query.goal is not None:
            goal = np.array(query.goal)
        own_goal = pose is not None or (
            query.goal is not None and (live is None or not np.allclose(query.goal, live))
        )
        if own_goal and p.carried.any:  # its cells will hold the carried joints at its goal
            assert goal is not None
            p.ends.check(start, "start", StartInCollision)
            if not isinstance(goal, PoseSolutions):  # a pose's are anchored when it plans
                p.ends.check(goal, "goal", GoalInCollision)
            self.loaned.append(LoanedPlan(reply, start, goal, arrived, deadline))
            self.advance(goal_id)
            return
        start_cell = p.start_cell(start)  # in range, usable, or a typed error
        if own_goal:
            assert goal is not None
            p.anchor_goal(goal)  # usable, or a typed error at once
            self.loaned.append(LoanedPlan(reply, start, goal, arrived, deadline))
        elif self.loaned:  # the live field is lent: its path waits until it is back
            self.pending.append(PendingPlan(reply, start, arrived, deadline))
            return
        else:
            if p.goal is None:
                raise NoGoal("no goal is set and the query names none")
            if not p.reachable(start_cell):
                raise Unreachable("the goal is not connected to the start through free cells")
            self.pending.append(PendingPlan(reply, start, arrived, deadline))
        self.advance(goal_id)

    def advance(self, goal_id: str | None) -> None:
        """A tick's work: the loaned query plans, or the live field answers who waits for it
        (its paths carry the live ``goal_id``)."""
        if self.loaned:
            self._plan_loaned()
        else:
            self._answer_pending(goal_id)

    def _plan_loaned(self) -> None:
        """The first loaned query's iterations; its reply once it has a valid path, an error
        or its deadline, and the field back to the live goal."""
        p = self.planner
        while self.loaned:
            q = self.loaned[0]
            try:
                if q.loan is None:
                    q.loan = p.lend_goal(q.goal)
                r = p.plan(q.start, max_iterations=self.tick_iterations, max_seconds=self.tick_s)
            except PlanningError as exc:  # the world changed since the query came
                q.reply(False, error_reply(exc))
            else:
                if r.reached:
                    q.reply(True, self.path_message(r, q.start, q.arrived, None))
                elif time.perf_counter() <= q.deadline:
                    return
                else:
                    q.reply(False, self._timeout())
            if q.loan is not None:
                p.end_loan(q.loan)
            self.loaned.pop(0)

    def _answer_pending(self, goal_id: str | None) -> None:
        now = time.perf_counter()
        still = []
        for q in self.pending:
            try:
                r = self.planner.path_from(q.start)
            except PlanningError as exc:  # the world changed under the query
                q.reply(False, error_reply(exc))
                continue
            if r.reached:
                q.reply(True, self.path_message(r, q.start, q.arrived, goal_id))
            elif now > q.deadline:
                q.reply(False, self._timeout())
            else:
                still.append(q)
        self.pending = still

    def _timeout(self) -> messages.Error:
        return messages.Error(code="timeout", detail=f"no valid path within {self.timeout_s} s")
