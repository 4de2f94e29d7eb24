"""The 7-joint arms against OMPL and VAMP: ``python -m benchmarks.bench_peers --arm panda``.

Per problem: a floor and four boxes or spheres within the arm's reach; start and goal drawn
uniformly within the URDF's limits with 2 cm clearance from the obstacles and the arm clear of
itself (PyBullet). OMPL RRTConnect + simplifier plans all seven joints with the fastest PyBullet
check its users would write (one collision pass a state, ``getContactPoints`` per obstacle with an
early exit, then the arm's own link pairs); VAMP (where installed, Panda only) with its own SIMD
sphere checks; neuroplan with three joints on the grid and four carried. Every path is checked
the same way: PyBullet every 0.25 degrees per joint, obstacles and self.
"""

from __future__ import annotations

import itertools
import math
import statistics
import time
from pathlib import Path

import numpy as np
import pybullet as pb
import pybullet_data

from neuroplan.clients.motion import polyline_length
from neuroplan.service import Planner, PlanningError
from neuroplan.service.planning.warm_up import warm_up
from neuroplan.service.robot.chain import build_chain
from neuroplan.service.robot.urdf import load_robot
from neuroplan.service.view.bullet_world import BulletWorld

from .common import print_table, write_json

DATA = Path(pybullet_data.getDataPath())
ARMS = {
    "panda": (DATA / "franka_panda/panda.urdf", [f"panda_joint{i}" for i in range(1, 8)]),
    "kuka": (DATA / "kuka_iiwa/model.urdf", [f"lbr_iiwa_joint_{i}" for i in range(1, 8)]),
}
CHECK_STEP = math.radians(0.25)
MOTION_STEP = math.radians(0.5)
CLEARANCE = 0.02
TIME_LIMIT = 5.0
FLOOR = {"shape": "plane", "point": [0.0, 0.0, -0.01], "normal": [0.0, 0.0, 1.0]}
# VAMP checks its base link against obstacles too: its Panda's base spheres reach 3-5 cm below
# the base, so its floor lies 4 cm lower than the others' (a little more room for VAMP)
VAMP_FLOOR_TOP = -0.05


def reach_world(rng: np.random.Generator, n: int = 4) -> dict:
    """A floor and ``n`` boxes or spheres 0.3-0.8 m from the base, 0.1-1.0 m up."""
    world: dict = {"floor": FLOOR}
    for i in range(n):
        r, a, z = rng.uniform(0.3, 0.8), rng.uniform(-np.pi, np.pi), rng.uniform(0.1, 1.0)
        c = [r * np.cos(a), r * np.sin(a), z]
        if rng.random() < 0.5:
            world[f"o{i}"] = {"shape": "sphere", "center": c, "radius": rng.uniform(0.04, 0.1)}
        else:
            h = rng.uniform(0.03, 0.09, 3).tolist()
            world[f"o{i}"] = {"shape": "box", "center": c, "half_extents": h}
    return world


def fast_valid(bullet: BulletWorld, q: np.ndarray) -> bool:
    """OMPL's validity as its users would write it: one collision pass, contacts per obstacle
    with an early exit, then the arm's own checked pairs."""
    bullet.set_configuration(q)
    pb.performCollisionDetection(physicsClientId=bullet.client)
    for bodies in bullet.bodies.values():
        for b in bodies:
            for pt in pb.getContactPoints(bullet.robot, b, physicsClientId=bullet.client):
                if pt[8] < 0 and pt[3] not in bullet.fixed_links:
                    return False
    return not bullet.in_self_contact()


def clear(bullet: BulletWorld, q: np.ndarray, clearance: float = CLEARANCE) -> bool:
    """Whether q keeps ``clearance`` from every obstacle (the base aside) and its own links
    do not touch."""
    bullet.set_configuration(q)
    if bullet.in_self_contact():
        return False
    return not any(
        pt[3] not in bullet.fixed_links
        for bodies in bullet.bodies.values()
        for b in bodies
        for pt in pb.getClosestPoints(bullet.robot, b, clearance, physicsClientId=bullet.client)
    )


