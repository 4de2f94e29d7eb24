"""neuroplan against the planners a user would pick instead, on the same worlds, interleaved.

    python -m benchmarks.bench_peers [--worlds 10] [--problems 3] [--cells 64] [--seed 1912]

Per problem (random worlds of six obstacles; start and goal drawn collision-free in PyBullet with
at least 2 cm clearance), in one process:

* OMPL's RRTConnect plus its path simplifier, and BIT* (asymptotically optimal, path length
  objective) given neuroplan's converged time; validity from PyBullet on the URDF, motions
  checked every 0.5 degrees, 5 s limit;
* neuroplan cold (world and goal from scratch to the first valid path, then converged) and two
  warm replans from the converged field: a 4 cm sphere dropped on the path (at the flange,
  halfway along it), and the obstacle nearest that point moved 5 cm towards it.

Every path of every planner is checked the same way, every 0.25 degrees per joint in PyBullet.
Lengths are joint-space polylines in radians, also against the grid optimum (Dijkstra over the
free cells between the ends' cells, plus the straight joins of the exact ends). OMPL needs
``pip install ompl`` (the ``peers`` extra). ``--arm panda|kuka``: the 7-joint arms instead
(benchmarks/peers_arms.py).
"""

from __future__ import annotations

import argparse
import itertools
import math
import statistics
import time

import numpy as np
import pybullet as pb

from neuroplan.clients.motion import advance, polyline_length
from neuroplan.service import Planner, PlanningError
from neuroplan.service.planning.warm_up import warm_up
from neuroplan.service.view.bullet_world import BulletWorld
from tests.support.oracles import dijkstra_length, random_world

from .common import print_table, write_json
from .peers_arms import ARMS
from .peers_arms import run as run_arm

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


def ompl(bullet: BulletWorld, lower, upper, start, goal, planner: str, limit: float):
    """(path or None, seconds): RRTConnect + simplifier, or BIT* for ``limit`` seconds."""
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
    si = ss.getSpaceInformation()
    si.setStateValidityCheckingResolution(MOTION_STEP / space.getMaximumExtent())
    a, b = space.allocState(), space.allocState()
    for k in range(dof):
        a[k], b[k] = float(start[k]), float(goal[k])
    ss.setStartAndGoalStates(a, b)
    if planner == "rrt_connect":
        ss.setPlanner(og.RRTConnect(si))
    else:
        ss.setOptimizationObjective(ob.PathLengthOptimizationObjective(si))
        ss.setPlanner(og.BITstar(si))
    t0 = time.perf_counter()
    solved = ss.solve(limit)
    if not solved or not ss.haveExactSolutionPath():
        return None, time.perf_counter() - t0
    if planner == "rrt_connect":
        ss.simplifySolution()
    seconds = time.perf_counter() - t0
    path = ss.getSolutionPath()
    states = [path.getState(i) for i in range(path.getStateCount())]
    return np.array([[s[k] for k in range(dof)] for s in states]), seconds


def grid_optimum(p: Planner, start, goal) -> float:
    """Dijkstra between the ends' cells, plus the joins from the exact ends to their centres."""
    s_cell, g_cell = p.start_cell(start), p.goal_cell
    assert g_cell is not None
    inner = dijkstra_length(p.occupied, p.grid.widths, s_cell, g_cell)
    ends = np.linalg.norm(p.grid.centre(s_cell) - start) + np.linalg.norm(
        p.grid.centre(g_cell) - goal
    )
    return float(inner + ends)


def timed_plan(p: Planner, start, change) -> tuple[np.ndarray | None, float, str | None]:
    t0 = time.perf_counter()
    try:
        change()
        r = p.plan(start)
    except PlanningError as exc:
        return None, time.perf_counter() - t0, exc.code
    return (r.waypoints if r.reached else None), time.perf_counter() - t0, None


def neuroplan(p: Planner, start, goal, world: dict) -> dict:
    """Cold to the first valid path, then converged; two warm replans from the converged
    field of the same world."""
    out: dict = {"ok": False}
    first, first_s, refused = timed_plan(p, start, lambda: (p.set_world(world), p.set_goal(goal)))
    if first is None:
        out["refused"] = refused or "not_reached"
        return out
    t0 = time.perf_counter()
    r = p.plan(start, until="converged")
    out.update(
        ok=True, first_s=first_s, first=first, converged=r.waypoints,
        converged_s=first_s + time.perf_counter() - t0, grid_optimum=grid_optimum(p, start, goal),
    )  # fmt: skip
    out["cold_again_s"] = cold_plan(p, start, goal, world)  # the control: cold against cold
    mid = advance(r.waypoints, polyline_length(r.waypoints) / 2)  # halfway along, not an end
    hand = p.chain.link_frames(mid)["flange"][:3, 3]
    dropped = {"shape": "sphere", "center": hand.tolist(), "radius": 0.04}
    p.plan(start, until="converged")
    path, seconds, code = timed_plan(p, start, lambda: p.put_obstacle("dropped", dropped))
    out.update(drop=path, drop_s=seconds, drop_refused=code, drop_world=p.cspace.obstacles.copy())
    if path is not None:
        out["drop_cold_s"] = cold_plan(p, start, goal, {**world, "dropped": dropped})
    # back to the converged field of the original world, then move its nearest obstacle
    p.set_world(world)
    p.plan(start, until="converged")
    nearest = min(world, key=lambda k: _distance(world[k], hand))
    moved = _moved_towards(world[nearest], hand, 0.05)
    path, seconds, code = timed_plan(p, start, lambda: p.put_obstacle(nearest, moved))
    out.update(move=path, move_s=seconds, move_refused=code, move_world=p.cspace.obstacles.copy())
    if path is not None:
        out["move_cold_s"] = cold_plan(p, start, goal, {**world, nearest: moved})
    return out


