"""The service's decisions, without any transport: typed commands in, publications out.

One loop owns this object (and so the Taichi state). The Zenoh adapter turns wire messages into
``commands`` and sends what ``tick`` returns; the core never sees bytes. Every command is
checked against the state before it can change anything, so a rejected one leaves the world,
its version and the goal as they were. ``source`` (the wire key, for the Zenoh adapter) only
labels the events a command causes.
"""

from __future__ import annotations

import contextlib
import logging
import time
from dataclasses import dataclass, field

import numpy as np

from neuroplan.clients import protocol as proto
from neuroplan.clients.protocol import ProtocolError
from neuroplan.service.cspace.obstacles import parse_obstacle
from neuroplan.service.planning.errors import PlanningError, Unreachable
from neuroplan.service.planning.planner import Planner
from neuroplan.service.planning.result import PlanResult
from neuroplan.service.runtime.commands import (
    ClearGoal,
    ClearState,
    ConfigQuery,
    CSpaceQuery,
    InputCommand,
    PlanQuery,
    PutObstacle,
    QueryCommand,
    RemoveObstacle,
    Reply,
    ReportState,
    SetGoal,
    SetWorld,
    WorldQuery,
)
from neuroplan.service.runtime.limits import Limits
from neuroplan.service.runtime.settings import ServeSettings

log = logging.getLogger(__name__)

Output = tuple[str, dict]  # ("path" | "status" | "events", payload)


@dataclass
class PendingPlan:
    reply: Reply
    start: np.ndarray
    deadline: float


