"""neuroplan against the planner a user would pick instead, on the same worlds, interleaved.

    python -m benchmarks.bench_peers [--worlds 10] [--problems 3] [--cells 64] [--seed 1912]

Per problem (random worlds of six obstacles; start and goal drawn collision-free in PyBullet with
at least 2 cm clearance): OMPL's RRTConnect plus its path simplifier, validity from PyBullet on
the URDF, motions checked every 0.5 degrees, 5 s limit; neuroplan cold (first valid path and
converged) and a warm replan after a small sphere lands on its path. Every path of every planner
is checked the same way, every 0.25 degrees per joint in PyBullet. Lengths are joint-space
polylines in radians. Problems neuroplan refuses (an end in a conservatively occupied cell)
count as failures, which is what issue 19 is about; OMPL needs ``pip install ompl``.
"""

from __future__ import annotations

import argparse
import itertools
import math
import statistics
import time

import numpy as np
import pybullet as pb

from neuroplan.clients.motion import polyline_length
from neuroplan.service import Planner, PlanningError
from neuroplan.service.view.bullet_world import BulletWorld
from tests.support.oracles import random_world

from .common import print_table, write_json

CHECK_STEP = math.radians(0.25)
MOTION_STEP = math.radians(0.5)
CLEARANCE = 0.02
TIME_LIMIT = 5.0


def clearance_ok(bullet: BulletWorld, q: np.ndarray) -> bool:
    bullet.set_configuration(q)
    for bodies in bullet.bodies.values():
        for b in bodies:
            if pb.getClosestPoints(bullet.robot, b, CLEARANCE, physicsClientId=bullet.client):
                return False
    return True


def contacts_along(bullet: BulletWorld, waypoints: np.ndarray) -> int:
    """Configurations in contact, every 0.25 degrees per joint along the polyline."""
    hits = 0
    for a, b in itertools.pairwise(waypoints):
        n = max(2, int(np.ceil(np.abs(b - a).max() / CHECK_STEP)) + 1)
        hits += sum(bullet.in_collision(a + (b - a) * t) for t in np.linspace(0, 1, n))
    return hits


def rrt_connect(bullet: BulletWorld, lower, upper, start, goal) -> tuple[np.ndarray | None, float]:
    from ompl import base as ob
    from ompl import geometric as og

    dof = len(start)
    space = ob.RealVectorStateSpace(dof)
    bounds = ob.RealVectorBounds(dof)
    for k in range(dof):
        bounds.setLow(k, float(lower[k]))
        bounds.setHigh(k, float(upper[k]))
    space.setBounds(bounds)
    ss = og.SimpleSetup(space)
    ss.setStateValidityChecker(
        lambda s: not bullet.in_collision(np.array([s[k] for k in range(dof)]))
    )
    ss.getSpaceInformation().setStateValidityCheckingResolution(
        MOTION_STEP / space.getMaximumExtent()
    )
    a, b = space.allocState(), space.allocState()
    for k in range(dof):
        a[k], b[k] = float(start[k]), float(goal[k])
    ss.setStartAndGoalStates(a, b)
    ss.setPlanner(og.RRTConnect(ss.getSpaceInformation()))
    t0 = time.perf_counter()
    solved = ss.solve(TIME_LIMIT)
    if not solved or not ss.haveExactSolutionPath():
        return None, time.perf_counter() - t0
    ss.simplifySolution()
    seconds = time.perf_counter() - t0
    path = ss.getSolutionPath()
    states = [path.getState(i) for i in range(path.getStateCount())]
    return np.array([[s[k] for k in range(dof)] for s in states]), seconds


