"""Point clouds in the planner: what a depth camera's frame costs, through its distance field
against one sphere a point, in the same run.

    python -m benchmarks.bench_perception [--cells 64] [--sizes 1000 5000 20000]

Per size, a wall 0.8 m in front of the PUMA (0.8 x 0.8 m, as a camera sees it) with 1 cm
points: parsing; rasterizing through the cloud's distance field (what the service does) and,
as the baseline, one sphere per point; the cells the field adds (false occupancy against the
points' own spheres); one distance query of the arm's spheres through the k-d tree against
the NumPy loop over the points (what the exact ends' and joins' checks call). Medians of
``--repeat`` runs. Not yet measured here: the service's PUT-to-answer time and a 10 Hz stream.
"""

from __future__ import annotations

import argparse
import statistics
import time

import numpy as np

from neuroplan.service.cspace.grid import Grid
from neuroplan.service.cspace.obstacles import distance_function, parse_obstacle, primitive_sdf
from neuroplan.service.cspace.occupancy import CSpace
from neuroplan.service.robot.chain import build_chain
from neuroplan.service.robot.urdf import load_robot

from .common import print_table, write_json


def wall(n: int, rng: np.random.Generator) -> dict:
    pts = np.column_stack([np.full(n, 0.8), rng.uniform(-0.4, 0.4, n), rng.uniform(0.2, 1.0, n)])
    return {"shape": "points", "points": pts.round(4).tolist(), "radius": 0.01}


def seconds(fn, repeat: int) -> float:
    out = []
    for _ in range(repeat):
        t0 = time.perf_counter()
        fn()
        out.append(time.perf_counter() - t0)
    return statistics.median(out)


def main() -> None:
    ap = argparse.ArgumentParser()
    ap.add_argument("--cells", type=int, default=64)
    ap.add_argument("--sizes", type=int, nargs="+", default=[1000, 5000, 20000])
    ap.add_argument("--repeat", type=int, default=3)
    args = ap.parse_args()
    chain = build_chain(load_robot("puma560"))
    cspace = CSpace(chain, Grid.for_chain(chain, args.cells))
    rng = np.random.default_rng(3)
    warm = parse_obstacle(wall(300, rng))  # compile first
    cspace.raster.rasterize(warm.primitives)
    cspace.raster.rasterize(warm.raster_primitives, field=warm.field)
    centres = chain.sphere_centers(np.zeros(chain.dof))
    rows = []
    for n in args.sizes:
        msg = wall(n, rng)
        cloud = parse_obstacle(msg)
        binned = cspace.raster.rasterize(cloud.raster_primitives, field=cloud.field)
        exact = cspace.raster.rasterize(cloud.primitives)
        tree = distance_function(cloud.primitives)
        row = {
            "points": n,
            "field_voxels": 0 if cloud.field is None else len(cloud.field),
            "parse_ms": seconds(lambda m=msg: parse_obstacle(m), args.repeat) * 1e3,
            "raster_field_ms": seconds(
                lambda c=cloud: cspace.raster.rasterize(c.raster_primitives, field=c.field),
                args.repeat,
            )
            * 1e3,
            "raster_per_point_ms": seconds(lambda c=cloud: cspace.raster.rasterize(c.primitives), 1)
            * 1e3,
            "cells_exact": int(exact.size),
            "cells_field": int(binned.size),
            "exact_inside_field": bool(np.all(np.isin(exact, binned))),
            "distance_tree_ms": seconds(lambda t=tree: t(centres), args.repeat) * 1e3,
            "distance_numpy_ms": seconds(
                lambda c=cloud: primitive_sdf(c.primitives, centres), args.repeat
            )
            * 1e3,
        }
        row["raster_ratio"] = row["raster_field_ms"] / row["raster_per_point_ms"]
        rows.append(row)
        print(row, flush=True)
    print_table("point clouds: a distance field against one sphere a point (ms, medians)", rows)
    write_json("bench_perception", {"args": vars(args), "rows": rows})


if __name__ == "__main__":
    main()
