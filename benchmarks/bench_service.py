"""End-to-end replanning latency through the real service process over Zenoh on loopback.

    python -m benchmarks.bench_service [--cells 64] [--changes 40]

Another process (this one) PUTs an obstacle and waits for the first path naming the new
world version. ``planned_ms`` in that path is the service's own time from applying the change to
the path; the difference is transport, decoding and publishing.
"""

from __future__ import annotations

import argparse
import statistics
import tempfile
import time
from pathlib import Path

import numpy as np

from neuroplan.clients import PlannerClient
from tests.support.scenarios import SEED_GOAL as GOAL
from tests.support.service_proc import free_port, start_service, stop, wait_alive

from .common import print_table, write_json


def percentile(values, q):
    return float(np.percentile(np.asarray(values), q))


def main() -> None:
    ap = argparse.ArgumentParser()
    ap.add_argument("--cells", type=int, default=64)
    ap.add_argument("--changes", type=int, default=40)
    args = ap.parse_args()
    port = free_port()
    endpoint = f"tcp/127.0.0.1:{port}"
    rows = []
    with tempfile.TemporaryDirectory() as tmp:
        # The same changes with the service headless, then streaming to Rerun with PyBullet
        # playback: the view runs on its own thread and must not slow planning.
        for label, extra in (
            ("headless", []),
            ("rerun-save + playback", ["--rerun-save", f"{tmp}/bench.rrd"]),
        ):
            proc = start_service(Path(tmp), port, extra=extra, settings={"cells": args.cells})
            try:
                wait_alive(proc, endpoint, timeout=180)
                rows += [{"service": label, **r} for r in run(endpoint, args.changes)]
            finally:
                stop(proc, timeout=60)
    e2e = [r["median_ms"] for r in rows if r["measure"].startswith("end to end")]
    print_table(f"obstacle PUT -> new path received ({args.cells}^3, {args.changes} changes)", rows)
    print(f"\nend-to-end median with Rerun + playback / headless: {e2e[1] / e2e[0]:.2f}")
    write_json(
        "service",
        {
            "rows": rows,
            "cells": args.cells,
            "changes": args.changes,
            "rerun_over_headless": e2e[1] / e2e[0],
        },
    )


def run(endpoint: str, changes: int) -> list[dict]:
    with PlannerClient(connect=[endpoint], timeout=10) as c:
        paths = c.subscribe("path")
        c.set_world({})
        c.report_state([0.0, 0.0, 0.0])
        c.set_goal(GOAL)
        paths.wait(lambda m: m["converged"], timeout=120)
        version = c.world()["world_version"]
        e2e, planned = [], []
        rng = np.random.default_rng(0)
        for k in range(changes + 3):  # the first three compile kernel variants: not counted
            centre = [0.55 + 0.1 * rng.uniform(), -0.5 + 0.05 * rng.uniform(), 1.3]
            t0 = time.perf_counter()
            c.put_obstacle("blob", {"shape": "sphere", "center": centre, "radius": 0.05})
            version += 1
            msg = paths.wait(lambda m, v=version: m["world_version"] >= v, timeout=60)
            if k >= 3:
                e2e.append((time.perf_counter() - t0) * 1e3)
                planned.append(msg["planned_ms"])
            paths.wait(lambda m, v=version: m["world_version"] >= v and m["converged"], timeout=60)
        overhead = [a - b for a, b in zip(e2e, planned, strict=True)]
    return [
        {"measure": name, "median_ms": statistics.median(v), "p99_ms": percentile(v, 99)}
        for name, v in (
            ("end to end (PUT -> path)", e2e),
            ("planner compute (planned_ms)", planned),
            ("overhead: transport, decode, publish", overhead),
        )
    ]


if __name__ == "__main__":
    main()
