"""The service's decisions, without any transport: typed commands in, publications out.

One loop owns this object (and so the Taichi state). The Zenoh adapter turns wire messages into
``commands`` and sends what ``apply``, ``answer`` and ``tick`` return; the core never sees
bytes. Every command is checked against the state before it can change anything, so a rejected
one leaves the world, its version and the goal as they were, and every command gets an outcome.
``source`` (the wire key, for the Zenoh adapter) and ``ref`` (the sender's order attachment)
only label the events and outcomes a command causes.
"""

from __future__ import annotations

import logging
import time
from dataclasses import dataclass, field

import numpy as np

from neuroplan.clients.protocol import ProtocolError
from neuroplan.service.planning.errors import PlanningError
from neuroplan.service.planning.planner import Planner
from neuroplan.service.planning.result import PlanResult
from neuroplan.service.runtime import holding, messages, snapshot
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
    Reply,
    ReportState,
    SetGoal,
    SetGoalPose,
    SetWorld,
    WorldQuery,
)
from neuroplan.service.runtime.fixed_contacts import FixedContactReports
from neuroplan.service.runtime.limits import Limits
from neuroplan.service.runtime.path_messages import PathMessages
from neuroplan.service.runtime.plan_queries import PlanQueries
from neuroplan.service.runtime.pose_goals import PoseGoals
from neuroplan.service.runtime.settings import ServeSettings
from neuroplan.service.runtime.status_reports import StatusReports
from neuroplan.service.runtime.wire_errors import error_reply, wire_error

log = logging.getLogger(__name__)

Output = tuple[str, messages.Message]  # (stream, message): one of protocol.STREAMS


