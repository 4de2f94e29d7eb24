"""The typed commands the core takes: what a wire message means once it has been validated.

The Zenoh adapter builds them (``neuroplan.service.zenoh_adapter.decode``); anything else that
drives a core (tests, an embedding program) can build them directly. Joint values are radians.
"""

from __future__ import annotations

from collections.abc import Callable
from dataclasses import dataclass, field
from typing import TypeVar

from neuroplan.service.cspace.obstacles import Obstacle
from neuroplan.service.robot.attached import Attached
from neuroplan.service.runtime.messages import Message


@dataclass(frozen=True)
class SetGoal:
    q: tuple[float, ...]
    goal_id: str | None = None


@dataclass(frozen=True)
class SetGoalPose:
    """A goal as a pose of a link: ``request`` is ``protocol.parse_pose``'s (pose and
    tolerance); every inverse-kinematics solution becomes a target."""

    request: dict
    goal_id: str | None = None


@dataclass(frozen=True)
class ClearGoal:
    pass


@dataclass(frozen=True)
class ReportState:
    q: tuple[float, ...]
    qd: tuple[float, ...] | None = None  # joint velocities, when the arm reports them


@dataclass(frozen=True)
class ClearState:
    pass


@dataclass(frozen=True)
class PutObstacle:
    obstacle_id: str
    obstacle: Obstacle


@dataclass(frozen=True)
class RemoveObstacle:
    obstacle_id: str


@dataclass(frozen=True)
class SetWorld:
    obstacles: dict[str, Obstacle] = field(default_factory=dict)


@dataclass(frozen=True)
class Attach:
    """The arm holds an object from now on (an obstacle of its id is picked from the world)."""

    held: Attached


@dataclass(frozen=True)
class Detach:
    """The arm lets go: the object goes back into the world where the arm's state holds it."""

    object_id: str


InputCommand = (
    SetGoal
    | SetGoalPose
    | ClearGoal
    | ReportState
    | ClearState
    | PutObstacle
    | RemoveObstacle
    | SetWorld
    | Attach
    | Detach
)

T = TypeVar("T")


def put_runs(inputs: list[tuple[InputCommand, T]]) -> list[list[tuple[InputCommand, T]]]:
    """``inputs`` in order, in runs: consecutive obstacle PUTs of distinct ids together (the
    core applies such a run as one change, ``ServiceCore.apply_puts``), every other command
    alone."""
    runs: list[list[tuple[InputCommand, T]]] = []
    for item in inputs:
        command, run = item[0], runs[-1] if runs else None
        if (
            isinstance(command, PutObstacle)
            and run is not None
            and isinstance(run[-1][0], PutObstacle)
            and all(command.obstacle_id != getattr(c, "obstacle_id", None) for c, _ in run)
        ):
            run.append(item)
        else:
            runs.append([item])
    return runs


# reply(ok, payload): how the core answers a query, whatever carried it.
Reply = Callable[[bool, Message], None]


@dataclass(frozen=True)
class PlanQuery:
    start: tuple[float, ...]
    goal: tuple[float, ...] | None = None
    goal_pose: dict | None = None  # a pose request instead of ``goal`` (``SetGoalPose``)


@dataclass(frozen=True)
class WorldQuery:
    pass


@dataclass(frozen=True)
class ConfigQuery:
    pass


@dataclass(frozen=True)
class CSpaceQuery:
    pass


QueryCommand = PlanQuery | WorldQuery | ConfigQuery | CSpaceQuery
