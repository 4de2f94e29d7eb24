"""Wire messages to typed commands: the one place where keys and bytes are validated.

A message that breaks the protocol raises ``ProtocolError`` with its code and a detail that
names the offending field; nothing has been changed by then. Checks that depend on the state
(an unknown obstacle id, the obstacle count, a configuration in collision) are the core's.
Payload sizes were checked before the message was queued (the inbox for inputs, the transport
for queries), so memory stays bounded whatever the network sends.
"""

from __future__ import annotations

from typing import Any

from neuroplan.clients import protocol as proto
from neuroplan.clients.protocol import ProtocolError
from neuroplan.service.cspace.held import parse_attached
from neuroplan.service.cspace.obstacles import Obstacle, parse_obstacle
from neuroplan.service.planning.errors import InvalidObstacle
from neuroplan.service.runtime.commands import (
    Attach,
    ClearGoal,
    ClearState,
    ConfigQuery,
    CSpaceQuery,
    Detach,
    InputCommand,
    PlanQuery,
    PutObstacle,
    QueryCommand,
    RemoveObstacle,
    ReportState,
    SetGoal,
    SetGoalPose,
    SetWorld,
    WorldQuery,
)
from neuroplan.service.runtime.limits import Limits


class WireDecoder:
    """Decodes one robot's input keys and queries for a planner with ``dof`` joints."""

    def __init__(self, keys: proto.Keys, dof: int, limits: Limits):
        self.keys = keys
        self.dof = dof
        self.limits = limits
        self._obstacle_prefix = keys.obstacles + "/"
        self._attached_prefix = keys.attached + "/"

    def _json(self, payload: bytes | None, what: str) -> Any:
        return proto.decode(payload or b"", what, limit=None)

    def input(self, key: str, payload: bytes | None) -> InputCommand:
        """A PUT (payload) or DELETE (None) on an input key."""
        k = self.keys
        deleted = payload is None  # a JSON null is a bad PUT, not a DELETE
        if key == k.goal:
            if deleted:
                return ClearGoal()
            goal, goal_id = proto.parse_goal(self._json(payload, key), self.dof)
            if isinstance(goal, dict):
                return SetGoalPose(goal, goal_id)
            return SetGoal(tuple(goal), goal_id)
        if key == k.state:
            if deleted:
                return ClearState()
            q, qd = proto.parse_state(self._json(payload, key), self.dof)
            return ReportState(tuple(q), None if qd is None else tuple(qd))
        if key.startswith(self._obstacle_prefix):
            oid = proto.validate_obstacle_id(key[len(self._obstacle_prefix) :])
            if deleted:
                return RemoveObstacle(oid)
            return PutObstacle(oid, self._obstacle(self._json(payload, key)))
        if key.startswith(self._attached_prefix):
            oid = proto.validate_obstacle_id(key[len(self._attached_prefix) :])
            if deleted:
                return Detach(oid)
            try:
                return Attach(parse_attached(oid, self._json(payload, key)))
            except InvalidObstacle as exc:
                raise ProtocolError("invalid", exc.detail) from None
        if key == k.world:
            if deleted:
                raise ProtocolError(
                    "invalid", 'world cannot be deleted; PUT {"obstacles": {}} to clear it'
                )
            return self._world(self._json(payload, key))
        raise ProtocolError("invalid", f"not an input key: {key}")

    def _obstacle(self, msg: Any, within: str | None = None) -> Obstacle:
        try:
            return parse_obstacle(msg, self.limits.max_points)
        except InvalidObstacle as exc:
            wrong = exc if within is None else exc.within(within)
            raise ProtocolError("invalid", wrong.detail) from None

    def _world(self, msg: Any) -> SetWorld:
        msg = proto.expect_object(msg, "world", {"obstacles"})
        obstacles = msg.get("obstacles")
        if not isinstance(obstacles, dict):
            raise ProtocolError("invalid", "world.obstacles: expected an object")
        if len(obstacles) > self.limits.max_obstacles:
            raise ProtocolError(
                "too_large",
                f"world.obstacles: {len(obstacles)} obstacles exceed the limit of "
                f"{self.limits.max_obstacles}",
            )
        parsed = {}
        for oid, o in obstacles.items():
            proto.validate_obstacle_id(oid)
            parsed[oid] = self._obstacle(o, within=f"obstacles.{oid}")
        return SetWorld(parsed)

    def query(self, key: str, payload: bytes | None) -> QueryCommand:
        k = self.keys
        if key == k.plan:
            if not payload:  # e.g. a get on the robot's wildcard, which reaches every queryable
                raise ProtocolError(
                    "invalid", 'plan: the query needs a payload {"start": [..], "goal": [..]?}'
                )
            start, goal = proto.parse_plan_request(self._json(payload, key), self.dof)
            if isinstance(goal, dict):
                return PlanQuery(tuple(start), goal_pose=goal)
            return PlanQuery(tuple(start), None if goal is None else tuple(goal))
        if key == k.world:
            return WorldQuery()
        if key == k.config:
            return ConfigQuery()
        if key == k.cspace:
            return CSpaceQuery()
        raise ProtocolError("invalid", f"no queryable {key}")
