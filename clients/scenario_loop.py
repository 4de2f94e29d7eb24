"""A scenario client: a simulated arm that drives a running service, as a task layer would.

Each cycle has two legs. Out: the seed scenario's world (the open box and the plane), the goal
[170, -45, 80] deg. Back: an empty world, the start as the goal, and a sphere that perception
"sees" crossing the arm's way in 20 steps. On both legs the arm moves along the newest path at a
fixed joint speed and reports its state every control step; the service replans from there.
Only the protocol is used, so this is also an example of a client program.
"""

from __future__ import annotations

import logging
import time
from collections.abc import Callable, Iterator
from dataclasses import dataclass

import numpy as np

from .client import PlannerClient
from .errors import PlannerError
from .motion import sample_trajectory
from .scenarios import seed_crossing, seed_scenario

log = logging.getLogger(__name__)

ARRIVED_RAD = 1e-6


@dataclass
class LegResult:
    cycle: int
    leg: str
    reached: bool
    steps: int
    paths: int  # distinct paths adopted
    held_steps: int  # steps without a path for the arm's current state
    seconds: float
    problem: str = ""  # why the leg was given up: the service's events on our inputs


def drive_leg(
    client: PlannerClient,
    cycle: int,
    leg: str,
    start,
    goal,
    world: dict[str, dict],
    moving: Callable[[int], dict[str, dict]] | None = None,
    dt: float = 0.1,
    max_steps: int = 600,
    path_timeout: float = 10.0,
) -> LegResult:
    """Move the simulated arm from start to goal along the trajectory of the service's path,
    in time, waiting each step for the path from the state (and velocity) it just reported."""
    t0 = time.monotonic()
    goal_id = f"{leg}-{cycle}"
    paths, events = client.subscribe("path"), client.subscribe("events")
    rejected = ("goal", "world")

    def refused() -> str:
        """An events message saying the service refused the goal or the world."""
        while True:
            try:
                e = events.next(timeout=0)
            except PlannerError:
                return ""
            if e["key"].rsplit("/", 1)[-1] in rejected:
                return f"{e['key']}: {e['code']}: {e['detail']}"

    try:
        client.set_world(world)
        q = np.asarray(start, dtype=float)
        client.report_state(q)
        client.set_goal(goal, goal_id)
        qd = np.zeros_like(q)
        timing, elapsed, version, adopted, held, last_seq = None, 0.0, -1, 0, 0, -1
        for step in range(max_steps):
            for oid, seen in (moving(step) if moving is not None else {}).items():
                client.put_obstacle(oid, seen, wait=False)  # perception: at its own rate
            client.report_state(q, qd=qd, wait=False)
            start_q, after = q.copy(), last_seq

            def fresh(m: dict, s: np.ndarray = start_q, n: int = after) -> bool:
                """A path for this goal, newer than the last adopted, from where the arm is."""
                return bool(
                    m["goal_id"] == goal_id
                    and m["seq"] > n
                    and np.allclose(m["start"], s, atol=1e-9)
                )

            try:
                msg = paths.wait(fresh, timeout=path_timeout)
                last_seq = msg["seq"]
                if timing is None or msg["world_version"] != version:
                    timing, elapsed, version = msg["trajectory"], 0.0, msg["world_version"]
                    adopted += 1
            except PlannerError:  # no path from here for now (e.g. the sphere is on the arm)
                timing, qd = None, np.zeros_like(q)
                problem = refused()
                if problem:
                    return LegResult(
                        cycle, leg, False, step + 1, adopted, held, time.monotonic() - t0, problem
                    )
            if timing is None:
                held += 1
                time.sleep(dt)
                continue
            elapsed += dt
            q, qd = sample_trajectory(timing, elapsed)
            if np.linalg.norm(q - np.asarray(goal)) < ARRIVED_RAD:
                return LegResult(cycle, leg, True, step + 1, adopted, held, time.monotonic() - t0)
            time.sleep(dt)
        return LegResult(cycle, leg, False, max_steps, adopted, held, time.monotonic() - t0)
    finally:
        paths.close()
        events.close()


def run_cycles(
    client: PlannerClient, cycles: int | None = None, dt: float = 0.1
) -> Iterator[LegResult]:
    """Forever (``cycles=None``) or ``cycles`` times: out through the seed world, back past
    the moving sphere."""
    sc = seed_scenario()
    n = 0
    while cycles is None or n < cycles:
        yield drive_leg(client, n, "seed", sc.start, sc.goal, sc.obstacles, dt=dt)
        yield drive_leg(client, n, "moving", sc.goal, sc.start, {}, moving=seed_crossing(), dt=dt)
        n += 1
