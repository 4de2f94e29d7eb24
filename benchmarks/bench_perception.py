"""Point clouds in the planner: what a depth camera's frame costs, through its distance field
against one sphere a point, in the same run.

    python -m benchmarks.bench_perception [--cells 64] [--sizes 1000 5000 20000] [--service]

Per shape (a wall, a person) and size, 1 cm points in front of the PUMA: parsing; rasterizing
as the service does (the cloud's distance field, its band of cells then decided on the points),
through the field alone, and, as the baseline, one sphere per point; the cells each adds (false
occupancy against the points' own spheres, which the service's cells must equal); one
distance query of the arm's spheres through the k-d tree against the NumPy loop over the
points (what the exact ends' and joins' checks call); configurations inside free cells
touching a point in PyBullet. Medians of ``--repeat`` runs.

With ``--service``, the same sizes as binary clouds through the real service process: the time
from a frame's PUT to its answer, and a stream of ``--stream-points`` frames at ``--hz`` for
``--seconds`` (``perception_service``).
"""

from __future__ import annotations

import argparse

import numpy as np

from neuroplan.service.cspace.cloud_cells import exact_cells
from neuroplan.service.cspace.grid import Grid
from neuroplan.service.cspace.obstacles import distance_function, parse_obstacle, primitive_sdf
from neuroplan.service.cspace.occupancy import CSpace
from neuroplan.service.robot.chain import build_chain
from neuroplan.service.robot.urdf import load_robot
from neuroplan.service.view.bullet_world import BulletWorld

from . import perception_service
from .common import median_time, print_table, write_json


def cloud(shape: str, n: int, rng: np.random.Generator) -> dict:
    """A wall 0.8 x 0.8 m at 0.8 m in front of the PUMA, or the surface of a person (a
    cylinder 0.4 m wide and 1.2 m tall, 0.7 m away), as a camera samples them."""
    if shape == "wall":
        pts = np.column_stack(
            [np.full(n, 0.8), rng.uniform(-0.4, 0.4, n), rng.uniform(0.2, 1.0, n)]
        )
    else:
        a = rng.uniform(0, 2 * np.pi, n)
        pts = np.column_stack([0.7 + 0.2 * np.cos(a), 0.2 * np.sin(a), rng.uniform(0, 1.2, n)])
    return {"shape": "points", "points": pts.round(4).tolist(), "radius": 0.01}


def free_cell_contacts(
    chain, grid: Grid, occupied: np.ndarray, obstacle: dict, samples: int, rng
) -> tuple[int, int]:
    """Configurations drawn inside free cells next to occupied ones (where a loose bound would
    show first), checked in PyBullet against a sphere for every point: (checked, touching)."""
    from scipy import ndimage

    cells = occupied.reshape(grid.cells)
    border = np.flatnonzero(ndimage.binary_dilation(cells) & ~cells)
    picks = rng.choice(border, size=min(samples, border.size), replace=False)
    index = np.array(np.unravel_index(picks, grid.cells)).T
    qs = grid.lower + (index + rng.uniform(size=index.shape)) * grid.widths
    with BulletWorld(chain) as bullet:
        bullet.put("cloud", obstacle)
        return len(qs), sum(bullet.in_collision(q) for q in qs)


def measure(cspace: CSpace, shape: str, n: int, repeat: int, samples: int, rng) -> dict:
    msg = cloud(shape, n, rng)
    obstacle = parse_obstacle(msg)
    raster = cspace.raster

    def field_cells() -> np.ndarray:
        return raster.rasterize(obstacle.raster_primitives, field=obstacle.field)

    def planner_cells() -> np.ndarray:  # what CSpace.put rasterizes: the field, then its band
        return exact_cells(raster, field_cells(), obstacle)

    field_only = field_cells()
    cells = planner_cells()
    exact = raster.rasterize(obstacle.primitives)
    tree = distance_function(obstacle.primitives)
    centres = cspace.chain.sphere_centers(np.zeros(cspace.chain.dof))
    occupied = np.zeros(cspace.grid.size, dtype=bool)
    occupied[cells] = True
    checked, touching = free_cell_contacts(cspace.chain, cspace.grid, occupied, msg, samples, rng)
    row = {
        "cloud": shape,
        "points": n,
        "field_voxels": 0 if obstacle.field is None else len(obstacle.field),
        "parse_ms": median_time(lambda: parse_obstacle(msg), repeat) * 1e3,
        "raster_ms": median_time(planner_cells, repeat) * 1e3,
        "raster_field_only_ms": median_time(field_cells, repeat) * 1e3,
        "raster_per_point_ms": median_time(
            lambda: raster.rasterize(obstacle.primitives), 1, warmup=0
        )
        * 1e3,
        "cells_exact": int(exact.size),
        "cells": int(cells.size),
        "cells_field_only": int(field_only.size),
        "false_occupancy": cells.size / max(exact.size, 1) - 1,
        "false_occupancy_field_only": field_only.size / max(exact.size, 1) - 1,
        "equals_points_spheres": bool(np.array_equal(cells, exact)),
        "free_checked": checked,
        "free_touching": touching,
        "distance_tree_ms": median_time(lambda: tree(centres), repeat) * 1e3,
        "distance_numpy_ms": median_time(
            lambda: primitive_sdf(obstacle.primitives, centres), repeat
        )
        * 1e3,
    }
    row["raster_ratio"] = row["raster_ms"] / row["raster_per_point_ms"]
    print(row, flush=True)
    return row


def main() -> None:
    ap = argparse.ArgumentParser()
    ap.add_argument("--cells", type=int, default=64)
    ap.add_argument("--sizes", type=int, nargs="+", default=[1000, 5000, 20000])
    ap.add_argument("--shapes", nargs="+", default=["wall", "person"])
    ap.add_argument("--repeat", type=int, default=3)
    ap.add_argument("--samples", type=int, default=500, help="free configurations checked")
    ap.add_argument("--service", action="store_true", help="through the service as well")
    ap.add_argument("--stream-points", type=int, default=20000)
    ap.add_argument("--hz", type=float, default=10.0)
    ap.add_argument("--seconds", type=float, default=3.0)
    args = ap.parse_args()
    chain = build_chain(load_robot("puma560"))
    cspace = CSpace(chain, Grid.for_chain(chain, args.cells))
    rng = np.random.default_rng(3)
    warm = parse_obstacle(cloud("wall", 300, rng))  # compile first
    cspace.raster.rasterize(warm.primitives)
    cspace.raster.rasterize(warm.raster_primitives, field=warm.field)
    rows = [
        measure(cspace, shape, n, args.repeat, args.samples, rng)
        for shape in args.shapes
        for n in args.sizes
    ]
    print_table("point clouds: a distance field against one sphere a point (ms, medians)", rows)
    result = {"args": vars(args), "rows": rows}
    if args.service:
        answered, stream = perception_service.run(
            args.cells, args.sizes, args.repeat, args.stream_points, args.hz, args.seconds
        )
        print_table("through the service: a frame's PUT to its answer (ms, medians)", answered)
        print_table(f"a stream of frames at {args.hz:g} Hz", [stream])
        result |= {"service": answered, "stream": stream}
    write_json("bench_perception", result)


if __name__ == "__main__":
    main()
