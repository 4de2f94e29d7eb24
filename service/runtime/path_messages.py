"""Path payloads: a sequence number each, and the path's trajectory.

Every path the service publishes or replies with is built here, so sequence numbers never
repeat across the loop's paths and the plan queries' replies. Timing a path (toppra) costs
more than a kept path's answer (planning/standing.py), so the last trajectory is reused for
the same path from the same velocity and carried interval, which would time the same.
"""

from __future__ import annotations

import time
from dataclasses import dataclass

import numpy as np

from neuroplan.service.planning.planner import Planner
from neuroplan.service.planning.result import PlanResult
from neuroplan.service.planning.trajectory import Trajectory
from neuroplan.service.runtime import messages


@dataclass
class PathMessages:
    planner: Planner
    seq: int = 0  # of the last path payload, published or replied
    _timed: tuple[tuple, Trajectory] | None = None  # the last path's timing, and its key

    def message(
        self, r: PlanResult, start, since: float, goal_id: str | None, start_velocity=None
    ) -> messages.Path:
        """A path message with its trajectory; ``planned_ms`` counts from ``since`` (the
        change, or the query's arrival)."""
        self.seq += 1
        trajectory = self._timing(r.waypoints, start_velocity)
        return messages.Path(
            seq=self.seq,
            world_version=r.world_version,
            goal=r.goal.tolist(),
            goal_id=goal_id,
            start=list(map(float, start)),
            waypoints=r.waypoints.tolist(),
            length=r.length,
            iterations=r.iterations,
            iterations_since_change=r.iterations_since_change,
            converged=r.converged,
            trajectory=trajectory.to_message(),
            duration=trajectory.duration,
            planned_ms=(time.perf_counter() - since) * 1e3,
            goal_pose=r.goal_pose,
            clearance=round(r.clearance, 6),  # metres: a micrometre is plenty
        )

    def _timing(self, waypoints: np.ndarray, start_velocity) -> Trajectory:
        basis = self.planner.basis
        key = (
            waypoints.shape,
            waypoints.tobytes(),
            None if start_velocity is None else np.asarray(start_velocity, float).tobytes(),
            None if basis is None else (basis.lower.tobytes(), basis.upper.tobytes()),
        )
        if self._timed is None or self._timed[0] != key:
            self._timed = (key, self.planner.trajectory(waypoints, start_velocity))
        return self._timed[1]
