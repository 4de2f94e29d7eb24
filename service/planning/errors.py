"""The requests a planner refuses, each carrying the protocol's error code."""

from __future__ import annotations

from neuroplan.clients.protocol import ProtocolError


class PlanningError(ProtocolError):
    """A request the planner cannot serve. A ``ProtocolError``: the service reports it with its
    code as it reports a malformed message, through one error type."""

    code = "invalid"

    def __init__(self, detail: str):
        super().__init__(type(self).code, detail)


class StartInCollision(PlanningError):
    code = "start_in_collision"


class GoalInCollision(PlanningError):
    code = "goal_in_collision"


class Unreachable(PlanningError):
    code = "unreachable"


class NoGoal(PlanningError):
    code = "no_goal"


class OutOfRange(PlanningError):
    code = "out_of_range"
