"""Time along a path: positions and velocities a controller can follow within joint limits,
without ever leaving the free cells the path runs through.

The path's corners are blended, each by a quadratic Bezier curve inside the free cell of its
corner: an interior waypoint is the centre of a free cell, and the blend's two ends lie on the
adjacent segments within half a cell of it along every axis, so the blend (inside the triangle of
its ends and the corner) stays in that convex cell. The blend leaves and joins the segments with
the same unit tangent, so the velocity is continuous. toppra then finds the fastest timing along
that exact geometric path under the velocity and acceleration limits, at rest at both ends (or
from the arm's velocity along the path at the start); its constant-acceleration parametrization
evaluates the path itself, so every sample lies on it.
"""

from __future__ import annotations

import itertools
from dataclasses import dataclass

import numpy as np
import toppra as ta
import toppra.algorithm as algo
import toppra.constraint as constraint
from toppra.interpolator import AbstractGeometricPath

from neuroplan.service.planning.joint_limits import JointLimits

SAMPLE_DT = 0.02  # s between trajectory samples, coarser only for very long motions
MAX_SAMPLES = 2000  # per trajectory: the payload stays small whatever the path
GRID_STEP = 0.01  # rad of path between toppra's gridpoints
MAX_GRIDPOINTS = 600
LIMIT_MARGIN = 0.98
BLEND_GRIDPOINTS = 8

ta.setup_logging("WARNING")


@dataclass(frozen=True)
class Trajectory:
    t: np.ndarray  # (n,) seconds from 0
    q: np.ndarray  # (n, K)
    qd: np.ndarray  # (n, K)
    qdd: np.ndarray  # (n, K)

    @property
    def duration(self) -> float:
        return float(self.t[-1])

    def to_message(self) -> dict:
        return {
            "t": self.t.round(6).tolist(),
            "q": self.q.tolist(),
            "qd": self.qd.tolist(),
            "qdd": self.qdd.tolist(),
        }


def corner_reach(u_in, u_out, half_widths, before: float, after: float) -> float:
    """How far from a corner its blend may start: within ``half_widths`` of it along every
    joint that moves there, and within half of either segment."""
    moving = np.maximum(abs(u_in), abs(u_out))
    with np.errstate(divide="ignore", invalid="ignore"):
        reach = np.where(moving > 1e-12, half_widths / moving, np.inf)
    return float(min(np.min(reach), 0.5 * before, 0.5 * after))


def stops(waypoints: np.ndarray, half_widths: np.ndarray) -> list[int]:
    """Interior waypoints whose corner cannot be blended (a joint that may not stray turns
    there): the arm passes them at rest."""
    w = np.asarray(waypoints, dtype=float)
    seg = np.diff(w, axis=0)
    lengths = np.linalg.norm(seg, axis=1)
    units = seg / np.maximum(lengths, 1e-300)[:, None]
    out = []
    for i in range(1, len(w) - 1):
        if lengths[i - 1] < 1e-12 or lengths[i] < 1e-12 or np.allclose(units[i - 1], units[i]):
            continue
        if corner_reach(units[i - 1], units[i], half_widths, lengths[i - 1], lengths[i]) <= 0:
            out.append(i)
    return out


