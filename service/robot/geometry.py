"""Rigid transforms and the collision primitives a URDF can describe."""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np


def rpy_matrix(roll: float, pitch: float, yaw: float) -> np.ndarray:
    """URDF's fixed-axis roll-pitch-yaw: R = Rz(yaw) Ry(pitch) Rx(roll)."""
    cr, sr = np.cos(roll), np.sin(roll)
    cp, sp = np.cos(pitch), np.sin(pitch)
    cy, sy = np.cos(yaw), np.sin(yaw)
    return np.array(
        [
            [cy * cp, cy * sp * sr - sy * cr, cy * sp * cr + sy * sr],
            [sy * cp, sy * sp * sr + cy * cr, sy * sp * cr - cy * sr],
            [-sp, cp * sr, cp * cr],
        ]
    )


def transform(xyz=(0.0, 0.0, 0.0), rpy=(0.0, 0.0, 0.0)) -> np.ndarray:
    T = np.eye(4)
    T[:3, :3] = rpy_matrix(*rpy)
    T[:3, 3] = xyz
    return T


def axis_rotation(axis: np.ndarray, angle: float) -> np.ndarray:
    """4x4 rotation about a unit axis through the origin (Rodrigues)."""
    x, y, z = axis
    c, s = np.cos(angle), np.sin(angle)
    C = 1.0 - c
    T = np.eye(4)
    T[:3, :3] = [
        [c + x * x * C, x * y * C - z * s, x * z * C + y * s],
        [y * x * C + z * s, c + y * y * C, y * z * C - x * s],
        [z * x * C - y * s, z * y * C + x * s, c + z * z * C],
    ]
    return T


def joint_motion(kind: str, axis: np.ndarray, value: float) -> np.ndarray:
    """The transform a joint adds at ``value``: a turn about its axis (radians) or, prismatic,
    a slide along it (metres)."""
    if kind == "prismatic":
        T = np.eye(4)
        T[:3, 3] = np.asarray(axis, dtype=float) * value
        return T
    return axis_rotation(axis, value)


def quat_matrix(quat_xyzw) -> np.ndarray:
    """Rotation matrix of a unit quaternion given x, y, z, w (ROS order)."""
    x, y, z, w = quat_xyzw
    return np.array(
        [
            [1 - 2 * (y * y + z * z), 2 * (x * y - z * w), 2 * (x * z + y * w)],
            [2 * (x * y + z * w), 1 - 2 * (x * x + z * z), 2 * (y * z - x * w)],
            [2 * (x * z - y * w), 2 * (y * z + x * w), 1 - 2 * (x * x + y * y)],
        ]
    )


@dataclass(frozen=True)
class Cylinder:
    """Along the local z axis, centred on the origin (URDF's convention)."""

    radius: float
    length: float


@dataclass(frozen=True)
class Capsule:
    """A cylinder along local z with hemispherical caps; ``length`` excludes the caps."""

    radius: float
    length: float


@dataclass(frozen=True)
class Sphere:
    radius: float


@dataclass(frozen=True)
class Box:
    size: tuple[float, float, float]


@dataclass(frozen=True)
class Mesh:
    """A mesh file (STL, OBJ, DAE...) scaled per axis; PyBullet collides with its convex hull."""

    path: str  # resolved, absolute
    scale: tuple[float, float, float] = (1.0, 1.0, 1.0)


Shape = Cylinder | Capsule | Sphere | Box | Mesh


@dataclass(frozen=True)
class Collision:
    """One collision primitive of a link, placed by ``origin`` in the link's frame."""

    link: str
    origin: np.ndarray
    shape: Shape