def cold_plan(p: Planner, start, goal, world: dict) -> float:
    """Seconds to the first valid path from a restarted field: the world and the goal from
    scratch, as the cold figure is measured."""
    p.clear_goal()
    t0 = time.perf_counter()
    p.set_world(world)
    p.set_goal(goal)
    p.plan(start)
    return time.perf_counter() - t0


def _centre(o: dict) -> np.ndarray:
    if o["shape"] == "capsule":
        return (np.array(o["p0"]) + np.array(o["p1"])) / 2
    return np.array(o["center"])


def _distance(o: dict, point: np.ndarray) -> float:
    return float(np.linalg.norm(_centre(o) - point))


def _moved_towards(o: dict, point: np.ndarray, by: float) -> dict:
    step = point - _centre(o)
    step = step / max(np.linalg.norm(step), 1e-9) * by
    out = dict(o)
    if o["shape"] == "capsule":
        out["p0"] = (np.array(o["p0"]) + step).tolist()
        out["p1"] = (np.array(o["p1"]) + step).tolist()
    else:
        out["center"] = (np.array(o["center"]) + step).tolist()
    return out


def mirror(bullet: BulletWorld, obstacles: dict) -> None:
    """PyBullet's obstacles replaced by ``obstacles``."""
    for k in list(bullet.bodies):
        bullet.remove(k)
    for k, o in obstacles.items():
        bullet.put(k, o)


def run_problem(p: Planner, bullet: BulletWorld, world: dict, start, goal) -> dict:
    lower, upper = p.grid.lower, p.grid.upper
    ours = neuroplan(p, start, goal, world)
    rrt, rrt_s = ompl(bullet, lower, upper, start, goal, "rrt_connect", TIME_LIMIT)
    row: dict = {
        "rrt_ok": rrt is not None,
        "rrt_s": rrt_s,
        "rrt_length": polyline_length(rrt) if rrt is not None else None,
        "rrt_contacts": contacts_along(bullet, rrt) if rrt is not None else None,
        "ours_ok": ours["ok"],
        "ours_refused": ours.get("refused"),
    }
    if not ours["ok"]:
        return row
    bit, bit_s = ompl(bullet, lower, upper, start, goal, "bit_star", ours["converged_s"])
    row.update(
        bit_ok=bit is not None,
        bit_s=bit_s,
        bit_length=polyline_length(bit) if bit is not None else None,
        bit_contacts=contacts_along(bullet, bit) if bit is not None else None,
        first_s=ours["first_s"],
        cold_again_s=ours["cold_again_s"],
        converged_s=ours["converged_s"],
        first_length=polyline_length(ours["first"]),
        converged_length=polyline_length(ours["converged"]),
        grid_optimum=ours["grid_optimum"],
        ours_contacts=contacts_along(bullet, ours["first"])
        + contacts_along(bullet, ours["converged"]),
    )
    for change in ("drop", "move"):
        path = ours[change]
        row[f"{change}_ok"] = path is not None
        row[f"{change}_s"] = ours[f"{change}_s"]
        row[f"{change}_refused"] = ours[f"{change}_refused"]
        row[f"{change}_cold_s"] = ours.get(f"{change}_cold_s")
        if path is None:
            continue
        mirror(bullet, {k: o.to_message() for k, o in ours[f"{change}_world"].items()})
        row[f"{change}_contacts"] = contacts_along(bullet, path)
        # the peer from scratch in the changed world: what a user without warm starts pays
        again, again_s = ompl(bullet, lower, upper, start, goal, "rrt_connect", TIME_LIMIT)
        row[f"{change}_rrt_s"] = again_s if again is not None else None
    mirror(bullet, world)
    return row


