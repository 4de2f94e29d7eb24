"""Spheres that cover a link's collision geometry, the collision model the rasterizer uses.

Covering is exact before the margin: every point of the primitive lies inside some sphere of the
set (proved per shape below and checked by sampling in the tests). The margin then adds a
clearance the planner keeps from obstacles.
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np

from neuroplan.service.robot.geometry import Box, Capsule, Collision, Cylinder, Sphere


@dataclass(frozen=True)
class LinkSphere:
    link: str
    center: np.ndarray  # in the link's frame
    radius: float


def _axis_spheres(radius: float, length: float, caps: bool) -> list[tuple[np.ndarray, float]]:
    """Centres on the z axis, spaced s apart: each sphere of radius sqrt(r^2 + (s/2)^2) contains
    the whole slab of the cylinder within s/2 of its centre, so together they cover it."""
    n = max(1, math.ceil(length / radius))
    s = length / n
    R = math.sqrt(radius**2 + (s / 2) ** 2)
    out = [(np.array([0.0, 0.0, -length / 2 + (k + 0.5) * s]), R) for k in range(n)]
    if caps:
        out += [(np.array([0.0, 0.0, z]), radius) for z in (-length / 2, length / 2)]
    return out


def _box_spheres(size: tuple[float, float, float]) -> list[tuple[np.ndarray, float]]:
    """Split the box into near-cubic sub-boxes, one circumscribed sphere each."""
    size_arr = np.asarray(size, dtype=float)
    edge = max(size_arr.min(), 1e-6)
    counts = np.maximum(1, np.ceil(size_arr / edge).astype(int))
    sub = size_arr / counts
    R = float(np.linalg.norm(sub) / 2)
    out = []
    for idx in np.ndindex(*counts):
        centre = -size_arr / 2 + (np.array(idx) + 0.5) * sub
        out.append((centre, R))
    return out


def shape_spheres(shape) -> list[tuple[np.ndarray, float]]:
    if isinstance(shape, Sphere):
        return [(np.zeros(3), shape.radius)]
    if isinstance(shape, Cylinder):
        return _axis_spheres(shape.radius, shape.length, caps=False)
    if isinstance(shape, Capsule):
        return _axis_spheres(shape.radius, shape.length, caps=True)
    if isinstance(shape, Box):
        return _box_spheres(shape.size)
    raise TypeError(f"no sphere covering for {shape!r}")


def cover_collisions(collisions: list[Collision], margin: float) -> list[LinkSphere]:
    """Spheres covering every collision primitive, each grown by ``margin`` metres."""
    if margin < 0:
        raise ValueError("margin must be >= 0")
    spheres = []
    for col in collisions:
        for centre, radius in shape_spheres(col.shape):
            c = col.origin[:3, :3] @ centre + col.origin[:3, 3]
            spheres.append(LinkSphere(col.link, c, radius + margin))
    return spheres
