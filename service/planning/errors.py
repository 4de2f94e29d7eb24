"""The requests the planning library refuses. The library knows nothing of the wire: the
service's protocol layer maps each error to its wire code (``runtime.wire_errors``)."""

from __future__ import annotations


class PlanningError(ValueError):
    """A request the planner cannot serve; ``detail`` says why, for a person."""

    def __init__(self, detail: str):
        super().__init__(detail)
        self.detail = detail


class StartInCollision(PlanningError):
    pass


class GoalInCollision(PlanningError):
    pass


class Unreachable(PlanningError):
    pass


class NoGoal(PlanningError):
    pass


class NoSolution(PlanningError):
    """No configuration within the joint limits puts the link at the goal's pose."""


class OutOfRange(PlanningError):
    pass


class InvalidObstacle(PlanningError):
    """An obstacle description is malformed; ``field`` names the offending part, ``reason``
    says what is wrong with it."""

    def __init__(self, field: str, reason: str):
        super().__init__(f"{field}: {reason}")
        self.field = field
        self.reason = reason

    def within(self, prefix: str) -> InvalidObstacle:
        """The same error for an obstacle nested in a larger message (``world``)."""
        return InvalidObstacle(f"{prefix}.{self.field}", self.reason)
