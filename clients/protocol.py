"""neuroplan's Zenoh protocol v1 (the README's protocol section): keys, payloads, validation,
errors.

Pure Python + NumPy: outside programs and our client use it without Taichi or PyBullet.
JSON payloads, SI units, radians.
"""

from __future__ import annotations

import base64
import difflib
import json
import math
import re
from typing import Any

import numpy as np

PROTOCOL_VERSION = 1
DEFAULT_ROBOT = "puma560"
DEFAULT_ENDPOINT = "tcp/127.0.0.1:7447"
MAX_PAYLOAD_BYTES = 4 * 1024 * 1024

ERROR_CODES = (
    "invalid",
    "out_of_range",
    "start_in_collision",
    "goal_in_collision",
    "unreachable",
    "timeout",
    "no_goal",
    "no_solution",
    "unknown_obstacle",
    "unknown_attached",
    "unknown_link",
    "held",
    "too_large",
    "rate_limited",
    "busy",
    "contact",
)
STATES = ("no_goal", "planning", "converged", "unreachable")
# What the service publishes, each on neuroplan/<robot>/<stream>.
STREAMS = ("path", "status", "events", "outcomes")
# What became of one PUT or DELETE (published on ``outcomes``): applied, refused, or superseded
# by a later write to the same key before it was applied.
OUTCOMES = ("accepted", "rejected", "coalesced")


class ProtocolError(ValueError):
    """A message that breaks the protocol; ``code`` is one of ERROR_CODES."""

    def __init__(self, code: str, detail: str):
        super().__init__(f"{code}: {detail}")
        self.code = code
        self.detail = detail


def prefix(robot: str = DEFAULT_ROBOT) -> str:
    return f"neuroplan/{robot}"


class Keys:
    """Every key expression of one robot's service."""

    def __init__(self, robot: str = DEFAULT_ROBOT):
        p = prefix(robot)
        self.goal = f"{p}/goal"
        self.state = f"{p}/state"
        self.obstacles = f"{p}/obstacles"
        self.obstacle_any = f"{p}/obstacles/**"
        self.attached = f"{p}/attached"
        self.attached_any = f"{p}/attached/**"
        self.world = f"{p}/world"
        self.path = f"{p}/path"
        self.status = f"{p}/status"
        self.events = f"{p}/events"
        self.plan = f"{p}/plan"
        self.config = f"{p}/config"
        self.cspace = f"{p}/cspace"
        self.alive = f"{p}/alive"
        self.outcomes = f"{p}/outcomes"

    def obstacle(self, obstacle_id: str) -> str:
        validate_obstacle_id(obstacle_id)
        return f"{self.obstacles}/{obstacle_id}"

    def attachment(self, object_id: str) -> str:
        """The key of one held object (its id is an obstacle id: picked from the world)."""
        validate_obstacle_id(object_id)
        return f"{self.attached}/{object_id}"


def valid_robot_id(robot_id: str) -> bool:
    """Whether an id can be one chunk of a key expression (no '/', wildcards or spaces)."""
    return bool(re.fullmatch(r"[A-Za-z0-9_.\-]+", robot_id))


def validate_obstacle_id(obstacle_id: str) -> str:
    if (
        not obstacle_id
        or any(c in obstacle_id for c in "*$?#")
        or obstacle_id.startswith("/")
        or obstacle_id.endswith("/")
        or "//" in obstacle_id
    ):
        raise ProtocolError("invalid", f"obstacle id {obstacle_id!r} is not a valid key chunk")
    return obstacle_id


def pack_order(source: str, seq: int) -> bytes:
    """The attachment that says where a message stands in its sender's sequence.

    Zenoh keeps order per publisher, not across keys or between puts and queries, and a
    receiver hands each of its subscriptions and queryables to a thread of its own. With
    ``<source>/<seq>`` (a sender id, a count from 0 over all its puts, deletes and queries)
    the service restores one client's order: a query sees the writes sent before it, and an
    obstacle written after a world PUT is not replaced by it."""
    return f"{source}/{seq}".encode()


def order_ref(order: tuple[str, int] | None) -> str | None:
    """The ``ref`` an outcome echoes: the order attachment as the sender wrote it."""
    return None if order is None else f"{order[0]}/{order[1]}"


