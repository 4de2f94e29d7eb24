"""What the warm start's invalidation costs, by method and by how much a change stales.

    python -m benchmarks.bench_invalidation [--cells 64] [--repeats 7]

Changes to the converged seed field, from under 1% of the grid stale to all of it: a sphere
off the path, spheres on the flange's way, and the wall across the path. Each is timed for every
method from the same converged field, alternating so that drift hits all alike: "search", the
CPU default for a field still moving, a one-thread walk down the ascent forest that computes
the ascent step of the cells it meets; "jump", the GPU default, every cell's step in one
parallel pass, then pointer jumping; "forest", the default for a converged field, the roots'
subtrees read off the forest numbered when it converged (``numbering_ms``: that numbering,
paid once per convergence, not per change). The same field is restored before every call, so
every call resets the same cells.
"""

from __future__ import annotations

import argparse
import statistics
import time

import numpy as np

from neuroplan.clients.scenarios import seed_scenario
from neuroplan.service import FieldParams, Planner
from neuroplan.service.cspace.obstacles import parse_obstacle
from neuroplan.service.planning.warm_up import warm_up

from .bench_warm import OFF_PATH, WALL
from .common import print_table, write_json

METHODS = ("search", "jump", "forest")


def changes(planner: Planner, path: np.ndarray) -> dict[str, dict]:
    def on_path(fraction: float, radius: float) -> dict:
        q = path[int(fraction * (len(path) - 1))]
        return {
            "shape": "sphere",
            "radius": radius,
            "center": planner.chain.link_frames(q)["flange"][:3, 3].tolist(),
        }

    return {
        "sphere off the path": OFF_PATH,
        "wall across the path": WALL,
        "sphere r 0.02 at 1/10 of the path": on_path(0.1, 0.02),
        "sphere r 0.05 at 1/3 of the path": on_path(1 / 3, 0.05),
        "sphere r 0.12 at 1/2 of the path": on_path(1 / 2, 0.12),
    }


def main() -> None:
    ap = argparse.ArgumentParser()
    ap.add_argument("--cells", type=int, default=64)
    ap.add_argument("--repeats", type=int, default=7)
    args = ap.parse_args()
    sc = seed_scenario(False)
    start = np.asarray(sc.start)
    planner = Planner("puma560", cells=args.cells, params=FieldParams(warm_start=True))
    warm_up(planner)
    planner.set_goal(np.asarray(sc.goal))
    path = planner.plan(start, until="converged").waypoints
    field = planner.field
    rows = []
    for name, obstacle in changes(planner, path).items():
        roots = planner.cspace.raster.rasterize(parse_obstacle(obstacle).primitives)
        times: dict[str, list[float]] = {m: [] for m in (*METHODS, "numbering")}
        reset = {}
        for rep in range(args.repeats + 1):  # the first round loads the kernels
            for method in METHODS:
                planner.restart()
                planner.plan(start, until="converged")  # deterministic: the same field
                if method == "forest":  # the same activity numbered again, timed
                    field.state.version += 1
                    t0 = time.perf_counter()
                    field.index_forest()
                    if rep:
                        times["numbering"].append((time.perf_counter() - t0) * 1e3)
                t0 = time.perf_counter()
                reset[method] = field.invalidate(roots, method=method)
                if rep:
                    times[method].append((time.perf_counter() - t0) * 1e3)
        if len(set(reset.values())) != 1:
            raise RuntimeError(f"{name}: the methods reset {reset} cells")
        row = {
            "change": name,
            "roots": int(roots.size),
            "stale_cells": reset["search"],
            "stale_share": reset["search"] / planner.grid.size,
        }
        for method in (*METHODS, "numbering"):
            row[f"{method}_ms"] = statistics.median(times[method])
        row["jump/search"] = row["jump_ms"] / row["search_ms"]
        row["forest/search"] = row["forest_ms"] / row["search_ms"]
        rows.append(row)
    planner.close()
    print_table(f"invalidation, seed field {args.cells}^3 (medians of {args.repeats})", rows)
    write_json("invalidation", {"cells": args.cells, "repeats": args.repeats, "rows": rows})


if __name__ == "__main__":
    main()