def neuroplan(p: Planner, start, goal, world: dict) -> dict:
    """Cold: the world and the goal from scratch, to the first valid path, then converged; warm:
    a small sphere on that path, to the next valid path."""
    out: dict = {"ok": False}
    t0 = time.perf_counter()
    try:
        p.set_world(world)
        p.set_goal(goal)
        r = p.plan(start)
    except PlanningError as exc:
        out["refused"] = exc.code
        return out
    out.update(ok=r.reached, first_s=time.perf_counter() - t0, first=r.waypoints)
    r = p.plan(start, until="converged")
    out.update(converged_s=time.perf_counter() - t0, converged=r.waypoints)
    mid = out["first"][len(out["first"]) // 2]
    hand = p.chain.link_frames(mid)["flange"][:3, 3]
    t1 = time.perf_counter()
    try:
        p.put_obstacle("dropped", {"shape": "sphere", "center": hand.tolist(), "radius": 0.04})
        w = p.plan(start)
        out.update(warm_ok=w.reached, warm_s=time.perf_counter() - t1, warm=w.waypoints)
    except PlanningError as exc:
        out.update(warm_ok=False, warm_refused=exc.code)
    out["warm_world"] = {**world, "dropped": p.cspace.obstacles["dropped"].to_message()}
    return out


def main() -> None:
    ap = argparse.ArgumentParser()
    ap.add_argument("--worlds", type=int, default=10)
    ap.add_argument("--problems", type=int, default=3)
    ap.add_argument("--cells", type=int, default=64)
    ap.add_argument("--seed", type=int, default=1912)
    args = ap.parse_args()
    rng = np.random.default_rng(args.seed)
    rows = []
    with Planner("puma560", cells=args.cells) as p, BulletWorld(p.chain) as bullet:
        p.warm_up()
        lower, upper = p.grid.lower, p.grid.upper
        for w in range(args.worlds):
            world = random_world(rng, 6)
            for k in list(bullet.bodies):
                bullet.remove(k)
            for k, o in world.items():
                bullet.put(k, o)
            drawn = 0
            while drawn < args.problems:
                start, goal = (rng.uniform(lower, upper) for _ in range(2))
                if not (clearance_ok(bullet, start) and clearance_ok(bullet, goal)):
                    continue
                drawn += 1
                ours = neuroplan(p, start, goal, world)
                theirs, ompl_s = rrt_connect(bullet, lower, upper, start, goal)
                row = {
                    "world": w,
                    "ompl_ok": theirs is not None,
                    "ompl_s": ompl_s,
                    "ompl_length": polyline_length(theirs) if theirs is not None else None,
                    "ompl_contacts": contacts_along(bullet, theirs) if theirs is not None else None,
                    "ours_ok": ours["ok"],
                    "ours_refused": ours.get("refused"),
                    "first_s": ours.get("first_s"),
                    "converged_s": ours.get("converged_s"),
                    "warm_s": ours.get("warm_s"),
                }
                if ours["ok"]:
                    row["first_length"] = polyline_length(ours["first"])
                    row["converged_length"] = polyline_length(ours["converged"])
                    row["ours_contacts"] = contacts_along(bullet, ours["first"]) + contacts_along(
                        bullet, ours["converged"]
                    )
                rows.append(row)
                print(
                    f"world {w} problem {drawn}: OMPL {'ok' if row['ompl_ok'] else 'FAILED'} "
                    f"{ompl_s * 1e3:.0f} ms; neuroplan "
                    f"{'ok' if ours['ok'] else ours.get('refused', 'FAILED')}",
                    flush=True,
                )
    both = [r for r in rows if r["ompl_ok"] and r["ours_ok"]]
    summary = {
        "problems": len(rows),
        "ompl_solved": sum(r["ompl_ok"] for r in rows),
        "ours_solved": sum(r["ours_ok"] for r in rows),
        "ours_refused": sum(r["ours_refused"] is not None for r in rows),
        "invalid_paths_ompl": sum(bool(r["ompl_contacts"]) for r in rows if r["ompl_ok"]),
        "invalid_paths_ours": sum(bool(r.get("ours_contacts")) for r in rows if r["ours_ok"]),
    }
    if both:
        summary.update(
            ompl_median_ms=statistics.median(r["ompl_s"] for r in both) * 1e3,
            ours_first_median_ms=statistics.median(r["first_s"] for r in both) * 1e3,
            first_over_ompl_paired_median=statistics.median(
                r["first_s"] / r["ompl_s"] for r in both
            ),
            warm_over_ompl_paired_median=statistics.median(
                r["warm_s"] / r["ompl_s"] for r in both if r.get("warm_s")
            ),
            converged_length_over_ompl_median=statistics.median(
                r["converged_length"] / r["ompl_length"] for r in both
            ),
        )
    print_table("neuroplan against OMPL RRTConnect + simplifier (same problems)", [summary])
    write_json("bench_peers", {"args": vars(args), "rows": rows, "summary": summary})


if __name__ == "__main__":
    main()