def parse_order(attachment: bytes | None) -> tuple[str, int] | None:
    """``(source, seq)``, or None for a message without one (any plain Zenoh program's) or
    with one that is not ours: ordering is a courtesy, never a reason to refuse input."""
    if not attachment or len(attachment) > 128:
        return None
    try:
        source, _, seq = attachment.decode().rpartition("/")
    except UnicodeDecodeError:
        return None
    if not source or not (seq.isascii() and seq.isdigit()):
        return None
    return source, int(seq)


def encode(payload: Any) -> bytes:
    return json.dumps(payload, separators=(",", ":"), allow_nan=False).encode()


def _reject_constant(name: str):
    raise ValueError(f"{name} is not valid JSON")


def decode(data: bytes, what: str = "payload", limit: int | None = MAX_PAYLOAD_BYTES) -> Any:
    """JSON from a payload; ``limit`` None where the size was checked before."""
    if limit is not None and len(data) > limit:
        raise ProtocolError("too_large", f"{what} of {len(data)} bytes exceeds {limit}")
    try:
        return json.loads(data.decode("utf-8"), parse_constant=_reject_constant)
    except (UnicodeDecodeError, ValueError, RecursionError) as exc:
        raise ProtocolError("invalid", f"{what} is not JSON: {exc}") from None


def joint_vector(value: Any, field: str, dof: int | None = None) -> list[float]:
    if not isinstance(value, list) or not value:
        raise ProtocolError("invalid", f"{field}: expected a list of joint values (radians)")
    out = []
    for v in value:
        if isinstance(v, bool) or not isinstance(v, (int, float)) or not math.isfinite(v):
            raise ProtocolError("invalid", f"{field}: joint values must be finite numbers")
        out.append(float(v))
    if dof is not None and len(out) != dof:
        raise ProtocolError("invalid", f"{field}: expected {dof} joint values, got {len(out)}")
    return out


def did_you_mean(word: str, known) -> str:
    """`` (did you mean 'x'?)`` for the known word closest to a typo, or nothing."""
    close = difflib.get_close_matches(str(word), sorted(known), n=1, cutoff=0.6)
    return f" (did you mean {close[0]!r}?)" if close else ""


def expect_object(msg: Any, what: str, allowed: set[str]) -> dict:
    """A JSON object with no field outside ``allowed``: an unknown field is named before any
    missing one, since a typo is the likely cause of both."""
    if not isinstance(msg, dict):
        raise ProtocolError("invalid", f"{what}: expected a JSON object")
    unknown = sorted(set(msg) - allowed)
    if unknown:
        raise ProtocolError(
            "invalid",
            f"{what}: unknown field {unknown[0]!r}{did_you_mean(unknown[0], allowed)}",
        )
    return msg


DEFAULT_TOLERANCE = {"position": 0.005, "angle": 0.05}  # metres, radians


def parse_goal(msg: Any, dof: int) -> tuple[list[float] | dict, str | None]:
    """The goal's joint values, or its pose request (``parse_pose``), and its id."""
    msg = expect_object(msg, "goal", {"q", "id", "pose", "tolerance"})
    goal_id = msg.get("id")
    if goal_id is not None and not isinstance(goal_id, str):
        raise ProtocolError("invalid", "goal: 'id' must be a string")
    if "pose" in msg:
        if "q" in msg:
            raise ProtocolError("invalid", "goal: give 'q' or 'pose', not both")
        return parse_pose(msg, "goal"), goal_id
    if "q" not in msg:
        raise ProtocolError("invalid", "goal: missing field 'q' (or 'pose')")
    if "tolerance" in msg:
        raise ProtocolError("invalid", "goal: 'tolerance' goes with 'pose'")
    return joint_vector(msg["q"], "goal.q", dof), goal_id


def _numbers(value: Any, field: str, n: int) -> list[float]:
    ok = isinstance(value, list) and len(value) == n
    if not ok or any(isinstance(v, bool) or not isinstance(v, (int, float)) for v in value):
        raise ProtocolError("invalid", f"{field}: expected a list of {n} numbers")
    if not all(math.isfinite(v) for v in value):
        raise ProtocolError("invalid", f"{field}: values must be finite")
    return [float(v) for v in value]