def contacts_along(bullet: BulletWorld, w: np.ndarray) -> int:
    hits = 0
    for a, b in itertools.pairwise(w):
        n = max(2, int(np.ceil(np.abs(b - a).max() / CHECK_STEP)) + 1)
        hits += sum(bullet.in_collision(a + (b - a) * t) for t in np.linspace(0, 1, n))
    return hits


def ompl_rrt(bullet: BulletWorld, lower, upper, start, goal):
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
    ss.setStateValidityChecker(lambda s: fast_valid(bullet, np.array([s[k] for k in range(dof)])))
    si = ss.getSpaceInformation()
    si.setStateValidityCheckingResolution(MOTION_STEP / space.getMaximumExtent())
    a, b = space.allocState(), space.allocState()
    for k in range(dof):
        a[k], b[k] = float(start[k]), float(goal[k])
    ss.setStartAndGoalStates(a, b)
    ss.setPlanner(og.RRTConnect(si))
    t0 = time.perf_counter()
    if not ss.solve(TIME_LIMIT) or not ss.haveExactSolutionPath():
        return None, time.perf_counter() - t0
    ss.simplifySolution()
    seconds = time.perf_counter() - t0
    path = ss.getSolutionPath()
    states = [path.getState(i) for i in range(path.getStateCount())]
    return np.array([[s[k] for k in range(dof)] for s in states]), seconds


def vamp_plan(world: dict, start, goal):
    """VAMP's RRTConnect + simplifier for the Panda (None where VAMP is not installed)."""
    try:
        import vamp
    except ImportError:
        return None
    robot, plan, settings, simplify = vamp.configure_robot_and_planner_with_kwargs("panda", "rrtc")
    env = vamp.Environment()
    for o in world.values():
        if o["shape"] == "sphere":
            env.add_sphere(vamp.Sphere(o["center"], o["radius"]))
        elif o["shape"] == "box":
            env.add_cuboid(vamp.Cuboid(o["center"], [0.0, 0.0, 0.0], o["half_extents"]))
        elif o["shape"] == "plane":  # the floor as a slab, its top where VAMP's base clears
            top = VAMP_FLOOR_TOP
            env.add_cuboid(vamp.Cuboid([0.0, 0.0, top - 0.5], [0.0, 0.0, 0.0], [5.0, 5.0, 0.5]))
    sampler = robot.halton()
    t0 = time.perf_counter()
    result = plan(list(start), list(goal), env, settings, sampler)
    if not result.solved:
        return {"ok": False, "s": time.perf_counter() - t0}
    simple = robot.simplify(result.path, env, simplify, sampler)
    seconds = time.perf_counter() - t0
    return {"ok": True, "s": seconds, "path": np.array(simple.path.numpy(), dtype=float)}


