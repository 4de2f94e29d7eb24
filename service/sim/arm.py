"""A simulated arm that follows the planner's current path while the world changes.

This is the seed's dynamic claim end to end: every control step the world may change, the
planner replans from the arm's present configuration (warm), and the arm advances along the
newest path's trajectory, within the joint limits. PyBullet, on the URDF geometry, checks every
step.
"""

from __future__ import annotations

import time
from collections.abc import Callable
from dataclasses import dataclass, field

import numpy as np

from neuroplan.clients.motion import polyline_length, sample_trajectory
from neuroplan.service.planning.errors import PlanningError
from neuroplan.service.planning.planner import Planner


@dataclass
class Step:
    t: float
    q: np.ndarray
    world_version: int
    path_length: float
    iterations: int | None
    replan_ms: float
    held: bool  # no valid path this step: the arm waits where it is
    contact: bool


@dataclass
class FollowResult:
    steps: list[Step] = field(default_factory=list)
    reached: bool = False

    @property
    def collisions(self) -> int:
        return sum(s.contact for s in self.steps)

    @property
    def trajectory(self) -> np.ndarray:
        return np.array([s.q for s in self.steps])


def follow(
    planner: Planner,
    start,
    goal,
    world_at: Callable[[int], dict[str, dict]],
    bullet=None,
    dt: float = 0.1,
    max_steps: int = 400,
    max_iterations: int = 2000,
    on_step: Callable[[Step, np.ndarray], None] | None = None,
) -> FollowResult:
    """Drive the arm from start to goal along each adopted path's trajectory, in time;
    ``world_at(step)`` gives obstacles that changed."""
    q = np.asarray(start, dtype=float)
    qd = np.zeros_like(q)
    planner.set_goal(goal)
    out = FollowResult()
    current: np.ndarray | None = None  # the path being executed, from where it was adopted
    timing: dict | None = None  # its trajectory message
    elapsed = 0.0  # seconds along it
    version = -1
    for k in range(max_steps):
        for oid, obstacle in world_at(k).items():
            planner.put_obstacle(oid, obstacle)
            if bullet is not None:
                bullet.put(oid, obstacle)
        t0 = time.perf_counter()
        iterations, fresh = None, None
        try:
            r = planner.plan(q, max_iterations=max_iterations)
            if r.reached:
                iterations, fresh = r.iterations_to_valid, r
        except PlanningError:
            fresh = None  # start inside an inflated obstacle or no route for now
        replan_ms = (time.perf_counter() - t0) * 1e3
        # Like a controller: keep executing the trajectory in hand unless the world changed
        # under it or the planner found a clearly shorter path (timed only then: timing costs
        # more than the comparison); a new one starts at the arm's q and velocity.
        if fresh is not None and (
            timing is None
            or fresh.world_version != version
            or fresh.length < 0.99 * _length_left(timing, elapsed)
        ):
            current, version, elapsed = fresh.waypoints, fresh.world_version, 0.0
            timing = planner.trajectory(fresh.waypoints, qd).to_message()
        elif fresh is None and planner.world_version != version:
            current = timing = None  # the path in hand was planned for an older world: stop
            qd = np.zeros_like(q)
        held = timing is None
        if timing is not None:
            elapsed += dt
            q, qd = sample_trajectory(timing, elapsed)
        contact = bool(bullet is not None and bullet.in_collision(q))
        length = polyline_length(current) if current is not None else 0.0
        step = Step(
            k * dt, q.copy(), planner.world_version, length, iterations, replan_ms, held, contact
        )
        out.steps.append(step)
        if on_step is not None:
            on_step(step, current if current is not None else np.array([q]))
        if np.linalg.norm(q - np.asarray(goal)) < 1e-9:
            out.reached = True
            break
    return out


def _length_left(timing: dict, elapsed: float) -> float:
    """Joint-space length of a trajectory message's samples from ``elapsed`` on."""
    i = int(np.searchsorted(timing["t"], elapsed))
    return polyline_length(np.asarray(timing["q"])[max(i - 1, 0) :])