class BlendedPath(AbstractGeometricPath):
    """Straight segments joined by in-cell blends, parametrized by s (arc length on the
    segments; a blend spans twice its distance to the corner)."""

    def __init__(self, waypoints: np.ndarray, half_widths: np.ndarray):
        w = np.asarray(waypoints, dtype=float)
        pieces: list[tuple[str, np.ndarray, np.ndarray, np.ndarray]] = []  # kind, a, b, c
        corner_cut = np.zeros(len(w))
        seg = np.diff(w, axis=0)
        lengths = np.linalg.norm(seg, axis=1)
        units = seg / np.maximum(lengths, 1e-300)[:, None]
        for i in range(1, len(w) - 1):
            u_in, u_out = units[i - 1], units[i]
            if lengths[i - 1] < 1e-12 or lengths[i] < 1e-12 or np.allclose(u_in, u_out):
                continue
            corner_cut[i] = corner_reach(u_in, u_out, half_widths, lengths[i - 1], lengths[i])
        for i in range(len(w) - 1):
            a = w[i] + units[i] * corner_cut[i]
            b = w[i + 1] - units[i] * corner_cut[i + 1]
            pieces.append(("line", a, b, b))
            if i + 1 < len(w) - 1 and corner_cut[i + 1] > 0:
                d = corner_cut[i + 1]
                pieces.append(("blend", b, w[i + 1], w[i + 1] + units[i + 1] * d))
        self._kinds = [k for k, *_ in pieces]
        self._is_line = np.array([k == "line" for k in self._kinds])
        self._points = np.array([[a, b, c] for _, a, b, c in pieces])  # (P, 3, K)
        self._lengths = np.array(
            [
                np.linalg.norm(b - a) if k == "line" else 2 * np.linalg.norm(b - a)
                for k, a, b, _ in pieces
            ]
        )
        self._starts = np.concatenate([[0.0], np.cumsum(self._lengths)])
        self._dof = w.shape[1]

    @property
    def dof(self) -> int:
        return self._dof

    @property
    def path_interval(self) -> np.ndarray:
        return np.array([0.0, self._starts[-1]])

    def blends(self) -> list[tuple[float, float, np.ndarray]]:
        """Each corner blend: (first s, last s, the corner it rounds)."""
        return [
            (self._starts[i], self._starts[i + 1], self._points[i, 1])
            for i in np.flatnonzero(~self._is_line)
        ]

    def gridpoints(self, step: float, per_blend: int = BLEND_GRIDPOINTS) -> np.ndarray:
        """Every ``step`` along the path, every piece's ends, and ``per_blend`` points across
        each blend, where the tangent turns fastest."""
        total = self._starts[-1]
        n = int(np.clip(total / step, 50, MAX_GRIDPOINTS))
        blends = [np.linspace(s0, s1, per_blend) for s0, s1, _ in self.blends()]
        return np.unique(np.concatenate([np.linspace(0.0, total, n), self._starts, *blends]))

    def __call__(self, path_positions, order: int = 0) -> np.ndarray:
        s = np.clip(np.atleast_1d(np.asarray(path_positions, dtype=float)), 0.0, self._starts[-1])
        i = np.clip(np.searchsorted(self._starts, s, side="right") - 1, 0, len(self._kinds) - 1)
        a, b, c = (self._points[i, k] for k in range(3))  # (N, K) each
        length = self._lengths[i][:, None]
        safe = np.where(length > 0, length, 1.0)
        tau = np.where(length > 0, (s - self._starts[i])[:, None] / safe, 0.0)
        line = self._is_line[i][:, None]
        u = (b - a) / safe
        if order == 0:
            out = np.where(
                line,
                a + u * tau * length,
                (1 - tau) ** 2 * a + 2 * (1 - tau) * tau * b + tau**2 * c,
            )
        elif order == 1:
            out = np.where(line, u, (2 * (1 - tau) * (b - a) + 2 * tau * (c - b)) / safe)
        else:
            out = np.where(line, 0.0, 2 * (a - 2 * b + c) / safe**2)
        return out if np.ndim(path_positions) else out[0]