def run(
    arm: str, problems: int, cells: int, seed: int, grid_joints: list[int] | None = None
) -> None:
    """``grid_joints``: which joints (1-based) lie on the grid (None: the service's choice)."""
    from ompl import util as ou

    ou.setLogLevel(ou.LOG_WARN)
    urdf, joints = ARMS[arm]
    chain = build_chain(load_robot(urdf), planned=joints)
    rng = np.random.default_rng(seed)
    rows = []
    grid = None if grid_joints is None else tuple(joints[j - 1] for j in grid_joints)
    planner = Planner(chain=chain, cells=cells, grid_joints=grid)
    with planner as p, BulletWorld(chain, own=p.own) as bullet:
        warm_up(p)
        while len(rows) < problems:
            world = reach_world(rng)
            for k in list(bullet.bodies):
                bullet.remove(k)
            for k, o in world.items():
                bullet.put(k, o)
            drawn = [q for q in rng.uniform(chain.lower, chain.upper, (400, 7)) if clear(bullet, q)]
            if len(drawn) < 2:
                continue
            start, goal = drawn[:2]
            row: dict = {"problem": len(rows)}
            path, row["rrt_s"] = ompl_rrt(bullet, chain.lower, chain.upper, start, goal)
            row["rrt_ok"] = path is not None
            if path is not None:
                row["rrt_contacts"] = contacts_along(bullet, path)
                row["rrt_length"] = polyline_length(path)
            p.set_world({})  # every obstacle rasterized within the time
            t0 = time.perf_counter()
            try:
                p.set_world(world)
                p.set_goal(goal)
                r = p.plan(start)
                row["ours_ok"] = r.reached
                w = r.waypoints
                row["ours_exact"] = bool(
                    np.array_equal(w[0], start) and np.array_equal(w[-1], goal)
                )
                row["ours_contacts"] = contacts_along(bullet, w)
                row["ours_within_limits"] = bool(
                    np.all(w >= chain.lower) and np.all(w <= chain.upper)
                )
                row["ours_length"] = polyline_length(w)
            except PlanningError as exc:
                row["ours_ok"], row["ours_refused"] = False, type(exc).__name__
                row["ours_detail"] = str(exc)
            row["ours_s"] = time.perf_counter() - t0
            if arm == "panda" and (v := vamp_plan(world, start, goal)) is not None:
                row["vamp_ok"], row["vamp_s"] = v["ok"], v["s"]
                if v["ok"]:
                    row["vamp_contacts"] = contacts_along(bullet, v["path"])
                    row["vamp_length"] = polyline_length(np.asarray(v["path"]))
            rows.append(row)
            print(
                f"{arm} problem {row['problem']}: RRTConnect "
                f"{'ok' if row['rrt_ok'] else 'FAILED'} {row['rrt_s'] * 1e3:.0f} ms; neuroplan "
                f"{'ok' if row['ours_ok'] else row.get('ours_refused', 'not reached')} "
                f"{row['ours_s'] * 1e3:.0f} ms"
                + (f"; VAMP {row['vamp_s'] * 1e3:.1f} ms" if "vamp_s" in row else ""),
                flush=True,
            )
    summary = summarize(rows)
    print_table(
        f"{arm}, all seven joints: neuroplan against OMPL and VAMP on the same problems",
        [{"metric": k, "value": v} for k, v in summary.items()],
    )
    summary["grid_joints"] = list(p.carried.grid_joints)
    summary["cells"] = list(p.grid.cells)
    grid_name = "" if grid_joints is None else "_grid" + "".join(map(str, grid_joints))
    write_json(f"bench_peers_{arm}{grid_name}", {"rows": rows, "summary": summary})


def summarize(rows: list[dict]) -> dict:
    def median_ms(key: str, ok: str) -> float | None:
        xs = [r[key] * 1e3 for r in rows if r.get(ok)]
        return round(statistics.median(xs), 1) if xs else None

    both = [r for r in rows if r["rrt_ok"]]
    out = {
        "problems": len(rows),
        "ompl_solved": sum(r["rrt_ok"] for r in rows),
        "ours_solved": sum(bool(r.get("ours_ok")) for r in rows),
        "ours_solved_of_ompls": sum(bool(r.get("ours_ok")) for r in both),
        "ours_exact_ends": sum(bool(r.get("ours_exact")) for r in rows),
        "ours_within_limits": sum(bool(r.get("ours_within_limits")) for r in rows),
        "ours_paths_with_contacts": sum(r.get("ours_contacts", 0) > 0 for r in rows),
        "ompl_paths_with_contacts": sum(r.get("rrt_contacts", 0) > 0 for r in rows),
        "ompl_rrtconnect_ms_median": median_ms("rrt_s", "rrt_ok"),
        "ours_ms_median": median_ms("ours_s", "ours_ok"),
        # joint-space length (radians) over OMPL's on the problems both solved
        "ours_length_over_ompl_median": _length_ratio(rows, "ours_length"),
    }
    if any("vamp_s" in r for r in rows):
        out["vamp_solved"] = sum(bool(r.get("vamp_ok")) for r in rows)
        out["vamp_paths_with_contacts"] = sum(r.get("vamp_contacts", 0) > 0 for r in rows)
        out["vamp_ms_median"] = median_ms("vamp_s", "vamp_ok")
        out["vamp_length_over_ompl_median"] = _length_ratio(rows, "vamp_length")
    return out


def _length_ratio(rows: list[dict], key: str) -> float | None:
    ratios = [r[key] / r["rrt_length"] for r in rows if key in r and "rrt_length" in r]
    return round(statistics.median(ratios), 3) if ratios else None