@dataclass
class ServiceCore:
    """Built from the serve settings (``ServiceCore.from_settings``), where each default is."""

    planner: Planner
    robot_id: str
    tick_iterations: int  # field iterations per tick while planning
    plan_timeout_s: float
    status_period_s: float
    limits: Limits
    state: np.ndarray | None = None
    goal_id: str | None = None
    seq: int = 0
    _changed_at: float = field(default_factory=time.perf_counter)
    _last_path: tuple | None = None
    _valid_for: tuple | None = None  # (world version, goal, start) of the last valid path
    _last_status: tuple | None = None
    _last_status_t: float = 0.0
    _status_due: bool = False
    _unreachable: bool = False
    _pending: list[PendingPlan] = field(default_factory=list)

    @classmethod
    def from_settings(cls, planner: Planner, settings: ServeSettings) -> ServiceCore:
        return cls(
            planner,
            settings.robot,
            settings.tick_iterations,
            settings.plan_timeout_s,
            settings.status_period_s,
            settings.limits,
        )

    # ------------------------------------------------------------------ inputs
    def event(self, key: str, code: str, detail: str) -> Output:
        log.warning("rejected %s: %s: %s", key, code, detail)
        return ("events", {"key": key, "code": code, "detail": detail})

    def _changed(self, since: float) -> None:
        self._changed_at = since  # when the message arrived: planned_ms includes rasterizing
        self._unreachable = False

    def apply(self, command: InputCommand, source: str) -> list[Output]:
        """Carry out one input command; a rejection becomes one event naming ``source``."""
        arrived = time.perf_counter()
        try:
            changed = self._apply(command)
        except ProtocolError as exc:
            return [self.event(source, exc.code, exc.detail)]
        if changed:
            self._changed(arrived)
        self._status_due = True  # one status at the end of the turn, however many inputs
        return []

    def _apply(self, command: InputCommand) -> bool:
        """True when the command changed the world or the goal."""
        p = self.planner
        match command:
            case SetGoal(q, goal_id):
                p.set_goal(q)
                self.goal_id = goal_id
            case ClearGoal():
                p.clear_goal()
                self.goal_id = None
            case ReportState(q):
                state = np.array(q)
                if not p.grid.contains(state):
                    raise ProtocolError(
                        "out_of_range",
                        f"state {state.round(4).tolist()} rad is outside the joint ranges",
                    )
                self.state = state
                self._unreachable = False
                return False
            case ClearState():
                self.state = None
                return False
            case PutObstacle(oid, obstacle):
                held = p.cspace.obstacles
                if oid not in held and len(held) >= self.limits.max_obstacles:
                    raise ProtocolError(
                        "too_large", f"the world already holds {len(held)} obstacles, the limit"
                    )
                p.put_obstacle(oid, obstacle)
            case RemoveObstacle(oid):
                if oid not in p.cspace.obstacles:
                    raise ProtocolError("unknown_obstacle", f"no obstacle {oid!r}")
                p.remove_obstacle(oid)
            case SetWorld(obstacles):
                p.set_world(obstacles)
        return True

    # ------------------------------------------------------------------ persistence
    def persistent_state(self) -> dict:
        """What must survive a crash: the world with its version, and the goal (the arm's
        state is live data and is not kept)."""
        p = self.planner
        return {
            "world_version": p.world_version,
            "obstacles": {k: o.to_message() for k, o in p.cspace.obstacles.items()},
            "goal": None if p.goal is None else [float(v) for v in p.goal],
            "goal_id": self.goal_id,
        }

    def persistent_key(self) -> tuple:
        """Changes exactly when ``persistent_state`` does, and costs nothing to compute."""
        p = self.planner
        return (p.world_version, None if p.goal is None else tuple(p.goal), self.goal_id)

    def restore(self, saved: dict) -> None:
        """Back to a saved state; versions continue from the saved one."""
        p = self.planner
        p.set_world(
            {k: parse_obstacle(o, self.limits.max_points) for k, o in saved["obstacles"].items()}
        )
        p.world_version = int(saved["world_version"])
        if saved.get("goal") is not None:
            try:
                p.set_goal(saved["goal"])
                self.goal_id = saved.get("goal_id")
            except PlanningError as exc:  # e.g. another grid in the config this time
                log.warning("saved goal not restored: %s", exc)
        self._changed(time.perf_counter())

    # ------------------------------------------------------------------ queries
    def query_config(self) -> dict:
        p = self.planner
        return {
            "robot": self.robot_id,
            "protocol": proto.PROTOCOL_VERSION,
            "urdf": p.chain.robot.urdf,
            "joints": list(p.chain.planned),
            "lower": p.grid.lower.tolist(),
            "upper": p.grid.upper.tolist(),
            "cells": list(p.grid.cells),
            "params": {**p.params.__dict__},
        }

    def query_world(self) -> dict:
        return {
            "world_version": self.planner.world_version,
            "obstacles": {k: o.to_message() for k, o in self.planner.cspace.obstacles.items()},
        }

    def query_cspace(self) -> dict:
        return {
            "shape": list(self.planner.grid.cells),
            "world_version": self.planner.world_version,
            "occupied": proto.pack_occupancy(self.planner.occupied),
        }

    def answer(self, query: QueryCommand, reply: Reply, source: str) -> list[Output]:
        """Answer a query: at once, or (``plan``) when a valid path exists or time runs out."""
        match query:
            case WorldQuery():
                reply(True, self.query_world())
            case ConfigQuery():
                reply(True, self.query_config())
            case CSpaceQuery():
                reply(True, self.query_cspace())
            case PlanQuery():
                return self._query_plan(query, reply, source)
        return []

    def _query_plan(self, query: PlanQuery, reply: Reply, source: str) -> list[Output]:
        try:
            start = np.array(query.start)
            self.planner.start_cell(start)  # in range and free, or a typed error
            goal = query.goal
            if goal is not None and (
                self.planner.goal is None or not np.allclose(goal, self.planner.goal)
            ):
                self.planner.set_goal(goal)
                self.goal_id = None
                self._changed(time.perf_counter())
            if self.planner.goal is None:
                raise ProtocolError("no_goal", "no goal is set and the query names none")
            if not self.planner.reachable(self.planner.grid.cell_of(start)):
                raise Unreachable("the goal is not connected to the start through free cells")
        except ProtocolError as exc:
            reply(False, {"code": exc.code, "detail": exc.detail})
            return [self.event(source, exc.code, exc.detail)]
        self._pending.append(PendingPlan(reply, start, time.perf_counter() + self.plan_timeout_s))
        self._answer_pending()
        return []

    def _answer_pending(self) -> None:
        now = time.perf_counter()
        still = []
        for q in self._pending:
            r = self.planner.path_from(q.start)
            if r.reached:
                q.reply(True, self._path_payload(r, q.start))
            elif now > q.deadline:
                q.reply(
                    False,
                    {"code": "timeout", "detail": f"no valid path within {self.plan_timeout_s} s"},
                )
            else:
                still.append(q)
        self._pending = still

    # ------------------------------------------------------------------ loop
    def _path_payload(self, r: PlanResult, start) -> dict:
        return {
            "seq": self.seq,
            "world_version": r.world_version,
            "goal": r.goal.tolist(),
            "goal_id": self.goal_id,
            "start": list(map(float, start)),
            "waypoints": r.waypoints.tolist(),
            "length": r.length,
            "iterations": r.iterations,
            "converged": r.converged,
            "planned_ms": (time.perf_counter() - self._changed_at) * 1e3,
        }

    def state_name(self) -> str:
        if self.planner.goal is None:
            return "no_goal"
        if self._unreachable:
            return "unreachable"
        return "converged" if self.planner.converged else "planning"

    def status_outputs(self) -> list[Output]:
        """A status on change, after an accepted input, and at a low rate otherwise."""
        p = self.planner
        key = (self.state_name(), p.world_version, len(p.cspace.obstacles))
        now = time.perf_counter()
        if (
            not self._status_due
            and key == self._last_status
            and now - self._last_status_t < self.status_period_s
        ):
            return []
        self._last_status, self._last_status_t, self._status_due = key, now, False
        return [
            (
                "status",
                {
                    "state": key[0],
                    "world_version": p.world_version,
                    "iteration": p.iterations,
                    "mu": p.mu,
                    "obstacles": key[2],
                },
            )
        ]

    @property
    def idle(self) -> bool:
        """Nothing to compute until the next message: the loop may block."""
        if self._pending:
            return False
        if self.planner.goal is None or self._unreachable:
            return True
        return self.planner.converged

    def tick(self) -> list[Output]:
        out: list[Output] = []
        p = self.planner
        if p.goal is not None and not self._unreachable and not p.converged:
            start = self.state
            if start is None:
                p.step(self.tick_iterations)
            else:
                try:
                    # First a valid path as soon as one exists, then improvements per tick.
                    key = (p.world_version, tuple(p.goal), tuple(start))
                    until = "converged" if key == self._valid_for else "valid"
                    r = p.plan(start, until=until, max_iterations=self.tick_iterations)
                    if r.reached:
                        self._valid_for = key
                    out += self._maybe_publish(r, start)
                except Unreachable as exc:
                    self._unreachable = True
                    out.append(self.event(proto.Keys(self.robot_id).state, exc.code, exc.detail))
                except PlanningError as exc:
                    self.state = None  # e.g. the arm's state is inside an obstacle
                    out.append(self.event(proto.Keys(self.robot_id).state, exc.code, exc.detail))
        elif p.goal is not None and self.state is not None and not self._unreachable:
            with contextlib.suppress(PlanningError):
                out += self._maybe_publish(p.path_from(self.state), self.state)
        if self._pending:
            self._answer_pending()
        return out + self.status_outputs()

    def _maybe_publish(self, r: PlanResult, start) -> list[Output]:
        if not r.reached:
            return []
        key = (
            r.world_version,
            tuple(r.goal.round(12)),
            tuple(np.asarray(start).round(12)),
            r.cells.tobytes(),
            r.converged,
        )
        if key == self._last_path:
            return []
        self._last_path = key
        self.seq += 1
        return [("path", self._path_payload(r, start))]
