"""The activity field: per-iteration cost, cold seed plan vs SciPy Dijkstra, path quality.

    python -m benchmarks.bench_field [--sizes 32 64 128] [--rounds 7] [--worlds 50]
                                     [--world-cells 32] [--arch cpu]

Timings are interleaved in rounds (each contender once per round) and ratios are medians of
per-round ratios: this machine's speed drifts by 2x over minutes. The process keeps freed heap
memory (``keep_freed_memory``), so NumPy's temporaries cost no page faults: its fastest mode,
the strict baseline.
"""

from __future__ import annotations

import argparse
import contextlib
import statistics
import sys
import time
from pathlib import Path

import numpy as np
import taichi as ti
from scipy.sparse.csgraph import dijkstra

from neuroplan.clients.scenarios import seed_scenario
from neuroplan.kernels import runtime
from neuroplan.service import FieldParams, Planner

from .common import keep_freed_memory, print_table, write_json
from .plain_stencil import check_against_numpy, plain_lane_stepper, plain_stepper

sys.path.insert(0, str(Path(__file__).resolve().parents[1]))
from tests.support.oracles import cell_path_length, grid_graph
from tests.support.reference_field import numpy_step


def _interleaved(contenders: dict, rounds: int) -> dict[str, list[float]]:
    """Wall time of each contender, one call each per round, in turn: this machine's speed
    drifts by 2x over minutes, so ratios are taken within a round."""
    times = {k: [] for k in contenders}
    for _ in range(rounds):
        for k, fn in contenders.items():
            t0 = time.perf_counter()
            fn()
            times[k].append(time.perf_counter() - t0)
    return times


def _ratio(times: dict, num: str, den: str) -> float:
    return statistics.median(a / b for a, b in zip(times[num], times[den], strict=True))


