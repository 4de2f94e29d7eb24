"""The rasterizer of this checkout against the one of an earlier commit, paired in one process.

Run one process after the other, two rasterizers whose times differ by a tenth cannot be told
apart on a noisy machine. Here both rasterize the same obstacles alternately (which goes first
alternates too), each after one untimed call, and every pair's cells must be equal. Per
``bench_peers`` family: three obstacles of a world (what a cluster moves) and the whole world.

    python -m benchmarks.bench_raster_pair [--base 85359b0] [--worlds 12] [--seed 3]

``--base`` names a commit whose ``kernels/occupancy.py`` stands alone (imports only the
package's primitives), as it did up to 85359b0.
"""

from __future__ import annotations

import argparse
import importlib.util
import statistics
import subprocess
import sys
import tempfile
import time
from pathlib import Path

import numpy as np

from neuroplan.kernels.occupancy import OccupancyRaster
from neuroplan.service import Planner
from neuroplan.service.cspace.obstacles import parse_obstacle

from .common import print_table, write_json
from .peers_worlds import FAMILIES, family_world

ROOT = Path(__file__).resolve().parents[1]


def base_raster(rev: str):
    """``OccupancyRaster`` as commit ``rev`` wrote it, loaded as a module of its own."""
    source = subprocess.run(
        ["git", "show", f"{rev}:kernels/occupancy.py"],
        cwd=ROOT,
        capture_output=True,
        text=True,
        check=True,
    ).stdout
    path = Path(tempfile.mkdtemp()) / "base_occupancy.py"
    path.write_text(source)
    spec = importlib.util.spec_from_file_location("base_occupancy", path)
    assert spec is not None and spec.loader is not None
    module = importlib.util.module_from_spec(spec)
    sys.modules["base_occupancy"] = module
    spec.loader.exec_module(module)
    return module.OccupancyRaster


def timed(raster, items) -> tuple[float, list[np.ndarray]]:
    raster.rasterize_many(items)
    t0 = time.perf_counter()
    cells = raster.rasterize_many(items)
    return time.perf_counter() - t0, cells


def main() -> None:
    ap = argparse.ArgumentParser()
    ap.add_argument("--base", default="85359b0")
    ap.add_argument("--worlds", type=int, default=12, help="worlds per family")
    ap.add_argument("--seed", type=int, default=3)
    args = ap.parse_args()
    rng = np.random.default_rng(args.seed)
    with Planner("puma560", cells=64) as p:
        c, g = p.chain, p.grid
        parts = (g.lower, g.widths, g.cells, c.origins, c.axes)
        spheres = (c.sphere_segment, c.sphere_center, c.sphere_radius)
        base, ours = base_raster(args.base)(*parts, *spheres), OccupancyRaster(*parts, *spheres)
        forearm = 2 * float(c.sphere_radius[c.sphere_segment == p.dof].max())
        rows, all_ratios = [], []
        for family in FAMILIES:
            t_base, t_ours, equal = [], [], True
            for i in range(args.worlds):
                world = family_world(family, rng, forearm)
                for keys in (list(world)[:3], list(world)):
                    items = [(parse_obstacle(world[k]).raster_primitives, None, None) for k in keys]
                    order = [(base, t_base), (ours, t_ours)][:: 1 if i % 2 else -1]
                    cells = []
                    for raster, times in order:
                        seconds, got = timed(raster, items)
                        times.append(seconds)
                        cells.append(got)
                    equal &= all(np.array_equal(a, b) for a, b in zip(*cells, strict=True))
            ratios = [b / a for a, b in zip(t_base, t_ours, strict=True)]
            all_ratios += ratios
            rows.append(
                {
                    "family": family,
                    f"{args.base} ms": round(statistics.median(t_base) * 1e3, 1),
                    "this checkout ms": round(statistics.median(t_ours) * 1e3, 1),
                    "ratio (paired median)": round(statistics.median(ratios), 3),
                    "equal cells": equal,
                }
            )
    print_table(f"rasterizing against {args.base}, {2 * args.worlds} pairs a family", rows)
    print(f"all families: paired median ratio {statistics.median(all_ratios):.3f}")
    write_json("raster_pair", {"args": vars(args), "rows": rows})
    if not all(r["equal cells"] for r in rows):
        raise SystemExit("the two rasterizers gave different cells")


if __name__ == "__main__":
    main()
