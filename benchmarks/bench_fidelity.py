"""How tight the conservative cells are, and that they stay conservative, against PyBullet.

    python -m benchmarks.bench_fidelity [--spheres 40] [--in-cell 100000] [--cells 64]

Two measurements on the PUMA 560 grid, with seeds of their own:

* **False occupancy.** One 4 cm sphere at a time, placed where the arm reaches: how many cells
  it occupies, and which share of them has a collision-free centre in PyBullet (the cells a
  tighter bound could give back).
* **In-cell violations.** Random worlds of six obstacles; configurations drawn uniformly inside
  random free cells must all be collision-free in PyBullet (the guarantee every path rests on).
"""

from __future__ import annotations

import argparse
import statistics
import time

import numpy as np

from neuroplan.service.cspace.grid import Grid
from neuroplan.service.cspace.occupancy import CSpace
from neuroplan.service.robot.chain import build_chain
from neuroplan.service.robot.urdf import load_robot
from neuroplan.service.view.bullet_world import BulletWorld
from tests.support.oracles import random_world

from .common import print_table, write_json

CENTRE_SAMPLES = 200  # occupied cells tested per sphere for a free centre


def reachable_point(rng: np.random.Generator) -> list[float]:
    """A point the PUMA's forearm and wrist sweep through (0.35 to 0.9 m from the shoulder)."""
    r, ang, z = rng.uniform(0.35, 0.9), rng.uniform(-np.pi, np.pi), rng.uniform(0.1, 1.0)
    return [r * np.cos(ang), r * np.sin(ang), z]


def false_occupancy(cs: CSpace, bullet: BulletWorld, rng, spheres: int) -> dict:
    grid = cs.grid
    counts, free_share, seconds = [], [], []
    for _ in range(spheres):
        cs.replace_all({})
        sphere = {"shape": "sphere", "center": reachable_point(rng), "radius": 0.04}
        change = cs.put("probe", sphere)
        seconds.append(change.seconds)
        cells = np.flatnonzero(cs.occupied.reshape(-1))
        counts.append(int(cells.size))
        if cells.size == 0:
            continue
        bullet.put("probe", sphere)
        picked = rng.choice(cells, min(CENTRE_SAMPLES, cells.size), replace=False)
        free = [not bullet.in_collision(grid.centre(grid.unflat(c))) for c in picked]
        free_share.append(float(np.mean(free)))
        bullet.remove("probe")
    cs.replace_all({})
    return {
        "spheres": spheres,
        "cells_median": statistics.median(counts),
        "cells_max": max(counts),
        "occupied_share_median": statistics.median(counts) / grid.size,
        "false_occupied_share": statistics.mean(free_share),
        "rasterize_ms_median": statistics.median(seconds) * 1e3,
    }


def in_cell_violations(cs: CSpace, bullet: BulletWorld, rng, samples: int, worlds: int) -> dict:
    grid = cs.grid
    per_world = -(-samples // worlds)
    drawn = hits = 0
    occupied_share = []
    t0 = time.perf_counter()
    for _ in range(worlds):
        world = random_world(rng, 6)
        cs.replace_all(world)
        for k in list(bullet.bodies):
            bullet.remove(k)
        for k, o in world.items():
            bullet.put(k, o)
        occ = cs.occupied.reshape(-1)
        occupied_share.append(float(occ.mean()))
        free = np.flatnonzero(~occ)
        cells = rng.choice(free, per_world)
        corner = grid.lower + np.array(np.unravel_index(cells, grid.cells)).T * grid.widths
        qs = corner + rng.uniform(0.0, 1.0, (per_world, grid.dof)) * grid.widths
        hits += sum(bullet.in_collision(q) for q in qs)
        drawn += per_world
    cs.replace_all({})
    return {
        "worlds": worlds,
        "samples": drawn,
        "violations": int(hits),
        "occupied_share_median": statistics.median(occupied_share),
        "pybullet_s": time.perf_counter() - t0,
    }


def main() -> None:
    ap = argparse.ArgumentParser()
    ap.add_argument("--cells", type=int, default=64)
    ap.add_argument("--spheres", type=int, default=40)
    ap.add_argument("--in-cell", type=int, default=100_000)
    ap.add_argument("--worlds", type=int, default=20)
    ap.add_argument("--seed", type=int, default=2319)
    args = ap.parse_args()
    rng = np.random.default_rng(args.seed)
    chain = build_chain(load_robot("puma560"))
    cs = CSpace(chain, Grid.for_chain(chain, args.cells))
    with BulletWorld(chain) as bullet:
        cs.put("warm", {"shape": "sphere", "center": [0.5, 0.0, 0.5], "radius": 0.04})  # compile
        occupancy = false_occupancy(cs, bullet, rng, args.spheres)
        guarantee = in_cell_violations(cs, bullet, rng, args.in_cell, args.worlds)
    print_table(f"4 cm spheres, one at a time ({args.cells}^3)", [occupancy])
    print_table("configurations inside free cells, PyBullet", [guarantee])
    write_json("fidelity", {"args": vars(args), "occupancy": occupancy, "in_cell": guarantee})


if __name__ == "__main__":
    main()
