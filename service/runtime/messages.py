"""The messages the service sends: publications on its streams and query replies, typed, and
encoded in one place (the README's protocol section is their contract).

msgspec structs: a field cannot be misspelt or forgotten where a message is built, and the
encoder writes JSON without an intermediate dict.
"""

from __future__ import annotations

from typing import Any

import msgspec


class Message(msgspec.Struct, kw_only=True):
    """Any message the service sends."""


class Event(Message):
    key: str
    code: str
    detail: str


class Outcome(Message):
    key: str
    ref: str | None
    outcome: str
    world_version: int
    code: str | None = None
    detail: str | None = None


class Reason(Message):
    code: str
    detail: str


class Status(Message, omit_defaults=True):
    state: str
    world_version: int
    iteration: int
    mu: float
    obstacles: int
    reason: Reason | None = None  # why the arm's state cannot reach the goal now


class Path(Message):
    seq: int
    world_version: int
    goal: list[float]
    goal_id: str | None
    start: list[float]
    waypoints: list[list[float]]
    length: float
    iterations: int
    iterations_since_change: int  # the field's, since the world or goal change this path answers
    converged: bool
    trajectory: dict[str, list]
    duration: float
    planned_ms: float
    goal_pose: dict[str, Any] | None = None  # the pose request ``goal`` solves (a pose goal)
    # metres it keeps from every obstacle beyond the covering spheres: the margin, or less
    # (``min_clearance`` at the least) where it passes closer
    clearance: float | None = None


class World(Message):
    world_version: int
    obstacles: dict[str, dict[str, Any]]
    # what the arm holds: {id: {"link", obstacle fields in that link's frame}}
    attached: dict[str, dict[str, Any]] = msgspec.field(default_factory=dict)


class Config(Message):
    robot: str
    protocol: int
    urdf: str | None
    joints: list[str]  # every joint a path moves: every q on the wire is over these
    grid_joints: list[str]  # those on the field's grid; the others are carried along
    hold: dict[str, float]
    lower: list[float]  # per joint in ``joints``
    upper: list[float]
    cells: list[int]  # per grid joint
    params: dict[str, Any]
    joint_limits: dict[str, dict[str, float]]
    sphere_margin: float | None = None  # metres the planner keeps from obstacles where it can
    min_clearance: float | None = None  # metres it keeps at the least (closer ends, passages)


class CSpace(Message):
    shape: list[int]
    world_version: int
    occupied: str


class Error(Message):
    """A query's error reply."""

    code: str
    detail: str


_encoder = msgspec.json.Encoder()


def encode(message: Message) -> bytes:
    return _encoder.encode(message)


def as_dict(message: Message) -> dict[str, Any]:
    """The message as the JSON object a receiver decodes (for in-process readers: the view)."""
    out = msgspec.to_builtins(message)
    assert isinstance(out, dict)
    return out