def pose_request(link: str, position, quat=None) -> dict[str, Any]:
    """A pose goal's ``pose`` field."""
    pose: dict[str, Any] = {"link": link, "position": [float(v) for v in position]}
    if quat is not None:
        pose["quat"] = [float(v) for v in quat]
    return pose


def pose_goal(link: str, position, quat=None, tolerance=None, goal_id=None) -> dict[str, Any]:
    """A ``goal`` PUT's payload for a pose of ``link``."""
    msg: dict[str, Any] = {"pose": pose_request(link, position, quat)}
    if tolerance is not None:
        msg["tolerance"] = dict(tolerance)
    if goal_id is not None:
        msg["id"] = goal_id
    return msg


def parse_pose(msg: dict, what: str) -> dict:
    """``{"pose": {"link", "position", "quat"?}, "tolerance": {"position", "angle"}?}``
    checked and completed: the quaternion normalized, the default tolerances filled in."""
    pose = expect_object(msg["pose"], f"{what}.pose", {"link", "position", "quat"})
    link = pose.get("link")
    if not isinstance(link, str) or not link:
        raise ProtocolError("invalid", f"{what}.pose.link: expected a link name")
    if "position" not in pose:
        raise ProtocolError("invalid", f"{what}.pose: missing field 'position'")
    clean: dict[str, Any] = {
        "link": link,
        "position": _numbers(pose["position"], f"{what}.pose.position", 3),
    }
    if "quat" in pose:
        quat = np.array(_numbers(pose["quat"], f"{what}.pose.quat", 4))
        if np.linalg.norm(quat) < 1e-9:
            raise ProtocolError("invalid", f"{what}.pose.quat: zero quaternion")
        clean["quat"] = (quat / np.linalg.norm(quat)).tolist()
    tol = expect_object(msg.get("tolerance", {}), f"{what}.tolerance", set(DEFAULT_TOLERANCE))
    tolerance = {**DEFAULT_TOLERANCE}
    for k, v in tol.items():
        if isinstance(v, bool) or not isinstance(v, (int, float)) or not 0 < v < math.inf:
            raise ProtocolError("invalid", f"{what}.tolerance.{k}: expected a number > 0")
        tolerance[k] = float(v)
    return {"pose": clean, "tolerance": tolerance}


def parse_state(msg: Any, dof: int) -> tuple[list[float], list[float] | None]:
    """The configuration, and the joint velocities (rad/s) when the arm reports them."""
    msg = expect_object(msg, "state", {"q", "qd"})
    if "q" not in msg:
        raise ProtocolError("invalid", "state: missing field 'q'")
    qd = joint_vector(msg["qd"], "state.qd", dof) if "qd" in msg else None
    return joint_vector(msg["q"], "state.q", dof), qd


def parse_plan_request(msg: Any, dof: int) -> tuple[list[float], list[float] | dict | None]:
    """The start, and the goal: joint values, a pose request (``parse_pose``) or None."""
    msg = expect_object(msg, "plan", {"start", "goal"})
    if "start" not in msg:
        raise ProtocolError("invalid", "plan: missing field 'start'")
    goal: list[float] | dict | None = None
    if isinstance(msg.get("goal"), dict):
        goal_msg = expect_object(msg["goal"], "plan.goal", {"pose", "tolerance"})
        if "pose" not in goal_msg:
            raise ProtocolError("invalid", "plan.goal: missing field 'pose'")
        goal = parse_pose(goal_msg, "plan.goal")
    elif "goal" in msg:
        goal = joint_vector(msg["goal"], "plan.goal", dof)
    return joint_vector(msg["start"], "plan.start", dof), goal


def pack_occupancy(occupied: np.ndarray) -> str:
    bits = np.packbits(np.asarray(occupied, dtype=bool).reshape(-1))
    return base64.b64encode(bits.tobytes()).decode()


def unpack_occupancy(data: str, shape) -> np.ndarray:
    bits = np.unpackbits(np.frombuffer(base64.b64decode(data), dtype=np.uint8))
    n = int(np.prod(shape))
    return bits[:n].astype(bool).reshape(shape)