def iteration_costs(sizes: list[int], rounds: int) -> list[dict]:
    rows = []
    for n in sizes:
        row = {"grid": f"{n}^3"}
        with contextlib.ExitStack() as stack:
            planners = {}
            for layout in ("dense", "sparse"):
                p = stack.enter_context(
                    Planner("puma560", cells=n, params=FieldParams(layout=layout))
                )
                p.set_goal(p.grid.centre((n // 2,) * 3))
                p.step(2)  # compile (each buffer order is its own kernel instance)
                p.restart()
                t0 = time.perf_counter()
                p.step(5)
                row[f"{layout}_first5_ms"] = (time.perf_counter() - t0) / 5 * 1e3
                p.step(n // 2 + 4)  # the wave now covers the whole grid
                planners[layout] = p
            widths, occ = p.widths_unit, p.occupied
            target = (n // 2,) * 3
            x = np.zeros((n,) * 3)
            for _ in range(3):
                x = numpy_step(x, occ, target, widths, 0.03)
            times = _interleaved(
                {
                    "dense_full_ms": planners["dense"].step,
                    "sparse_full_ms": planners["sparse"].step,
                    "numpy_ms": lambda x=x, o=occ, t=target, w=widths: numpy_step(x, o, t, w, 0.03),
                    # the same equation in plain floats, which underflow: the ceiling of any
                    # encoding here
                    "plain_f64_ms": plain_stepper(n, widths, ti.f64).run,
                    "plain_f32_ms": plain_stepper(n, widths, ti.f32).run,
                    # and vectorized: the grid in 8 lanes (slabs), what SIMD could make of it
                    "plain_f64_lanes_ms": plain_lane_stepper(n, widths).run,
                },
                rounds,
            )
            row["dense_blocks_computed"] = planners["dense"].field.active_set.n_todo[None]
        row.update({k: statistics.median(v) * 1e3 for k, v in times.items()})
        row["numpy/dense_full"] = _ratio(times, "numpy_ms", "dense_full_ms")
        row["numpy/sparse_full"] = _ratio(times, "numpy_ms", "sparse_full_ms")
        row["numpy/dense_first5"] = row["numpy_ms"] / row["dense_first5_ms"]
        row["numpy/plain_f64"] = _ratio(times, "numpy_ms", "plain_f64_ms")
        row["numpy/plain_f64_lanes"] = _ratio(times, "numpy_ms", "plain_f64_lanes_ms")
        row["dense_full/plain_f64"] = _ratio(times, "dense_full_ms", "plain_f64_ms")
        rows.append(row)
    return rows


def cold_seed_plan(layout: str, rounds: int) -> dict:
    """Rounds of: the cold seed plan (rasterize + evolve + extract) continued to convergence,
    SciPy's Dijkstra with its graph build, and one NumPy iteration on the same occupancy."""
    sc = seed_scenario()
    with Planner("puma560", cells=64, params=FieldParams(warm_start=False, layout=layout)) as p:
        p.set_world(sc.obstacles)
        p.set_goal(sc.goal)
        p.plan(sc.start)  # compile everything once
        occ, widths = p.occupied, p.grid.widths
        s_cell, g_cell = p.grid.cell_of(sc.start), p.grid.cell_of(sc.goal)
        x = np.zeros(occ.shape)
        for _ in range(3):
            x = numpy_step(x, occ, g_cell, p.widths_unit, 0.03)
        runs = []
        for _ in range(rounds):
            p.set_world({})
            t0 = time.perf_counter()
            p.set_world(sc.obstacles)
            t1 = time.perf_counter()
            p.set_goal(sc.goal)
            r = p.plan(sc.start)
            t2 = time.perf_counter()
            rc = p.plan(sc.start, until="converged")
            t3 = time.perf_counter()
            graph = grid_graph(occ, widths)
            t4 = time.perf_counter()
            dist = dijkstra(graph, indices=np.ravel_multi_index(g_cell, occ.shape))
            t5 = time.perf_counter()
            numpy_step(x, occ, g_cell, p.widths_unit, 0.03)
            t6 = time.perf_counter()
            runs.append(
                {
                    "rasterize_s": t1 - t0,
                    "total_s": t2 - t0,
                    "iterations": r.iterations,
                    "cells": len(r.cells),
                    "dijkstra_build_s": t4 - t3,
                    "dijkstra_search_s": t5 - t4,
                    "dijkstra_total_s": t5 - t3,
                    "plan_iteration_ms": r.timings["evolve"] / r.iterations * 1e3,
                    "converge_iterations": rc.iterations - r.iterations,
                    "converge_iteration_ms": rc.timings["evolve"]
                    / max(1, rc.iterations - r.iterations)
                    * 1e3,
                    "numpy_ms": (t6 - t5) * 1e3,
                }
            )
    out = {"layout": layout, "rounds": rounds}
    out.update({k: statistics.median(run[k] for run in runs) for k in runs[0]})
    out["dijkstra_length"] = float(dist[np.ravel_multi_index(s_cell, occ.shape)])
    for name, num, den in (
        ("dijkstra/neuroplan", "dijkstra_total_s", "total_s"),
        ("numpy/plan_iteration", "numpy_ms", "plan_iteration_ms"),
        ("numpy/converge_iteration", "numpy_ms", "converge_iteration_ms"),
    ):
        out[name] = statistics.median(run[num] / run[den] for run in runs)
    return out


def random_box_world(rng, n: int, boxes: int) -> np.ndarray:
    occ = np.zeros((n, n, n), dtype=bool)
    for _ in range(boxes):
        lo = rng.integers(0, n - 2, 3)
        size = rng.integers(2, max(3, n // 4), 3)
        occ[lo[0] : lo[0] + size[0], lo[1] : lo[1] + size[1], lo[2] : lo[2] + size[2]] = True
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
            firsts.append(
                {"path_cells": len(r.cells), "iterations_to_valid": r.iterations_to_valid}
            )
            done += 1
    summary = {
        "worlds": worlds,
        "grid": f"{n}^3",
        "median_ratio": statistics.median(ratios),
        "max_ratio": max(ratios),
        "mean_ratio": statistics.fmean(ratios),
        "published_median_ratio": statistics.median(published),
        "published_max_ratio": max(published),
    }
    return summary, firsts


def main() -> None:
    ap = argparse.ArgumentParser()
    ap.add_argument("--sizes", type=int, nargs="+", default=[32, 64, 128])
    ap.add_argument("--worlds", type=int, default=50)
    ap.add_argument("--world-cells", type=int, default=32)
    ap.add_argument("--rounds", type=int, default=7, help="interleaved timing rounds")
    ap.add_argument("--skip-iteration", action="store_true", help="skip the per-iteration table")
    ap.add_argument(
        "--arch",
        default="cpu",
        help="Taichi arch of every contender but NumPy and Dijkstra (cpu, cuda, vulkan, amdgpu)",
    )
    args = ap.parse_args()
    numpy_heap_kept = keep_freed_memory()
    try:
        print(f"Taichi runs on {runtime.init(args.arch)}")
    except runtime.ArchUnavailable as exc:
        sys.exit(f"bench_field: {exc}")
    if not args.skip_iteration:
        check_against_numpy()  # the plain ceilings compute the field's equation
    rows = [] if args.skip_iteration else iteration_costs(args.sizes, args.rounds)
    print_table(
        "per-iteration time (ms): dense vs sparse vs NumPy (same equation, float64) vs "
        "the plain-float ceiling",
        rows,
    )
    seed = [cold_seed_plan(layout, args.rounds) for layout in ("dense", "sparse")]
    print_table(
        "cold seed plan (rasterize + evolve + extract) vs SciPy Dijkstra (build + search);"
        " a plan's iterations (field step, head ascent, and its share of the plan's"
        " reachability check) vs one NumPy iteration",
        seed,
    )
    quality, firsts = path_quality(args.worlds, args.world_cells)
    print_table("path length / Dijkstra optimum on random box worlds", [quality])
    ratio = [f["iterations_to_valid"] / f["path_cells"] for f in firsts]
    first_summary = {
        "median_iterations_per_path_cell": statistics.median(ratio),
        "max_iterations_per_path_cell": max(ratio),
    }
    print_table("iterations to the first valid path / path cells", [first_summary])
    write_json(
        "field",
        {
            "arch": runtime.started(),
            "numpy_heap_kept": numpy_heap_kept,
            "iteration": rows,
            "seed_plan": seed,
            "quality": quality,
            "first_valid": first_summary,
            "first_valid_runs": firsts,
        },
    )


if __name__ == "__main__":
    main()