@dataclass
class ServiceCore:
    """Built from the serve settings (``ServiceCore.from_settings``), where each default is."""

    planner: Planner
    robot_id: str
    tick_iterations: int  # field iterations per tick while planning
    plan_timeout_s: float
    status_period_s: float
    limits: Limits
    tick_s: float = 0.03  # the most time one tick's iterations take (ServeSettings.tick_s)
    state: np.ndarray | None = None
    state_velocity: np.ndarray | None = None  # what the arm reported with its state
    goal_id: str | None = None
    # Why the arm's state cannot reach the goal now (code, detail); planning resumes by itself
    # once a later input changes that.
    blocked: tuple[str, str] | None = None
    _changed_at: float = field(default_factory=time.perf_counter)
    _last_input: str = "start-up"  # the key of the last input that changed what is planned
    _last_path: tuple | None = None
    _valid_for: tuple | None = None  # (world version, goal, start) of the last valid path
    status: StatusReports = field(init=False)
    paths: PathMessages = field(init=False)
    plans: PlanQueries = field(init=False)
    poses: PoseGoals = field(init=False)
    contacts: FixedContactReports = field(default_factory=FixedContactReports)

    def __post_init__(self) -> None:
        self.paths = PathMessages(self.planner)
        self.plans = PlanQueries(
            self.planner,
            self.paths.message,
            self.tick_iterations,
            self.plan_timeout_s,
            self.tick_s,
        )
        self.poses = PoseGoals(self.planner)
        self.status = StatusReports(self.status_period_s)

    @classmethod
    def from_settings(cls, planner: Planner, settings: ServeSettings, robot_id: str) -> ServiceCore:
        return cls(
            planner,
            robot_id,
            settings.tick_iterations,
            settings.plan_timeout_s,
            settings.status_period_s,
            settings.limits,
            settings.tick_s,
        )

    # ------------------------------------------------------------------ outputs
    def event(self, key: str, code: str, detail: str) -> Output:
        log.warning("%s: %s: %s", key, code, detail)
        return ("events", messages.Event(key=key, code=code, detail=detail))

    def outcome(
        self,
        key: str,
        ref: str | None,
        outcome: str,
        code: str | None = None,
        detail: str | None = None,
        world_version: int | None = None,
    ) -> Output:
        """``world_version``: the version after this input (default: the planner's now)."""
        version = self.planner.world_version if world_version is None else world_version
        return (
            "outcomes",
            messages.Outcome(
                key=key,
                ref=ref,
                outcome=outcome,
                world_version=version,
                code=code,
                detail=detail,
            ),
        )

    def rejected(self, key: str, ref: str | None, code: str, detail: str) -> list[Output]:
        return [self.event(key, code, detail), self.outcome(key, ref, "rejected", code, detail)]

    # ------------------------------------------------------------------ inputs
    def world_changed(self, source: str, since: float) -> None:
        """What is planned changed (world or goal): ``planned_ms`` counts from ``since``, and
        whatever blocked the last plan is looked at again."""
        self._changed_at = since  # when the message arrived: planned_ms includes rasterizing
        self._last_input = source
        self.blocked = None

    def apply(self, command: InputCommand, source: str, ref: str | None = None) -> list[Output]:
        """Carry out one input command; its outcome names ``source`` and ``ref``."""
        arrived = time.perf_counter()
        try:
            changed, detail = self._apply(command)
        except (ProtocolError, PlanningError) as exc:
            err = wire_error(exc)
            return self.rejected(source, ref, err.code, err.detail)
        if changed:
            self.world_changed(source, arrived)
        else:
            self._last_input, self.blocked = source, None  # a new state: look again
        self.status.due = True  # one status at the end of the turn, however many inputs
        accepted = self.outcome(source, ref, "accepted", detail=detail)
        return [accepted, *self._fixed_contact_events(source)]

    def apply_puts(self, puts: list[tuple[PutObstacle, str, str | None]]) -> list[Output]:
        """Obstacle PUTs of distinct ids as one change (``Planner.put_obstacles``: one
        rasterization, one change of the field), each checked as ``apply`` checks it and given
        its own outcome, with the version it makes; a refused one changes nothing."""
        arrived, p = time.perf_counter(), self.planner
        out: list[Output] = []
        taken: list[tuple[PutObstacle, str, str | None]] = []
        for command, source, ref in puts:
            try:
                self._check_put(command.obstacle_id, {c.obstacle_id for c, _, _ in taken})
            except ProtocolError as exc:
                out += self.rejected(source, ref, exc.code, exc.detail)
                continue
            taken.append((command, source, ref))
        if not taken:
            return out
        base = p.world_version
        try:
            p.put_obstacles({c.obstacle_id: c.obstacle for c, _, _ in taken})
        except (ProtocolError, PlanningError):  # nothing changed: one at a time says which
            return out + [o for put in taken for o in self.apply(*put)]
        self.world_changed(last := taken[-1][1], arrived)
        self.status.due = True
        for n, (_, source, ref) in enumerate(taken, 1):
            out.append(self.outcome(source, ref, "accepted", world_version=base + n))
        sources = {c.obstacle_id: source for c, source, _ in taken}
        return out + self._fixed_contact_events(last, sources)

    def _check_put(self, oid: str, with_ids: set[str] | None = None) -> None:
        """ProtocolError if obstacle ``oid`` may not be put: the arm holds it, or the world
        is full (with the ids of ``with_ids``, taken before it, put too)."""
        p = self.planner
        if oid in p.attached:
            raise ProtocolError(
                "held", f"the arm holds {oid!r}: DELETE attached/{oid} to place it first"
            )
        held = len(p.cspace.obstacles.keys() | (with_ids or set()))
        if oid not in p.cspace.obstacles and held >= self.limits.max_obstacles:
            raise ProtocolError("too_large", f"the world already holds {held} obstacles, the limit")

    def _fixed_contact_events(
        self, source: str, sources: dict[str, str] | None = None
    ) -> list[Output]:
        """A ``touches_fixed_link`` event for each new contact (``FixedContactReports``), on
        the key that put the obstacle (``sources``: obstacle id -> key, where not ``source``)."""
        return [
            self.event((sources or {}).get(oid, source), "touches_fixed_link", detail)
            for oid, detail in self.contacts.news(self.planner)
        ]

    def _apply(self, command: InputCommand) -> tuple[bool, str | None]:
        """Whether the command changed the world or the goal, and what its outcome should
        say besides ``accepted``."""
        p = self.planner
        match command:
            case SetGoal(q, goal_id):
                self._set_live_goal(q, goal_id)
            case SetGoalPose(request, goal_id):
                self._set_live_goal(self.poses.solutions(request), goal_id)
            case ClearGoal():
                if (loan := self.plans.loan) is not None:
                    loan.live = None
                else:
                    p.clear_goal()
                self.goal_id = None
            case ReportState(q, qd):
                state = np.array(q)
                if not p.contains(state):
                    raise ProtocolError(
                        "out_of_range",
                        f"state {state.round(4).tolist()} rad is outside the joint ranges",
                    )
                self.state = state
                self.state_velocity = None if qd is None else np.array(qd)
                return False, None
            case ClearState():
                self.state = self.state_velocity = None
                return False, None
            case PutObstacle(oid, obstacle):
                self._check_put(oid)
                p.put_obstacle(oid, obstacle)
            case RemoveObstacle(oid):
                if oid not in p.cspace.obstacles:
                    raise ProtocolError("unknown_obstacle", f"no obstacle {oid!r}")
                p.remove_obstacle(oid)
            case SetWorld(obstacles):
                world, left_out = holding.without_held(p, obstacles)
                p.set_world(world)
                if left_out:
                    return True, f"left out {', '.join(left_out)}: the arm holds them"
            case Attach(held):
                holding.attach(p, held, self.limits.max_obstacles)
            case Detach(oid):
                lim = self.limits
                return True, holding.detach(p, oid, self.state, lim.max_obstacles, lim.max_points)
        return True, None

    def _set_live_goal(self, goal, goal_id: str | None) -> None:
        """Joint values or a pose's solutions as the goal (kept aside while a plan query
        borrows the field: the field's once the loan ends)."""
        if (loan := self.plans.loan) is not None:
            loan.live = self.planner.anchor_goal(goal)
        else:
            self.planner.set_goal(goal)
        self.goal_id = goal_id

    # ------------------------------------------------------------------ queries
    def answer(self, query: QueryCommand, reply: Reply, source: str) -> list[Output]:
        """Answer a query: at once, or (``plan``) when a valid path exists or time runs out."""
        match query:
            case WorldQuery():
                reply(True, snapshot.world(self.planner))
            case ConfigQuery():
                reply(True, snapshot.config(self.planner, self.robot_id))
            case CSpaceQuery():
                reply(True, snapshot.cspace(self.planner))
            case PlanQuery():
                return self._query_plan(query, reply, source)
        return []

    def _query_plan(self, query: PlanQuery, reply: Reply, source: str) -> list[Output]:
        try:
            pose = None if query.goal_pose is None else self.poses.solutions(query.goal_pose)
            self.plans.take(query, reply, self.goal_id, pose)
        except (ProtocolError, PlanningError) as exc:
            error = error_reply(exc)
            reply(False, error)
            return [self.event(source, error.code, error.detail)]
        return []

    @property
    def live_goal(self) -> np.ndarray | None:
        """The goal the arm is planned to (``PlanQueries.live_goal``)."""
        return self.plans.live_goal

    # ------------------------------------------------------------------ loop
    def state_name(self) -> str:
        if self.live_goal is None:
            return "no_goal"
        if self.blocked is not None:
            return "unreachable"
        if self.plans.loaned:
            return "planning"
        return "converged" if self.planner.converged else "planning"

    def status_outputs(self) -> list[Output]:
        """A status on change, after an accepted input, and at a low rate otherwise."""
        return self.status.outputs(self.state_name(), self.planner, self.blocked)

    @property
    def idle(self) -> bool:
        """Nothing to compute until the next message: the loop may block."""
        if self.plans.busy:
            return False
        if self.planner.goal is None or self.blocked is not None:
            return True
        return self.planner.converged

    def tick(self) -> list[Output]:
        out: list[Output] = []
        p = self.planner
        if not self.plans.loaned and p.goal is not None and self.blocked is None:
            if self.state is None:
                if not p.converged:
                    p.step(self.tick_iterations)
            else:
                try:
                    out += self._plan_from_state(self.state)
                except PlanningError as exc:  # e.g. an obstacle now covers the arm's state
                    err = wire_error(exc)
                    self.blocked = (err.code, err.detail)
                    out.append(
                        self.event(
                            self._last_input,
                            err.code,
                            f"{err.detail} (since {self._last_input}, world "
                            f"v{p.world_version}); planning resumes when that changes",
                        )
                    )
        if self.plans.busy:
            self.plans.advance(self.goal_id)
        return out + self.status_outputs()

    def _plan_from_state(self, start: np.ndarray) -> list[Output]:
        """First a valid path as soon as one exists, then improvements per tick; once the
        field has converged, the path from wherever the arm now is."""
        p = self.planner
        assert p.goal is not None
        if p.converged:
            return self._maybe_publish(p.path_from(start), start)
        key = (p.world_version, tuple(p.goal), tuple(start))
        until = "converged" if key == self._valid_for else "valid"
        r = p.plan(start, until=until, max_iterations=self.tick_iterations, max_seconds=self.tick_s)
        if r.reached:
            self._valid_for = key
        return self._maybe_publish(r, start)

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
        qd = self.state_velocity if start is self.state else None
        return [("path", self.paths.message(r, start, self._changed_at, self.goal_id, qd))]