def summarize(rows: list[dict]) -> dict:
    both = [r for r in rows if r["rrt_ok"] and r["ours_ok"]]
    med = statistics.median

    def ratio(rs, a, b):
        pairs = [r[a] / r[b] for r in rs if r.get(a) and r.get(b)]
        return med(pairs) if pairs else None

    out = {
        "problems": len(rows),
        "rrt_solved": sum(r["rrt_ok"] for r in rows),
        "ours_solved": sum(r["ours_ok"] for r in rows),
        "ours_refused": sum(r["ours_refused"] is not None for r in rows),
        "bit_solved": sum(bool(r.get("bit_ok")) for r in rows),
        "invalid_paths_rrt": sum(bool(r["rrt_contacts"]) for r in rows if r["rrt_ok"]),
        "invalid_paths_bit": sum(bool(r.get("bit_contacts")) for r in rows if r.get("bit_ok")),
        "invalid_paths_ours": sum(
            bool(r.get(f"{k}_contacts")) for r in rows for k in ("ours", "drop", "move")
        ),
        "warm_solved": sum(bool(r.get(f"{c}_ok")) for r in rows for c in ("drop", "move")),
        "warm_tried": sum(r["ours_ok"] for r in rows) * 2,
    }
    if not both:
        return out
    warm = [
        r[f"{c}_s"] / r[f"{c}_rrt_s"] for r in both for c in ("drop", "move") if r.get(f"{c}_rrt_s")
    ]
    warm_cold = [
        r[f"{c}_s"] / r[f"{c}_cold_s"]
        for r in both
        for c in ("drop", "move")
        if r.get(f"{c}_cold_s")
    ]
    control = [r["cold_again_s"] / r["first_s"] for r in both]
    out.update(
        rrt_median_ms=med(r["rrt_s"] for r in both) * 1e3,
        rrt_max_ms=max(r["rrt_s"] for r in both) * 1e3,
        first_median_ms=med(r["first_s"] for r in both) * 1e3,
        first_max_ms=max(r["first_s"] for r in both) * 1e3,
        converged_median_ms=med(r["converged_s"] for r in both) * 1e3,
        warm_median_ms=med(r[f"{c}_s"] for r in both for c in ("drop", "move") if r[f"{c}_ok"])
        * 1e3,
        first_over_rrt=ratio(both, "first_s", "rrt_s"),
        warm_over_rrt_scratch=med(warm) if warm else None,
        converged_over_first=ratio(both, "converged_s", "first_s"),
        warm_over_cold_median=med(warm_cold) if warm_cold else None,
        warm_over_cold_max=max(warm_cold) if warm_cold else None,
        control_cold_over_cold_median=med(control),
        control_cold_over_cold_max=max(control),
        first_length_over_rrt=ratio(both, "first_length", "rrt_length"),
        converged_length_over_rrt=ratio(both, "converged_length", "rrt_length"),
        converged_length_over_bit=ratio(both, "converged_length", "bit_length"),
        converged_length_over_grid_optimum=ratio(both, "converged_length", "grid_optimum"),
        rrt_length_over_grid_optimum=ratio(both, "rrt_length", "grid_optimum"),
        converged_longer_than_first=sum(
            r["converged_length"] > r["first_length"] + 1e-9 for r in both
        ),
    )
    return out


def main() -> None:
    ap = argparse.ArgumentParser()
    ap.add_argument("--worlds", type=int, default=10)
    ap.add_argument("--problems", type=int, default=3)
    ap.add_argument("--cells", type=int, default=64)
    ap.add_argument("--seed", type=int, default=1912)
    ap.add_argument("--arm", choices=sorted(ARMS), help="the 7-joint comparison instead")
    ap.add_argument(
        "--grid-joints", type=int, nargs="+", help="with --arm: the grid's joints, 1-based"
    )
    args = ap.parse_args()
    if args.arm:
        run_arm(args.arm, args.worlds * args.problems, args.cells, args.seed, args.grid_joints)
        return
    from ompl import util as ou

    ou.setLogLevel(ou.LOG_WARN)
    rng = np.random.default_rng(args.seed)
    rows = []
    with Planner("puma560", cells=args.cells) as p, BulletWorld(p.chain) as bullet:
        warm_up(p)
        for w in range(args.worlds):
            world = random_world(rng, 6)
            mirror(bullet, world)
            drawn = 0
            while drawn < args.problems:
                start, goal = (rng.uniform(p.grid.lower, p.grid.upper) for _ in range(2))
                if not (clearance_ok(bullet, start) and clearance_ok(bullet, goal)):
                    continue
                drawn += 1
                row = {"world": w, **run_problem(p, bullet, world, start, goal)}
                rows.append(row)
                print(
                    f"world {w} problem {drawn}: RRTConnect "
                    f"{'ok' if row['rrt_ok'] else 'FAILED'} {row['rrt_s'] * 1e3:.0f} ms; neuroplan "
                    f"{'ok' if row['ours_ok'] else row['ours_refused']}"
                    + (f" {row['first_s'] * 1e3:.0f} ms" if row["ours_ok"] else ""),
                    flush=True,
                )
    summary = summarize(rows)
    print_table(
        "neuroplan against OMPL on the same problems",
        [{"metric": k, "value": v} for k, v in summary.items()],
    )
    write_json("bench_peers", {"args": vars(args), "rows": rows, "summary": summary})


if __name__ == "__main__":
    main()
