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

Carried joints (moved along a path but not on the field's grid) are folded in at the middle of
the interval they sweep, and every sphere they move grows by each one's half-interval times a
bound of the sphere's distance from its axis over every configuration (the lengths of the chain
between them): cells are then conservative for the carried joints anywhere in their intervals.
"""

from __future__ import annotations

from dataclasses import dataclass, field

import numpy as np

from neuroplan.service.robot.attached import Attached
from neuroplan.service.robot.geometry import axis_rotation, joint_motion
from neuroplan.service.robot.spheres import LinkSphere, cover_collisions
from neuroplan.service.robot.urdf import Robot, RobotModelError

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
    # Spheres of links no planned joint moves (base, pedestal, ...), in the world frame: they
    # never make configurations occupied; an obstacle touching them is reported instead.
    fixed_center: np.ndarray  # (F, 3)
    fixed_radius: np.ndarray  # (F,)
    fixed_link: tuple[str, ...]  # (F,)
    # joints folded in at the middle of an interval they may sweep, with its ends (radians);
    # sphere_radius already holds what they add
    carried: dict[str, tuple[float, float]] = field(default_factory=dict)
    # objects the arm holds: their spheres are among the moving ones, named ``Attached.name``
    attached: tuple[Attached, ...] = ()

    def fixed_links_touched(self, distance) -> list[str]:
        """The fixed links an obstacle touches, given its signed distance function."""
        if not len(self.fixed_radius):
            return []
        hit = distance(self.fixed_center) <= self.fixed_radius
        return sorted({link for link, h in zip(self.fixed_link, hit, strict=True) if h})

    def holding(self, attached: tuple[Attached, ...]) -> PlanningChain:
        """The same chain holding ``attached`` instead of what it held."""
        return build_chain(
            self.robot,
            planned=list(self.planned),
            held=self.held,
            sphere_margin=self.sphere_margin,
            carried=self.carried,
            attached=attached,
        )

    @property
    def robot_links(self) -> list[str]:
        """The moving links with spheres (the held objects' are not links)."""
        held = {a.name for a in self.attached}
        return sorted({link for link in self.sphere_link if link not in held})

    @property
    def dof(self) -> int:
        return len(self.planned)

    @property
    def tip(self) -> str:
        """The link the end effector's path is drawn for: ``flange`` where the robot names
        one, else the last link the last planned joint moves."""
        links = [j.child for j in self.robot.joints if self.link_segment[j.child][0] == self.dof]
        return "flange" if "flange" in links else links[-1]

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
    carried: dict[str, tuple[float, float]] | None = None,
    attached: tuple[Attached, ...] = (),
) -> PlanningChain:
    """``carried``: joint -> (low, high), folded in at the middle, spheres grown for the rest
    (their ``held`` values are ignored); ``attached``: objects held by links a path joint
    moves."""
    planned = _planned_joints(robot, dof, planned)
    carried = {k: (float(min(v)), float(max(v))) for k, v in (carried or {}).items()}
    middles = {k: (lo + hi) / 2 for k, (lo, hi) in carried.items()}
    held_values = _held_values(robot, planned, {**(held or {}), **middles})
    frames = _segment_frames(robot, planned, held_values)
    lengths = _chain_lengths(robot, list(carried))
    seg_list, centres, radii, links = [], [], [], []
    fixed: list[tuple[str, np.ndarray, float]] = []
    for sph, link in _spheres(robot, attached, frames.link_segment, sphere_margin):
        seg, T = frames.link_segment[sph.link]
        below = lengths.get(sph.link, {})
        grow = sum(
            (below[j] + float(np.linalg.norm(sph.center))) * (hi - lo) / 2
            for j, (lo, hi) in carried.items()
            if j in below
        )
        if seg == 0:
            if grow > 0:
                raise RobotModelError(
                    f"link {sph.link!r} is moved by a carried joint but by no grid joint: "
                    "the grid joints must include the first joint of the path's joints"
                )
            fixed.append((sph.link, T[:3, :3] @ sph.center + T[:3, 3], sph.radius))
            continue
        seg_list.append(seg)
        links.append(link)
        centres.append(T[:3, :3] @ sph.center + T[:3, 3])
        radii.append(sph.radius + grow)
    order = np.argsort(seg_list, kind="stable")
    return PlanningChain(
        robot,
        tuple(planned),
        held_values,
        frames.origins,
        frames.axes,
        frames.link_segment,
        np.array(seg_list, dtype=np.int32)[order],
        np.array(centres).reshape(-1, 3)[order],
        np.array(radii)[order],
        tuple(links[i] for i in order),
        frames.lower,
        frames.upper,
        sphere_margin,
        np.array([c for _, c, _ in fixed]).reshape(-1, 3),
        np.array([r for _, _, r in fixed]),
        tuple(link for link, _, _ in fixed),
        carried,
        tuple(attached),
    )