def time_parametrize(
    waypoints: np.ndarray,
    half_widths: np.ndarray,
    limits: JointLimits,
    start_velocity: np.ndarray | None = None,
) -> Trajectory:
    """The fastest trajectory along the blended path within ``limits``: at rest at the end,
    at rest at the start or moving with ``start_velocity``'s component along the path."""
    w = np.asarray(waypoints, dtype=float)
    if len(w) < 2 or np.abs(np.diff(w, axis=0)).sum() < 1e-12:
        return _at_rest(w[0])
    half_widths = np.asarray(half_widths, dtype=float)
    rest = stops(w, half_widths)
    if rest:  # timed piece by piece, each at rest at its ends
        bounds = [0, *rest, len(w) - 1]
        pieces = [
            time_parametrize(w[a : b + 1], half_widths, limits, start_velocity if a == 0 else None)
            for a, b in itertools.pairwise(bounds)
        ]
        return _joined(pieces)
    path = BlendedPath(w, half_widths)
    grid = path.gridpoints(GRID_STEP)
    sd_start = 0.0
    if start_velocity is not None:
        tangent = path(0.0, 1)
        sd_start = max(0.0, float(np.dot(start_velocity, tangent)))  # its part along the path
        sd_start = min(sd_start, float(np.min(limits.velocity / np.maximum(abs(tangent), 1e-12))))
    # toppra holds the limits at its gridpoints; between them a blend's tangent turns, and a
    # sample can pass a limit by a little. From rest, a uniform time scale brings every sample
    # under at once; from a moving start it would change the start velocity, so the whole
    # timing is planned again with tighter limits.
    margin = LIMIT_MARGIN
    for _ in range(4 if sd_start > 0 else 1):
        t, q, qd, qdd = _timed(path, grid, limits, margin, sd_start)
        over_velocity = float(np.max(np.abs(qd) / limits.velocity))
        over_acceleration = float(np.max(np.abs(qdd) / limits.acceleration))
        over = max(over_velocity, over_acceleration)
        if over <= 1.0:
            break
        margin /= over * 1.01
    else:  # still over: a uniform time scale brings every sample under (qd / c, qdd / c^2)
        c = max(1.0, over_velocity, float(np.sqrt(over_acceleration)))
        t, qd, qdd = t * c, qd / c, qdd / c**2
    q[0], q[-1] = w[0], w[-1]  # exactly at the path's ends
    return Trajectory(t, q, qd, qdd)


def _timed(path: BlendedPath, grid: np.ndarray, limits: JointLimits, margin: float, sd0: float):
    v, a = margin * limits.velocity, margin * limits.acceleration
    instance = algo.TOPPRA(
        [
            constraint.JointVelocityConstraint(np.stack([-v, v], axis=1)),
            constraint.JointAccelerationConstraint(np.stack([-a, a], axis=1)),
        ],
        path,
        gridpoints=grid,
        parametrizer="ParametrizeConstAccel",
    )
    timed = instance.compute_trajectory(sd0, 0.0)
    if timed is None:  # the start velocity cannot be braked in time: start from rest
        timed = instance.compute_trajectory(0.0, 0.0)
    assert timed is not None, "toppra found no timing along a feasible path"
    duration = float(timed.path_interval[1])
    dt = max(SAMPLE_DT, duration / (MAX_SAMPLES - 1))
    t = np.append(np.arange(0.0, duration, dt), duration)
    qd = timed(t, 1)
    qd[-1] = 0.0
    return t, timed(t), qd, timed(t, 2)


def _joined(pieces: list[Trajectory]) -> Trajectory:
    """Trajectories one after the other (each starts where the one before ends, at rest)."""
    t, q, qd, qdd = [pieces[0].t], [pieces[0].q], [pieces[0].qd], [pieces[0].qdd]
    offset = pieces[0].duration
    for p in pieces[1:]:
        t.append(p.t[1:] + offset)
        q.append(p.q[1:])
        qd.append(p.qd[1:])
        qdd.append(p.qdd[1:])
        offset += p.duration
    return Trajectory(np.concatenate(t), np.vstack(q), np.vstack(qd), np.vstack(qdd))


def _at_rest(q: np.ndarray) -> Trajectory:
    z = np.zeros((1, len(q)))
    return Trajectory(np.zeros(1), np.asarray(q, dtype=float)[None], z, z.copy())
