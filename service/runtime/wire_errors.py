"""The protocol's error codes for the planning library's errors (the library itself knows no
wire): one table, so a new planning error without a code fails the test that walks it."""

from __future__ import annotations

from neuroplan.clients.protocol import ProtocolError
from neuroplan.service.planning.errors import (
    GoalInCollision,
    InvalidObstacle,
    NoGoal,
    NoSolution,
    OutOfRange,
    PlanningError,
    StartInCollision,
    Unreachable,
)
from neuroplan.service.runtime import messages

WIRE_CODES: dict[type[PlanningError], str] = {
    StartInCollision: "start_in_collision",
    GoalInCollision: "goal_in_collision",
    Unreachable: "unreachable",
    NoGoal: "no_goal",
    NoSolution: "no_solution",
    OutOfRange: "out_of_range",
    InvalidObstacle: "invalid",
}

# What the service refuses or reports: a protocol error as it is, a planning error by its code.
Refusal = ProtocolError | PlanningError


def wire_error(exc: Refusal) -> ProtocolError:
    """The error as the protocol reports it (code and detail)."""
    if isinstance(exc, ProtocolError):
        return exc
    for kind in type(exc).__mro__:
        if kind in WIRE_CODES:
            return ProtocolError(WIRE_CODES[kind], exc.detail)
    return ProtocolError("invalid", exc.detail)


def error_reply(exc: Refusal) -> messages.Error:
    """A query's error reply for it."""
    err = wire_error(exc)
    return messages.Error(code=err.code, detail=err.detail)
