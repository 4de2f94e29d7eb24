"""Moving along joint-space polylines: what an arm following a published path does."""

from __future__ import annotations

import itertools

import numpy as np

# rad/s along a path for a playback that has no trajectory to follow (the live view's fallback).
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


def sample_trajectory(trajectory: dict, t: float) -> tuple[np.ndarray, np.ndarray]:
    """Position and velocity of a path message's ``trajectory`` at ``t`` seconds (clamped to
    its span): cubic Hermite between the samples, which matches the positions and velocities
    the service sampled."""
    ts = np.asarray(trajectory["t"], dtype=float)
    q = np.asarray(trajectory["q"], dtype=float)
    qd = np.asarray(trajectory["qd"], dtype=float)
    if t <= ts[0] or len(ts) == 1:
        return q[0].copy(), qd[0].copy() if t > ts[0] else np.zeros_like(q[0])
    if t >= ts[-1]:
        return q[-1].copy(), np.zeros_like(q[-1])
    i = int(np.searchsorted(ts, t, side="right") - 1)
    h = ts[i + 1] - ts[i]
    u = (t - ts[i]) / h
    h00, h10, h01, h11 = (
        2 * u**3 - 3 * u**2 + 1,
        u**3 - 2 * u**2 + u,
        -2 * u**3 + 3 * u**2,
        u**3 - u**2,
    )
    pos = h00 * q[i] + h10 * h * qd[i] + h01 * q[i + 1] + h11 * h * qd[i + 1]
    d00, d10, d01, d11 = 6 * u**2 - 6 * u, 3 * u**2 - 4 * u + 1, -6 * u**2 + 6 * u, 3 * u**2 - 2 * u
    vel = (d00 * q[i] + d01 * q[i + 1]) / h + d10 * qd[i] + d11 * qd[i + 1]
    return pos, vel
