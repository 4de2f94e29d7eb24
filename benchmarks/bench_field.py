"""The activity field: per-iteration cost, cold seed plan vs SciPy Dijkstra, path quality.

    python -m benchmarks.bench_field [--sizes 32 64 128] [--worlds 50] [--world-cells 32]
"""

from __future__ import annotations

import argparse
import statistics
import sys
import time
from pathlib import Path

import numpy as np
import taichi as ti
from neuroplan.clients.scenarios import seed_scenario
from neuroplan.service.planner import FieldParams, Planner
from scipy.sparse.csgraph import dijkstra

from .common import median_time, print_table, write_json
from .plain_stencil import plain_iteration_ms

sys.path.insert(0, str(Path(__file__).resolve().parents[1]))
from tests.oracles import cell_path_length, grid_graph
from tests.reference_field import numpy_step


def iteration_costs(sizes: list[int]) -> list[dict]:
    rows = []
    for n in sizes:
        row = {"grid": f"{n}^3"}
        for layout in ("dense", "sparse"):
            with Planner("puma560", cells=n, params=FieldParams(layout=layout)) as p:
                p.set_goal(p.grid.centre((n // 2,) * 3))
                p.step(2)  # compile (each buffer order is its own kernel instance)
                p._restart()
                t0 = time.perf_counter()
                p.step(5)
                row[f"{layout}_first5_ms"] = (time.perf_counter() - t0) / 5 * 1e3
                p.step(n // 2 + 4)  # the wave now covers the whole grid
                row[f"{layout}_full_ms"] = median_time(lambda p=p: p.step(), repeats=7) * 1e3
                row[f"{layout}_blocks"] = p.field.active_blocks()
                widths, occ = p.widths_unit, p.occupied
        x = np.zeros((n,) * 3)
        target = (n // 2,) * 3
        for _ in range(3):
            x = numpy_step(x, occ, target, widths, 0.03)
        step_once = lambda x=x, o=occ, t=target, w=widths: numpy_step(x, o, t, w, 0.03)  # noqa: E731
        row["numpy_ms"] = median_time(step_once,
                                      repeats=3) * 1e3
        best = min(row["dense_full_ms"], row["sparse_full_ms"])
        row["numpy/best_full"] = row["numpy_ms"] / best
        row["numpy/dense_first5"] = row["numpy_ms"] / row["dense_first5_ms"]
        # the same equation in plain floats, which underflow: the ceiling of any encoding here
        for name, dtype in (("plain_f64_ms", ti.f64), ("plain_f32_ms", ti.f32)):
            row[name] = plain_iteration_ms(n, widths, dtype)
        row["numpy/plain_f64"] = row["numpy_ms"] / row["plain_f64_ms"]
        rows.append(row)
    return rows


def cold_seed_plan(layout: str) -> dict:
    sc = seed_scenario()
    out = {"layout": layout}
    with Planner("puma560", cells=64, params=FieldParams(warm_start=False,
                                                        layout=layout)) as p:
        p.set_world(sc.obstacles)
        p.set_goal(sc.goal)
        p.plan(sc.start)  # compile everything once

        def cold():
            p.set_world({})
            t0 = time.perf_counter()
            p.set_world(sc.obstacles)
            t1 = time.perf_counter()
            p.set_goal(sc.goal)
            r = p.plan(sc.start)
            out.update(rasterize_s=t1 - t0, total_s=time.perf_counter() - t0,
                       iterations=r.iterations, cells=len(r.cells))
            return r

        out["median_total_s"] = median_time(cold, repeats=3, warmup=0)
        occ, widths = p.occupied, p.grid.widths
        s_cell, g_cell = p.grid.cell_of(sc.start), p.grid.cell_of(sc.goal)
    builds, searches = [], []
    for _ in range(3):  # medians, as for the planner
        t0 = time.perf_counter()
        graph = grid_graph(occ, widths)
        t1 = time.perf_counter()
        dist = dijkstra(graph, indices=np.ravel_multi_index(g_cell, occ.shape))
        builds.append(t1 - t0)
        searches.append(time.perf_counter() - t1)
    out.update(dijkstra_build_s=statistics.median(builds),
               dijkstra_search_s=statistics.median(searches),
               dijkstra_total_s=statistics.median(b + s for b, s in zip(builds, searches,
                                                                         strict=True)),
               dijkstra_length=float(dist[np.ravel_multi_index(s_cell, occ.shape)]))
    out["dijkstra_over_neuroplan"] = out["dijkstra_total_s"] / out["median_total_s"]
    return out


def random_box_world(rng, n: int, boxes: int) -> np.ndarray:
    occ = np.zeros((n, n, n), dtype=bool)
    for _ in range(boxes):
        lo = rng.integers(0, n - 2, 3)
        size = rng.integers(2, max(3, n // 4), 3)
        occ[lo[0]:lo[0] + size[0], lo[1]:lo[1] + size[1], lo[2]:lo[2] + size[2]] = True
    return occ


def path_quality(worlds: int, n: int) -> tuple[dict, list[dict]]:
    rng = np.random.default_rng(42)
    ratios, published, firsts = [], [], []
    with Planner("puma560", cells=n) as p:
        done = 0
        while done < worlds:
            occ = random_box_world(rng, n, boxes=12)
            free = np.argwhere(~occ)
            s_cell, g_cell = free[rng.choice(len(free), 2, replace=False)]
            if np.max(np.abs(s_cell - g_cell)) < n // 3:
                continue
            graph = grid_graph(occ, p.grid.widths)
            dist = dijkstra(graph, indices=np.ravel_multi_index(tuple(g_cell), occ.shape))
            optimum = dist[np.ravel_multi_index(tuple(s_cell), occ.shape)]
            if not np.isfinite(optimum):
                continue
            p.load_occupancy(occ)
            p.set_goal(p.grid.centre(g_cell))
            r = p.plan(p.grid.centre(s_cell), until="converged")
            ratios.append(cell_path_length(r.cells, p.grid.widths) / optimum)
            # what the service publishes: the ascent shortened through free boxes (straight
            # segments, so it can beat the 26-connected optimum)
            published.append(r.length / optimum)
            firsts.append({"path_cells": len(r.cells), "iterations_to_valid":
                           r.iterations_to_valid})
            done += 1
    summary = {"worlds": worlds, "grid": f"{n}^3", "median_ratio": statistics.median(ratios),
               "max_ratio": max(ratios), "mean_ratio": statistics.fmean(ratios),
               "published_median_ratio": statistics.median(published),
               "published_max_ratio": max(published)}
    return summary, firsts


def main() -> None:
    ap = argparse.ArgumentParser()
    ap.add_argument("--sizes", type=int, nargs="+", default=[32, 64, 128])
    ap.add_argument("--worlds", type=int, default=50)
    ap.add_argument("--world-cells", type=int, default=32)
    ap.add_argument("--skip-iteration", action="store_true", help="skip the per-iteration table")
    args = ap.parse_args()
    rows = [] if args.skip_iteration else iteration_costs(args.sizes)
    print_table("per-iteration time (ms): dense vs sparse vs NumPy (same equation, float64) vs "
                "the plain-float ceiling", rows)
    seed = [cold_seed_plan(layout) for layout in ("dense", "sparse")]
    print_table("cold seed plan (rasterize + evolve + extract) vs SciPy Dijkstra (build + search)",
                seed)
    quality, firsts = path_quality(args.worlds, args.world_cells)
    print_table("path length / Dijkstra optimum on random box worlds", [quality])
    ratio = [f["iterations_to_valid"] / f["path_cells"] for f in firsts]
    first_summary = {"median_iterations_per_path_cell": statistics.median(ratio),
                     "max_iterations_per_path_cell": max(ratio)}
    print_table("iterations to the first valid path / path cells", [first_summary])
    write_json("field", {"iteration": rows, "seed_plan": seed, "quality": quality,
                         "first_valid": first_summary, "first_valid_runs": firsts})


if __name__ == "__main__":
    main()
