"""Trajectories along planned paths: computation time, duration against two yardsticks, size.

    python -m benchmarks.bench_trajectory [--cells 64] [--worlds 20]

Per path (the seed path with its obstacles, then one path in each random world): the time
``Planner.trajectory`` takes (median of 5), the duration against the velocity-only lower
bound (each segment at the slowest joint's full speed, no acceleration limit) and against the
constant 0.6 rad/s the simulated arm used before, the samples and the JSON payload's size.
"""

from __future__ import annotations

import argparse
import json
import statistics

import numpy as np

from neuroplan.clients.motion import ARM_SPEED, polyline_length
from neuroplan.clients.scenarios import seed_scenario
from neuroplan.service import Planner, PlanningError
from neuroplan.service.planning.warm_up import warm_up
from tests.support.oracles import random_world

from .common import median_time, print_table, write_json


def velocity_bound(waypoints: np.ndarray, vmax: np.ndarray) -> float:
    return float(np.sum(np.max(np.abs(np.diff(waypoints, axis=0)) / vmax, axis=1)))


def measure(p: Planner, name: str, waypoints: np.ndarray) -> dict:
    seconds = median_time(lambda: p.trajectory(waypoints))
    tr = p.trajectory(waypoints)
    return {
        "path": name,
        "waypoints": len(waypoints),
        "compute_ms": seconds * 1e3,
        "duration_s": tr.duration,
        "duration/velocity_bound": tr.duration / velocity_bound(waypoints, p.joint_limits.velocity),
        "duration/constant_speed": tr.duration / (polyline_length(waypoints) / ARM_SPEED),
        "samples": len(tr.t),
        "payload_kib": len(json.dumps(tr.to_message()).encode()) / 1024,
    }


def main() -> None:
    ap = argparse.ArgumentParser()
    ap.add_argument("--cells", type=int, default=64)
    ap.add_argument("--worlds", type=int, default=20)
    args = ap.parse_args()
    rows = []
    sc = seed_scenario()
    rng = np.random.default_rng(5)
    with Planner("puma560", cells=args.cells) as p:
        warm_up(p)
        p.set_world(sc.obstacles)
        p.set_goal(sc.goal)
        rows.append(measure(p, "seed", p.plan(sc.start, until="converged").waypoints))
        while len(rows) < args.worlds + 1:
            p.set_world(random_world(rng, 6))
            free = np.argwhere(~p.occupied)
            a, b = free[rng.choice(len(free), 2, replace=False)]
            try:
                p.set_goal(p.grid.centre(b))
                r = p.plan(p.grid.centre(a), until="converged")
            except PlanningError:
                continue
            if r.reached and len(r.waypoints) > 2:
                rows.append(measure(p, f"random-{len(rows)}", r.waypoints))
    summary = {
        k: statistics.median(r[k] for r in rows)
        for k in ("compute_ms", "duration/velocity_bound", "duration/constant_speed", "payload_kib")
    }
    summary["compute_ms_max"] = max(r["compute_ms"] for r in rows)
    summary["samples_max"] = max(r["samples"] for r in rows)
    print_table("trajectories along planned paths (64^3 unless --cells)", rows)
    print_table("medians", [summary])
    write_json("bench_trajectory", {"cells": args.cells, "rows": rows, "summary": summary})


if __name__ == "__main__":
    main()
