"""The robot reduced to what the configuration-space kernels need.

Only the K planned joints stay free; every other joint is folded, at its held value, into a fixed
transform. The result is one rigid "segment" per planned joint, plus segment 0 fixed to the world,
and spheres attached to segments.

What makes the cells conservative (docs/design.md, configuration space): moving from q to q'
one joint at a time, first joint first, each move turns a point about joint j's axis while the
joints after j still have their values at q, and the point's distance from that axis depends
only on those later joints. So |p(q') - p(q)| <= sum_j r_j(q) |q'_j - q_j|, with r_j(q) the
distance from joint j's axis *at q* (``axis_distances``): a bound taken at the cell, not over
every configuration.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from neuroplan.service.robot.geometry import axis_rotation
from neuroplan.service.robot.spheres import cover_collisions
from neuroplan.service.robot.urdf import Robot

DEFAULT_SPHERE_MARGIN = 0.01  # metres of clearance the planner keeps


@dataclass(frozen=True)
class PlanningChain:
    robot: Robot
    planned: tuple[str, ...]
    held: dict[str, float]
    origins: np.ndarray  # (K, 4, 4): segment j-1 frame -> joint j frame, before its rotation
    axes: np.ndarray  # (K, 3) joint axes in their own frames
    link_segment: dict[str, tuple[int, np.ndarray]]  # link -> (segment, pose in segment frame)
    sphere_segment: np.ndarray  # (S,) int, sorted ascending
    sphere_center: np.ndarray  # (S, 3) in the segment frame
    sphere_radius: np.ndarray  # (S,)
    sphere_link: tuple[str, ...]  # (S,) the link each sphere covers
    lower: np.ndarray  # (K,) radians
    upper: np.ndarray
    sphere_margin: float  # metres every sphere was grown by beyond the link's geometry

    @property
    def dof(self) -> int:
        return len(self.planned)

    def segment_frames(self, q: np.ndarray) -> np.ndarray:
        """(K+1, 4, 4) world poses of the segments for planned joint values q."""
        frames = np.empty((self.dof + 1, 4, 4))
        frames[0] = np.eye(4)
        for j in range(self.dof):
            frames[j + 1] = frames[j] @ self.origins[j] @ axis_rotation(self.axes[j], q[j])
        return frames

    def sphere_centers(self, q: np.ndarray) -> np.ndarray:
        """(S, 3) world centres of the collision spheres."""
        frames = self.segment_frames(np.asarray(q, dtype=float))
        F = frames[self.sphere_segment]
        return np.einsum("sij,sj->si", F[:, :3, :3], self.sphere_center) + F[:, :3, 3]

    def axis_distances(self, q: np.ndarray) -> np.ndarray:
        """(S, K): each sphere centre's distance from each planned joint's axis at q; 0 where
        the joint does not move the sphere."""
        frames = self.segment_frames(np.asarray(q, dtype=float))
        F = frames[self.sphere_segment]
        centres = np.einsum("sij,sj->si", F[:, :3, :3], self.sphere_center) + F[:, :3, 3]
        out = np.zeros((len(centres), self.dof))
        for j in range(self.dof):
            point, axis = frames[j + 1][:3, 3], frames[j + 1][:3, :3] @ self.axes[j]
            rel = centres - point
            dist = np.linalg.norm(rel - np.outer(rel @ axis, axis), axis=1)
            out[:, j] = np.where(self.sphere_segment > j, dist, 0.0)
        return out

    def full_configuration(self, q: np.ndarray) -> np.ndarray:
        """Values of all the robot's movable joints: q for the planned ones, held values else."""
        values = dict(self.held)
        values.update(zip(self.planned, np.asarray(q, dtype=float), strict=True))
        return np.array([values[j.name] for j in self.robot.movable_joints])

    def link_frames(self, q: np.ndarray) -> dict[str, np.ndarray]:
        return self.robot.link_frames(self.full_configuration(q))


def build_chain(
    robot: Robot,
    dof: int | None = None,
    planned: list[str] | None = None,
    held: dict[str, float] | None = None,
    sphere_margin: float = DEFAULT_SPHERE_MARGIN,
) -> PlanningChain:
    movable = robot.movable_joints
    if planned is None:
        k = dof if dof is not None else min(3, len(movable))
        planned = [j.name for j in movable[:k]]
    names = [j.name for j in movable]
    unknown = [p for p in planned if p not in names]
    if unknown:
        raise ValueError(f"planned joints {unknown} are not movable joints of {robot.name}")
    held_values = {n: 0.0 for n in names if n not in planned}
    held_values.update(held or {})

    origins, axes, lower, upper = [], [], [], []
    link_segment: dict[str, tuple[int, np.ndarray]] = {robot.root: (0, np.eye(4))}
    segment = 0
    for joint in robot.joints:
        seg, T_parent = link_segment[joint.parent]
        T = T_parent @ joint.origin
        if joint.name in planned:
            if seg != segment:
                raise ValueError("planned joints must be in chain order")
            origins.append(T)
            axes.append(joint.axis)
            lower.append(joint.lower)
            upper.append(joint.upper)
            segment += 1
            link_segment[joint.child] = (segment, np.eye(4))
        else:
            if joint.movable:
                T = T @ axis_rotation(joint.axis, held_values[joint.name])
            link_segment[joint.child] = (seg, T)
    K = len(origins)
    origins_arr = np.array(origins).reshape(K, 4, 4)

    seg_list, centres, radii, links = [], [], [], []
    for sph in cover_collisions(robot.collisions, sphere_margin):
        seg, T = link_segment[sph.link]
        seg_list.append(seg)
        links.append(sph.link)
        centres.append(T[:3, :3] @ sph.center + T[:3, 3])
        radii.append(sph.radius)
    order = np.argsort(seg_list, kind="stable")
    seg_arr = np.array(seg_list, dtype=np.int32)[order]
    centre_arr = np.array(centres).reshape(-1, 3)[order]
    radius_arr = np.array(radii)[order]
    return PlanningChain(
        robot,
        tuple(planned),
        held_values,
        origins_arr,
        np.array(axes),
        link_segment,
        seg_arr,
        centre_arr,
        radius_arr,
        tuple(links[i] for i in order),
        np.array(lower),
        np.array(upper),
        sphere_margin,
    )