def _spheres(robot: Robot, attached: tuple[Attached, ...], link_segment, margin: float):
    """(sphere on its link, the name it carries): the links' coverings, then the held
    objects' spheres on the links holding them."""
    out = [(sph, sph.link) for sph in cover_collisions(robot.collisions, margin)]
    for a in attached:
        if a.link not in link_segment:
            raise RobotModelError(f"{robot.name} has no link {a.link!r} to hold {a.id!r}")
        if link_segment[a.link][0] == 0:
            raise RobotModelError(
                f"link {a.link!r} is moved by none of the path's joints: what it holds cannot "
                "move, put it in the world as an obstacle"
            )
        out += [
            (LinkSphere(a.link, c, float(r) + margin), a.name)
            for c, r in zip(a.centres, a.radii, strict=True)
        ]
    return out


def _chain_lengths(robot: Robot, joints: list[str]) -> dict[str, dict[str, float]]:
    """link -> {joint: a bound of the link frame's distance from that joint's axis over every
    configuration}, for the named joints upstream of the link: the lengths of the chain's
    joint offsets between them (the axis passes through the joint's origin)."""
    out: dict[str, dict[str, float]] = {robot.root: {}}
    for joint in robot.joints:
        step = float(np.linalg.norm(joint.origin[:3, 3]))
        if joint.kind == "prismatic":
            step += max(abs(joint.lower), abs(joint.upper))
        lengths = {j: d + step for j, d in out[joint.parent].items()}
        if joint.name in joints:
            lengths[joint.name] = 0.0
        out[joint.child] = lengths
    return out


def _planned_joints(robot: Robot, dof: int | None, planned: list[str] | None) -> list[str]:
    """The planned joints (the first ``dof`` movable ones unless named), checked."""
    movable = robot.movable_joints
    if planned is None:
        k = dof if dof is not None else min(3, len(movable))
        planned = [j.name for j in movable[:k]]
    by_name = {j.name: j for j in movable}
    unknown = [p for p in planned if p not in by_name]
    if unknown:
        raise RobotModelError(
            f"joints {unknown} are not movable joints of {robot.name} "
            f"(movable: {', '.join(by_name)})"
        )
    prismatic = [p for p in planned if by_name[p].kind == "prismatic"]
    if prismatic:
        raise RobotModelError(f"joints {prismatic} are prismatic: hold them, plan revolute ones")
    return list(planned)


@dataclass(frozen=True)
class _SegmentFrames:
    """Each planned joint's frame at zero (origins, axes, limits) and, per link, the segment
    that moves it (0: none) with its pose in that segment's frame."""

    origins: np.ndarray
    axes: np.ndarray
    lower: np.ndarray
    upper: np.ndarray
    link_segment: dict[str, tuple[int, np.ndarray]]


def _segment_frames(robot: Robot, planned: list[str], held: dict[str, float]) -> _SegmentFrames:
    origins, axes, lower, upper = [], [], [], []
    link_segment: dict[str, tuple[int, np.ndarray]] = {robot.root: (0, np.eye(4))}
    segment = 0
    met: list[str] = []
    for joint in robot.joints:
        seg, T_parent = link_segment[joint.parent]
        T = T_parent @ joint.origin
        if joint.name in planned:
            if seg != segment:
                raise RobotModelError(
                    f"joint {joint.name!r} is not on the chain of {met}: the planned joints "
                    "must be one serial chain of the tree"
                )
            met.append(joint.name)
            origins.append(T)
            axes.append(joint.axis)
            lower.append(joint.lower)
            upper.append(joint.upper)
            segment += 1
            link_segment[joint.child] = (segment, np.eye(4))
        else:
            if joint.movable:
                T = T @ joint_motion(joint.kind, joint.axis, held[joint.name])
            link_segment[joint.child] = (seg, T)
    if met != list(planned):
        raise RobotModelError(f"list the planned joints from the base outwards: {met}")
    return _SegmentFrames(
        np.array(origins).reshape(len(origins), 4, 4),
        np.array(axes),
        np.array(lower),
        np.array(upper),
        link_segment,
    )


def _held_values(robot: Robot, planned, held: dict[str, float]) -> dict[str, float]:
    """Every unplanned movable joint's value: the one given (checked against its limits), else
    0 clamped into them."""
    movable = {j.name: j for j in robot.movable_joints}
    wrong = [n for n in held if n not in movable or n in planned]
    if wrong:
        raise RobotModelError(
            f"hold names {wrong}: not movable joints of {robot.name}, or planned ones"
        )
    out = {}
    for name, j in movable.items():
        if name in planned:
            continue
        if name in held:
            v = float(held[name])
            if not j.lower - 1e-9 <= v <= j.upper + 1e-9:
                raise RobotModelError(
                    f"hold {name} = {v} is outside its limits [{j.lower:g}, {j.upper:g}]"
                )
            out[name] = v
        else:
            out[name] = float(np.clip(0.0, j.lower, j.upper))
    return out
