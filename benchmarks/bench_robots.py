"""Real robot cells: the KUKA iiwa and the Franka Panda from their mesh URDFs, and the PUMA 560
on a floor and a table.

    python -m benchmarks.bench_robots [--cells 32] [--in-cell 10000] [--problems 10]

Per arm (three planned joints, the others held): the sphere covering of its meshes (spheres,
covered volume / convex hull volume, seconds to build with an empty cache and from the cache),
the occupied share of a cell with a floor, a ball and a post, configurations sampled inside free
cells against PyBullet, and plan times between random collision-free configurations, every
path checked in PyBullet. Writes ``docs/images/robot_cell_poses.png``: the PUMA's poses along
the seed path, standing on a table (its top where the base stands) on the floor.
"""

from __future__ import annotations

import argparse
import os
import statistics
import tempfile
import time
from pathlib import Path

import numpy as np

from neuroplan.clients.scenarios import seed_scenario
from neuroplan.service import Planner, PlanningError
from neuroplan.service.planning.warm_up import warm_up
from neuroplan.service.robot.chain import build_chain
from neuroplan.service.robot.geometry import Mesh
from neuroplan.service.robot.spheres import mesh_covering
from neuroplan.service.robot.urdf import load_robot
from neuroplan.service.view.bullet_world import BulletWorld
from neuroplan.service.view.figures import pose_sequence
from tests.test_ends import dense
from tests.test_robot_cells import ARMS, FLOOR, TABLE, in_cell_violations

from .common import print_table, write_json

FIGURE = Path(__file__).resolve().parents[1] / "docs" / "images" / "robot_cell_poses.png"
CELL = {
    "floor": FLOOR,
    "ball": {"shape": "sphere", "center": [0.45, 0.1, 0.5], "radius": 0.1},
    "post": {"shape": "capsule", "p0": [-0.4, 0.3, 0.0], "p1": [-0.4, 0.3, 0.9], "radius": 0.05},
}


def covering(path: str, joints, hold) -> dict:
    with tempfile.TemporaryDirectory() as empty:
        os.environ["NEUROPLAN_CACHE_DIR"] = empty
        t0 = time.perf_counter()
        chain = build_chain(load_robot(path), planned=joints, held=hold)
        cold = time.perf_counter() - t0
        t0 = time.perf_counter()
        build_chain(load_robot(path), planned=joints, held=hold)
        cached = time.perf_counter() - t0
        robot = chain.robot
        tight = [
            mesh_covering(c.shape).tightness for c in robot.collisions if isinstance(c.shape, Mesh)
        ]
    os.environ.pop("NEUROPLAN_CACHE_DIR")
    return {
        "robot": robot.name,
        "spheres": len(chain.sphere_radius) + len(chain.fixed_radius),
        "tightness_median": statistics.median(tight),
        "tightness_max": max(tight),
        "chain_s_empty_cache": cold,
        "chain_s_cached": cached,
        "chain": chain,
    }


def arm_cell(chain, cells: int, in_cell: int, problems: int, rng) -> dict:
    with Planner(chain=chain, cells=cells) as p, BulletWorld(chain) as bullet:
        warm_up(p)
        p.set_world(CELL)
        for k, o in CELL.items():
            bullet.put(k, o)
        violations = in_cell_violations(p, bullet, in_cell, int(rng.integers(1 << 30)))
        times, contacts, solved, refused = [], 0, 0, []
        for _ in range(problems):
            while True:
                start, goal = rng.uniform(p.grid.lower, p.grid.upper, (2, 3))
                if not (bullet.in_collision(start) or bullet.in_collision(goal)):
                    break
            t0 = time.perf_counter()
            try:
                p.set_goal(goal)
                r = p.plan(start)
            except PlanningError as exc:  # free in PyBullet, not in the covering spheres
                refused.append(exc.code)
                continue
            times.append(time.perf_counter() - t0)
            solved += r.reached
            contacts += sum(bullet.in_collision(x) for x in dense(r.waypoints))
        return {
            "occupied_share": float(p.occupied.mean()),
            "fixed_contacts": p.fixed_contacts(),
            "in_cell_samples": in_cell,
            "in_cell_violations": int(violations),
            "plans": problems,
            "solved": solved,
            "refused": len(refused),
            "path_contacts": int(contacts),
            "plan_ms_median": statistics.median(times) * 1e3 if times else None,
            "plan_ms_max": max(times) * 1e3 if times else None,
        }


def floor_and_table_figure(cells: int) -> dict:
    sc = seed_scenario(False)
    # the arm on a table (its top at z = 0, where the base stands), the table on the floor
    world = {"floor": {**FLOOR, "point": [0.0, 0.0, -0.4]}, "table": TABLE}
    with Planner("puma560", cells=cells) as p, BulletWorld(p.chain) as bullet:
        p.set_world(world)
        for k, o in world.items():
            bullet.put(k, o)
        p.set_goal(sc.goal)
        r = p.plan(sc.start, until="converged")
        picks = np.linspace(0, len(r.waypoints) - 1, 6).round().astype(int)
        frames = [
            (
                f"{np.degrees(r.waypoints[i]).round(0).astype(int).tolist()} deg",
                bullet.render(r.waypoints[i]),
            )
            for i in picks
        ]
        pose_sequence(frames, FIGURE)
        return {
            "reached": r.reached,
            "fixed_contacts": p.fixed_contacts(),
            "contacts": int(sum(bullet.in_collision(x) for x in dense(r.waypoints))),
            "figure": str(FIGURE),
        }


def main() -> None:
    ap = argparse.ArgumentParser()
    ap.add_argument("--cells", type=int, default=32)
    ap.add_argument("--in-cell", type=int, default=10_000)
    ap.add_argument("--problems", type=int, default=10)
    ap.add_argument("--seed", type=int, default=2020)
    args = ap.parse_args()
    rng = np.random.default_rng(args.seed)
    rows = []
    for name, (path, joints, hold) in ARMS.items():
        cover = covering(path, joints, hold)
        chain = cover.pop("chain")
        cell = arm_cell(chain, args.cells, args.in_cell, args.problems, rng)
        rows.append({"arm": name, **cover, **cell})
    seed = floor_and_table_figure(args.cells)
    print_table(f"real arms, three joints planned ({args.cells}^3)", rows)
    print(f"PUMA seed path on a table on the floor: {seed}")
    write_json("robots", {"args": vars(args), "rows": rows, "seed_floor_table": seed})


if __name__ == "__main__":
    main()
