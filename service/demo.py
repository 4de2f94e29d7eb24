"""``neuroplan demo``: the seed scenario without and with obstacles, end to end in one process."""

from __future__ import annotations

import json
import logging
import time
from pathlib import Path

import numpy as np
from neuroplan.clients.scenarios import seed_scenario

log = logging.getLogger(__name__)


def _progress(msg: str) -> None:
    print(f"[demo] {msg}", flush=True)


def run_demo(out_dir: str | Path = "neuroplan-demo", cells: int = 64, arch: str = "cpu") -> int:
    from .bullet import BulletWorld
    from .figures import joint_trajectories
    from .planner import Planner

    out = Path(out_dir)
    out.mkdir(parents=True, exist_ok=True)
    t_start = time.perf_counter()
    _progress(f"starting Taichi ({arch}) and the PUMA 560 planner on a {cells}^3 grid "
              "(first run compiles kernels, later runs use the offline cache)")
    planner = Planner("puma560", cells=cells, arch=arch)
    runs = []
    with BulletWorld(planner.chain) as bullet:
        for with_obstacles in (False, True):
            sc = seed_scenario(with_obstacles)
            t0 = time.perf_counter()
            change = planner.set_world(sc.obstacles)
            raster_s = time.perf_counter() - t0
            planner.set_goal(sc.goal)
            result = planner.plan(sc.start, until="converged")
            for k in list(bullet.bodies):
                bullet.remove(k)
            for k, v in sc.obstacles.items():
                bullet.put(k, v)
            contacts = bullet.path_contacts(result.waypoints)
            run = {
                "scenario": sc.name,
                "obstacles": len(sc.obstacles),
                "occupied_fraction": float(planner.occupied.mean()),
                "rasterize_ms": raster_s * 1e3,
                "changed_cells": int(change.occupied.size + change.freed.size),
                "reached": result.reached,
                "path_cells": len(result.cells),
                "path_length_rad": result.length,
                "iterations_to_valid": result.iterations_to_valid,
                "iterations_to_converge": result.iterations,
                "converged": result.converged,
                "evolve_ms": result.timings["evolve"] * 1e3,
                "pybullet_contacts": contacts,
                "waypoints_deg": np.degrees(result.waypoints).round(3).tolist(),
            }
            runs.append((sc, result, run))
            _progress(f"{sc.name}: {'path found' if result.reached else 'NO PATH'} with "
                      f"{run['path_cells']} cells, length {result.length:.3f} rad, valid after "
                      f"{result.iterations_to_valid} iterations, converged after "
                      f"{result.iterations} ({run['evolve_ms']:.0f} ms), PyBullet contacts "
                      f"{contacts}")
    fig2 = joint_trajectories([("(a) without obstacles", runs[0][1].waypoints),
                               ("(b) with the open box and the plane", runs[1][1].waypoints)],
                              out / "fig2_joint_trajectories.png")
    summary = {"robot": "puma560", "grid": list(planner.grid.cells),
               "seconds": time.perf_counter() - t_start,
               "runs": [r for _, _, r in runs], "files": {"fig2": fig2.name}}
    (out / "summary.json").write_text(json.dumps(summary, indent=2))
    planner.close()
    _print_table([r for _, _, r in runs])
    _progress(f"wrote {fig2} and {out / 'summary.json'} in {summary['seconds']:.1f} s")
    ok = all(r["reached"] and r["pybullet_contacts"] == 0 for _, _, r in runs)
    return 0 if ok else 1


def _print_table(rows: list[dict]) -> None:
    cols = [("scenario", "scenario", "{}"), ("obstacles", "obst", "{}"),
            ("path_cells", "cells", "{}"), ("path_length_rad", "length", "{:.3f}"),
            ("iterations_to_valid", "it.valid", "{}"), ("iterations_to_converge", "it.conv", "{}"),
            ("evolve_ms", "ms", "{:.0f}"), ("pybullet_contacts", "contacts", "{}")]
    print("  ".join(f"{h:>10}" for _, h, _ in cols))
    for r in rows:
        print("  ".join(f"{fmt.format(r[k]):>10}" for k, _, fmt in cols))
