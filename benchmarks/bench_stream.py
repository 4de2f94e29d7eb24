"""An obstacle moving at camera rate through the real service: how many frames get a path, and
how fast ``plan`` queries are answered meanwhile.

    python -m benchmarks.bench_stream [--cells 64] [--hz 10] [--seconds 30] [--radius 0.08]

A sphere circles through the PUMA's workspace (0.55 m from the base's axis, 0.9 m up, one turn
every 8 s), one obstacle PUT a frame at ``--hz`` without waiting for outcomes; the live goal
alternates between two configurations every 3 s, the arm's state stays at the start. Another
client sends a ``plan`` query from a start near the arm's to the live goal every 0.3 s. A frame
has a path when the service publishes a path for its world version (frames it coalesced into a
later one have none of their own).
"""

from __future__ import annotations

import argparse
import statistics
import threading
import time

import numpy as np

from neuroplan.clients import PlannerClient, PlannerError

from .common import print_table, write_json
from .perception_service import Answers, headless_service

START = [0.0, 0.0, 0.0]
GOALS = ([2.0, -0.6, 1.0], [-2.0, -0.4, 0.8])
QUERY_EVERY = 0.3
GOAL_EVERY = 3.0


def sphere_at(t: float, radius: float) -> dict:
    a = 2 * np.pi * t / 8.0
    return {
        "shape": "sphere",
        "center": [0.55 * np.cos(a), 0.55 * np.sin(a), 0.9],
        "radius": radius,
    }


def _queries(endpoint: str, stop_at: float, out: list) -> None:
    """``plan`` queries to the live goal until ``stop_at``: (answer ms, ok)."""
    with PlannerClient(connect=[endpoint], timeout=30) as c:
        rng = np.random.default_rng(3)
        while time.perf_counter() < stop_at:
            start = np.array(START) + rng.uniform(-0.05, 0.05, 3)
            t0 = time.perf_counter()
            try:
                c.plan(start, timeout=10)
                out.append(((time.perf_counter() - t0) * 1e3, True))
            except PlannerError:
                out.append(((time.perf_counter() - t0) * 1e3, False))
            time.sleep(QUERY_EVERY)


def run(cells: int, hz: float, seconds: float, radius: float) -> dict:
    with headless_service(cells) as endpoint, PlannerClient(connect=[endpoint], timeout=30) as c:
        answers = Answers(c)
        c.set_world({})
        c.report_state(START)
        c.set_goal(GOALS[0])
        c.put_obstacle("mover", sphere_at(0.0, radius))  # compiles what a frame needs
        time.sleep(2.0)
        version0 = c.world()["world_version"]
        queries: list = []
        start = time.perf_counter()
        asker = threading.Thread(
            target=_queries, args=(endpoint, start + seconds, queries), daemon=True
        )
        asker.start()
        frames, goal = int(hz * seconds), 0
        for k in range(frames):
            time.sleep(max(0.0, start + k / hz - time.perf_counter()))
            if int((k / hz) // GOAL_EVERY) % 2 != goal:
                goal = 1 - goal
                c.set_goal(GOALS[goal], wait=False)
            c.put_obstacle("mover", sphere_at(k / hz, radius), wait=False)
        last_version = c.world()["world_version"]
        time.sleep(1.0)
        asker.join(timeout=15)
        pathed = {v for _, v in answers.paths if v > version0}
        statuses = [start, *[t for t in answers.status_times if t >= start]]
    answered = [ms for ms, ok in queries if ok]
    return {
        "hz": hz,
        "seconds": seconds,
        "frames": frames,
        "world_versions": last_version - version0,
        "versions_with_a_path": len(pathed),
        "paths_per_second": round(len(pathed) / seconds, 2),
        "queries": len(queries),
        "queries_answered": len(answered),
        "query_median_ms": round(statistics.median(answered), 1) if answered else None,
        "query_p90_ms": round(float(np.percentile(answered, 90)), 1) if answered else None,
        "longest_status_gap_s": round(float(np.max(np.diff(statuses), initial=0.0)), 3),
    }


def main() -> None:
    ap = argparse.ArgumentParser()
    ap.add_argument("--cells", type=int, default=64)
    ap.add_argument("--hz", type=float, default=10.0)
    ap.add_argument("--seconds", type=float, default=30.0)
    ap.add_argument("--radius", type=float, default=0.08)
    args = ap.parse_args()
    row = run(args.cells, args.hz, args.seconds, args.radius)
    print_table("an obstacle moving through the service", [row])
    write_json("bench_stream", {"args": vars(args), "summary": row})


if __name__ == "__main__":
    main()
