"""A burst of obstacle updates from several publisher processes against a running service,
and the figures of one run: used by the load test and ``benchmarks/bench_load.py``."""

from __future__ import annotations

import json
import subprocess
import sys
import time
from pathlib import Path

import numpy as np
import psutil

from neuroplan.clients import PlannerClient

from .scenarios import SEED_GOAL as GOAL

PUBLISHER = Path(__file__).resolve().parent / "load_publisher.py"


def same_world(got: dict, want: dict) -> bool:
    return set(got) == set(want) and all(
        np.allclose(got[k]["center"], want[k]["center"]) for k in want
    )


def burst(endpoint: str, service_pid: int, publishers: int, rate: float, seconds: float) -> dict:
    """Drive a running service with ``publishers`` load publishers; the figures of one run.
    Raises RuntimeError if the world never reaches the last write of every id."""
    with PlannerClient(connect=[endpoint], timeout=10) as c:
        c.report_state([0.0, 0.0, 0.0])
        c.set_goal(GOAL)
        status_at: list[float] = []
        c.on("status", lambda m: status_at.append(time.monotonic()))
        v0 = c.world()["world_version"]
        service = psutil.Process(service_pid)
        rss = [service.memory_info().rss]
        pubs = [
            subprocess.Popen(
                [sys.executable, str(PUBLISHER), endpoint, f"p{i}", str(seconds), str(rate)],
                stdout=subprocess.PIPE,
                text=True,
            )
            for i in range(publishers)
        ]
        t0 = time.monotonic()
        while any(p.poll() is None for p in pubs):
            rss.append(service.memory_info().rss)
            time.sleep(0.25)
        t_end = time.monotonic()
        results = [json.loads(p.stdout.read()) for p in pubs]
        want = {k: v for r in results for k, v in r["last"].items()}
        while not same_world(c.world()["obstacles"], want):
            if time.monotonic() - t_end > 60:
                raise RuntimeError("the world never reached the last writes")
            time.sleep(0.05)
        # from the end of the burst: the publishers waited for their writes to show first
        settle = max(r["drain_s"] for r in results) + time.monotonic() - t_end
        version = c.world()["world_version"]
        paths = c.subscribe("path")
        t_ask = time.perf_counter()
        c.report_state([0.01, 0.0, 0.0])  # a fresh request for the settled world
        path = paths.wait(lambda m: m["world_version"] == version, timeout=60)
        path_ms = (time.perf_counter() - t_ask) * 1e3
    gaps = np.diff([t for t in status_at if t0 + 1 <= t <= t_end])
    sent = sum(r["sent"] for r in results)
    return {
        "sent": sent,
        "sent_per_s": sent / max(r["seconds"] for r in results),
        "versions_applied": version - v0,
        "status_messages": len(gaps) + 1,
        "status_gap_median_ms": float(np.median(gaps)) * 1e3,
        "status_gap_max_ms": float(gaps.max()) * 1e3,
        "rss_growth_mib": (max(rss) - rss[0]) / 2**20,
        "settle_s": settle,
        "path_after_ms": path_ms,
        "path_reaches_goal": bool(np.allclose(path["waypoints"][-1], GOAL)),
    }
