"""Rasterizing the seed preset (64^3 = 262,144 cells) against the seed obstacles, vs PyBullet;
and whole worlds of each ``bench_peers`` family (``replace_all``, the median of three per
world, medians over the family's worlds, with the cells they occupy: equal cells, whatever the
rasterizer's schedule).

python -m benchmarks.bench_cspace [--samples 3000] [--worlds 6]
"""

from __future__ import annotations

import argparse
import statistics
import time

import numpy as np

from neuroplan.clients.scenarios import seed_scenario
from neuroplan.service.cspace.grid import Grid
from neuroplan.service.cspace.occupancy import CSpace
from neuroplan.service.robot.chain import build_chain
from neuroplan.service.robot.urdf import load_robot
from neuroplan.service.view.bullet_world import BulletWorld

from .common import median_time, print_table, write_json
from .peers_worlds import FAMILIES, family_world


def main() -> None:
    ap = argparse.ArgumentParser()
    ap.add_argument("--cells", type=int, default=64)
    ap.add_argument("--samples", type=int, default=3000)
    ap.add_argument("--worlds", type=int, default=6, help="worlds per bench_peers family")
    args = ap.parse_args()
    chain = build_chain(load_robot("puma560"))
    grid = Grid.for_chain(chain, args.cells)
    world = seed_scenario().obstacles
    cs = CSpace(chain, grid)

    cs.replace_all(world)  # compiles the kernels
    full = statistics.median(_from_empty(cs, world) for _ in range(5))
    wall = "open_box_yhi"
    moved = dict(world[wall])
    shifts = iter(np.linspace(-0.05, 0.05, 100))

    def move_once():
        m = dict(moved)
        m["center"] = [moved["center"][0], moved["center"][1] + next(shifts), moved["center"][2]]
        cs.put(wall, m)

    move = median_time(move_once, repeats=9)
    probe = iter(np.linspace(0.3, 0.6, 100))

    def move_small():  # a 5 cm sphere, as a perception blob drifting in front of the arm
        cs.put("blob", {"shape": "sphere", "center": [next(probe), -0.3, 0.8], "radius": 0.05})

    small = median_time(move_small, repeats=9)
    cs.remove("blob")
    cs.replace_all(world)
    occ = cs.occupied.reshape(-1)

    rng = np.random.default_rng(0)
    with BulletWorld(chain) as bullet:
        for k, v in world.items():
            bullet.put(k, v)
        sample = rng.choice(grid.size, args.samples, replace=False)
        t0 = time.perf_counter()
        verdict = np.array([bullet.in_collision(grid.centre(grid.unflat(c))) for c in sample])
        bullet_s = time.perf_counter() - t0
        occ_cells = rng.choice(
            np.flatnonzero(occ), min(args.samples, int(occ.sum())), replace=False
        )
        centre_free = np.array(
            [not bullet.in_collision(grid.centre(grid.unflat(c))) for c in occ_cells]
        )
    bullet_rate = args.samples / bullet_s
    bullet_full = grid.size / bullet_rate
    missed = int(np.sum(verdict & ~occ[sample]))  # PyBullet collides at a centre we call free
    timed = {
        "taichi rasterize (all 5 obstacles)": full,
        "pybullet cell centres (extrapolated)": bullet_full,
        "taichi re-rasterize one moved wall": move,
        "taichi re-rasterize a moved 5 cm sphere": small,
    }
    rows = [
        {"what": what, "cells": grid.size, "seconds": t, "configs_per_s": grid.size / t}
        for what, t in timed.items()
    ]
    print_table(f"C-space of the seed preset ({args.cells}^3) against the seed obstacles", rows)
    summary = {
        "speedup_per_config_vs_pybullet": bullet_full / full,
        "moved_wall_vs_full": move / full,
        "moved_small_sphere_vs_full": small / full,
        "occupied_fraction": float(occ.mean()),
        "occupied_but_centre_free_fraction": float(centre_free.mean()),
        "pybullet_collisions_at_centres_marked_free": missed,
    }
    for k, v in summary.items():
        print(f"{k}: {v:.4g}" if isinstance(v, float) else f"{k}: {v}")
    families = family_worlds(cs, chain, args.worlds)
    print_table("whole worlds per family (replace_all)", families)
    write_json("cspace", {"rows": rows, **summary, "samples": args.samples, "families": families})


def family_worlds(cs: CSpace, chain, n: int) -> list[dict]:
    forearm = 2 * float(chain.sphere_radius[chain.sphere_segment == chain.dof].max())
    rng = np.random.default_rng(11)
    rows = []
    for family in FAMILIES:
        times, cells = [], 0
        for _ in range(n):
            world = family_world(family, rng, forearm)
            times.append(statistics.median(_from_empty(cs, world) for _ in range(3)))
            cells += int(cs.occupied.sum())
        rows.append(
            {"family": family, "worlds": n, "ms": 1e3 * statistics.median(times), "cells": cells}
        )
    return rows


def _from_empty(cs: CSpace, world: dict) -> float:
    """Seconds to replace an empty world by ``world`` (a held obstacle would keep its cells)."""
    cs.replace_all({})
    t0 = time.perf_counter()
    cs.replace_all(world)
    return time.perf_counter() - t0


if __name__ == "__main__":
    main()
