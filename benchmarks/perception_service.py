"""Point clouds through the real service over Zenoh: how long a frame waits for its answer, and
what a 10 Hz camera stream gets (``bench_perception --service``).

A frame is answered when the service publishes a path for its world version (or a later one),
or a status saying that version is ``unreachable``: what a client waiting on that frame sees.
"""

from __future__ import annotations

import base64
import contextlib
import itertools
import statistics
import tempfile
import threading
import time
from collections.abc import Iterator
from pathlib import Path

import numpy as np

from neuroplan.clients import PlannerClient
from tests.support.scenarios import SEED_GOAL
from tests.support.service_proc import free_port, start_service, stop, wait_alive


def binary_wall(n: int, y: float, rng: np.random.Generator) -> dict:
    """A camera's view of a wall 0.8 m in front of the PUMA, 0.5 m wide, centred at ``y``, as
    a driver sends it: float32 x, y, z in base64."""
    pts = np.column_stack(
        [np.full(n, 0.8), y + rng.uniform(-0.25, 0.25, n), rng.uniform(0.3, 1.0, n)]
    ).astype("<f4")
    return {
        "shape": "points",
        "points_f32": base64.b64encode(pts.tobytes()).decode(),
        "radius": 0.01,
    }


class Answers:
    """The newest world version answered (by a path or an ``unreachable`` status) and when,
    and the times statuses arrived, from the client's callbacks."""

    def __init__(self, client: PlannerClient):
        self._cond = threading.Condition()
        self.answered: dict[int, float] = {}
        self.planned_ms: dict[int, float] = {}  # the service's own time, change to path
        self.paths: list[tuple[float, int]] = []
        self.status_times: list[float] = []
        client.on("path", self._on_path)
        client.on("status", self._on_status)

    def _mark(self, version: int, now: float) -> None:
        with self._cond:
            self.answered.setdefault(version, now)
            self._cond.notify_all()

    def _on_path(self, msg: dict) -> None:
        now = time.perf_counter()
        self.paths.append((now, msg["world_version"]))
        self.planned_ms.setdefault(msg["world_version"], msg["planned_ms"])
        self._mark(msg["world_version"], now)

    def _on_status(self, msg: dict) -> None:
        now = time.perf_counter()
        self.status_times.append(now)
        if msg["state"] == "unreachable":
            self._mark(msg["world_version"], now)

    def first_at_or_after(self, version: int) -> float | None:
        times = [t for v, t in self.answered.items() if v >= version]
        return min(times) if times else None

    def wait(self, version: int, timeout: float) -> float | None:
        deadline = time.perf_counter() + timeout
        with self._cond:
            while (at := self.first_at_or_after(version)) is None:
                left = deadline - time.perf_counter()
                if left <= 0:
                    return None
                self._cond.wait(left)
        return at


@contextlib.contextmanager
def headless_service(cells: int) -> Iterator[str]:
    """The real service in its own process, headless, on a free loopback port: its endpoint,
    once it answers (its kernels compiled)."""
    port = free_port()
    endpoint = f"tcp/127.0.0.1:{port}"
    with tempfile.TemporaryDirectory() as tmp:
        proc = start_service(Path(tmp), port, settings={"cells": cells, "plan_timeout_s": 10.0})
        try:
            wait_alive(proc, endpoint, timeout=300)
            yield endpoint
        finally:
            stop(proc, timeout=60)


def run(cells: int, sizes: list[int], repeat: int, stream_points: int, hz: float, seconds: float):
    """Start the service headless, measure each size's PUT-to-answer, then the stream."""
    with headless_service(cells) as endpoint, PlannerClient(connect=[endpoint], timeout=30) as c:
        answers = Answers(c)
        c.set_world({})
        c.report_state([0.0, 0.0, 0.0])
        c.set_goal(SEED_GOAL)
        rows = [_answer_row(c, answers, n, repeat) for n in sizes]
        stream = _stream(c, answers, stream_points, hz, seconds)
    return rows, stream


def _put(c: PlannerClient, obstacle: dict) -> tuple[float, int]:
    """PUT and return when it was sent and the world version it made."""
    t0 = time.perf_counter()
    outcome = c.put_obstacle("camera", obstacle)
    assert outcome is not None and outcome["outcome"] == "accepted", outcome
    return t0, outcome["world_version"]


def _answer_row(c: PlannerClient, answers: Answers, n: int, repeat: int) -> dict:
    rng = np.random.default_rng(n)
    times, planned = [], []
    for k in range(repeat + 1):  # the first frame of a size compiles kernel variants
        t0, version = _put(c, binary_wall(n, -0.3 + 0.6 * rng.uniform(), rng))
        at = answers.wait(version, timeout=60)
        if k > 0:
            times.append(float("nan") if at is None else (at - t0) * 1e3)
            planned.append(answers.planned_ms.get(version, float("nan")))
        time.sleep(0.5)
    row = {
        "points": n,
        "put_to_answer_ms": statistics.median(times),
        "planned_ms": statistics.median(planned),
        "runs_ms": [round(t, 1) for t in times],
    }
    print(row, flush=True)
    return row


def _stream(c: PlannerClient, answers: Answers, n: int, hz: float, seconds: float) -> dict:
    """Frames of ``n`` points sliding 2 cm a frame, sent at ``hz`` without waiting."""
    rng = np.random.default_rng(7)
    frames = [binary_wall(n, -0.3 + 0.02 * k, rng) for k in range(int(hz * seconds))]
    version0 = c.world()["world_version"]
    status_before = len(answers.status_times)
    start = time.perf_counter()
    for k, frame in enumerate(frames[:-1]):
        time.sleep(max(0.0, start + k / hz - time.perf_counter()))
        c.put_obstacle("camera", frame, wait=False)
    time.sleep(max(0.0, start + (len(frames) - 1) / hz - time.perf_counter()))
    last_sent, last_version = _put(c, frames[-1])  # its outcome names its version
    at = answers.wait(last_version, timeout=30)
    end = time.perf_counter()
    statuses = [start, *answers.status_times[status_before:], end]
    versions = {v for t, v in answers.paths if start <= t <= end and v > version0}
    return {
        "points": n,
        "hz": hz,
        "frames": len(frames),
        "frames_with_a_path": len(versions),
        "world_versions": last_version - version0,
        "last_frame_answered_ms": None if at is None else (at - last_sent) * 1e3,
        "longest_status_gap_s": max(b - a for a, b in itertools.pairwise(statuses)),
    }
