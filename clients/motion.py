"""Moving along joint-space polylines: what an arm following a published path does."""

from __future__ import annotations

import itertools

import numpy as np

# rad/s along a path: how fast the simulated arm, the scenario client and the playback move.
ARM_SPEED = 0.6


def polyline_length(points) -> float:
    points = np.asarray(points, dtype=float)
    return float(np.linalg.norm(np.diff(points, axis=0), axis=1).sum()) if len(points) > 1 else 0.0


def advance(path, distance: float) -> np.ndarray:
    """The point ``distance`` (joint-space, radians) along a polyline."""
    path = np.asarray(path, dtype=float)
    for a, b in itertools.pairwise(path):
        seg = float(np.linalg.norm(b - a))
        if distance <= seg:
            return a + (b - a) * (distance / seg if seg > 0 else 0.0)
        distance -= seg
    return path[-1].copy()
