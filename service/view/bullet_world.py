"""A PyBullet world mirroring the robot (its URDF geometry, not our spheres) and the obstacles.

It is the independent collision oracle: the tests check our conservative occupancy against it,
and playback uses it as a safety monitor.
"""

from __future__ import annotations

import itertools

import numpy as np
import pybullet as pb

from neuroplan.service.cspace.obstacles import Obstacle, parse_obstacle
from neuroplan.service.robot.attached import ATTACHED_PREFIX, Attached
from neuroplan.service.robot.chain import PlanningChain
from neuroplan.service.robot.link_distance import load_body
from neuroplan.service.robot.self_collision import SelfPairs

PLANE_EXTENT = 50.0  # metres: a half-space is a box this deep behind its plane
OBSTACLE_RGBA = (0.85, 0.25, 0.25, 0.6)
HELD_RGBA = (0.95, 0.7, 0.2, 1.0)


class BulletWorld:
    """``allowed_contacts`` (obstacle id -> links) and the links no planned joint moves are the
    contacts that do not count, as they do not for the planner."""

    def __init__(
        self,
        chain: PlanningChain,
        allowed_contacts: dict[str, list[str]] | None = None,
        own: SelfPairs | None = None,
    ):
        """``own``: the arm's link pairs checked against each other (contacts of the arm with
        itself then count as the obstacle ``self``)."""
        self.chain = chain
        self.client = pb.connect(pb.DIRECT)
        self.robot = load_body(pb, self.client, chain.robot)
        names = [
            pb.getJointInfo(self.robot, i, physicsClientId=self.client)[1].decode()
            for i in range(pb.getNumJoints(self.robot, physicsClientId=self.client))
        ]
        self.joint_index = {n: i for i, n in enumerate(names)}
        self.movable = [self.joint_index[j.name] for j in chain.robot.movable_joints]
        self.bodies: dict[str, list[int]] = {}
        # held objects: id -> (link, [(body, position and orientation in the link's frame)])
        self.held: dict[str, Attached] = {}
        # per held object, its bodies with their position and orientation in its link's frame
        self.held_bodies: dict[str, list[tuple[int, tuple, tuple]]] = {}
        self.link_index = link_index = {chain.robot.root: -1}
        for j in chain.robot.joints:
            link_index[j.child] = self.joint_index[j.name]
        self.fixed_links = {link_index[name] for name in chain.fixed_link}
        self.own_pairs = [
            (link_index[a], link_index[b])
            for a, b in (own.real if own is not None else ())
            if a in link_index and b in link_index
        ]
        self.allowed = {
            oid: {link_index[name] for name in links if name in link_index}
            for oid, links in (allowed_contacts or {}).items()
        }

    def close(self) -> None:
        if self.client is not None:
            pb.disconnect(self.client)
            self.client = None

    def __enter__(self):
        return self

    def __exit__(self, *exc):
        self.close()

    def _body(self, shape: int, position, orientation=(0, 0, 0, 1), rgba=None, **kw) -> int:
        col = pb.createCollisionShape(shape, physicsClientId=self.client, **kw)
        vis_kw = dict(kw)
        if "height" in vis_kw:  # collision capsules say height, visual ones length
            vis_kw["length"] = vis_kw.pop("height")
        vis = pb.createVisualShape(
            shape, rgbaColor=rgba or OBSTACLE_RGBA, physicsClientId=self.client, **vis_kw
        )
        return pb.createMultiBody(
            0, col, vis, list(position), list(orientation), physicsClientId=self.client
        )

    def put(self, obstacle_id: str, obstacle: Obstacle | dict) -> None:
        if not isinstance(obstacle, Obstacle):
            obstacle = parse_obstacle(obstacle)
        self.remove(obstacle_id)
        self.bodies[obstacle_id] = self._bodies(obstacle)

    def _bodies(self, obstacle: Obstacle) -> list[int]:
        m = obstacle.message
        bodies = []
        if m["shape"] == "box":
            bodies.append(
                self._body(pb.GEOM_BOX, m["center"], m["quat"], halfExtents=m["half_extents"])
            )
        elif m["shape"] == "sphere":
            bodies.append(self._body(pb.GEOM_SPHERE, m["center"], radius=m["radius"]))
        elif m["shape"] == "points":
            bodies += [self._body(pb.GEOM_SPHERE, p, radius=m["radius"]) for p in m["points"]]
        elif m["shape"] == "voxels":
            half = [m["resolution"] / 2] * 3
            bodies += [
                self._body(pb.GEOM_BOX, c, halfExtents=half) for c in obstacle.primitives[:, 1:4]
            ]
        elif m["shape"] == "capsule":
            p0, p1 = np.array(m["p0"]), np.array(m["p1"])
            axis = p1 - p0
            length = float(np.linalg.norm(axis))
            if length < 1e-9:
                bodies.append(self._body(pb.GEOM_SPHERE, p0, radius=m["radius"]))
            else:
                quat = _quat_from_z(axis / length)
                bodies.append(
                    self._body(
                        pb.GEOM_CAPSULE, (p0 + p1) / 2, quat, radius=m["radius"], height=length
                    )
                )
        elif m["shape"] == "plane":
            n = np.array(m["normal"])
            centre = np.array(m["point"]) - n * PLANE_EXTENT
            bodies.append(
                self._body(
                    pb.GEOM_BOX,
                    centre,
                    _quat_from_z(n),
                    rgba=(0.78, 0.82, 0.9, 1.0),
                    halfExtents=[PLANE_EXTENT] * 3,
                )
            )
        return bodies

    def remove(self, obstacle_id: str) -> None:
        for b in self.bodies.pop(obstacle_id, []):
            pb.removeBody(b, physicsClientId=self.client)

    def attach(self, held: Attached) -> None:
        """The arm holds ``held`` (its geometry in its link's frame): it follows the link,
        and its contacts with the world and with the links that move relative to it count."""
        self.detach(held.id)
        bodies = []
        for b in self._bodies(parse_obstacle(held.message, max_points=len(held.radii))):
            pb.changeVisualShape(b, -1, rgbaColor=HELD_RGBA, physicsClientId=self.client)
            pos, orn = pb.getBasePositionAndOrientation(b, physicsClientId=self.client)
            bodies.append((b, pos, orn))
        self.held[held.id], self.held_bodies[held.id] = held, bodies

    def detach(self, object_id: str) -> None:
        self.held.pop(object_id, None)
        for b, _, _ in self.held_bodies.pop(object_id, []):
            pb.removeBody(b, physicsClientId=self.client)

    def set_configuration(self, q: np.ndarray) -> None:
        full = self.chain.full_configuration(q)
        for idx, v in zip(self.movable, full, strict=True):
            pb.resetJointState(self.robot, idx, float(v), physicsClientId=self.client)
        for oid, held in self.held.items():
            at = self.link_pose(held.link)
            for b, pos, orn in self.held_bodies[oid]:
                pose = pb.multiplyTransforms(*at, pos, orn)
                pb.resetBasePositionAndOrientation(b, *pose, physicsClientId=self.client)

    def link_pose(self, link: str) -> tuple:
        """World position and quaternion (x, y, z, w) of one link's frame, as PyBullet has it."""
        i = self.link_index[link]
        if i < 0:
            return pb.getBasePositionAndOrientation(self.robot, physicsClientId=self.client)
        st = pb.getLinkState(
            self.robot, i, computeForwardKinematics=True, physicsClientId=self.client
        )
        return st[4], st[5]

    def link_poses(self) -> dict[str, tuple[np.ndarray, np.ndarray]]:
        """World position and quaternion (x, y, z, w) of each link's frame."""
        out = {}
        base = pb.getBasePositionAndOrientation(self.robot, physicsClientId=self.client)
        out[self.chain.robot.root] = (np.array(base[0]), np.array(base[1]))
        for name, i in self.joint_index.items():
            st = pb.getLinkState(
                self.robot, i, computeForwardKinematics=True, physicsClientId=self.client
            )
            child = next(j.child for j in self.chain.robot.joints if j.name == name)
            out[child] = (np.array(st[4]), np.array(st[5]))
        return out

    def contacts(self, q: np.ndarray) -> list[tuple[str, float]]:
        """(obstacle id, penetration depth) for every obstacle the arm touches at q."""
        self.set_configuration(q)
        hits = []
        for oid, bodies in self.bodies.items():
            for b in bodies:
                pts = pb.getClosestPoints(self.robot, b, 0.0, physicsClientId=self.client)
                ignored = self.fixed_links | self.allowed.get(oid, set())
                depth = min((p[8] for p in pts if p[8] < 0 and p[3] not in ignored), default=None)
                if depth is not None:
                    hits.append((oid, float(depth)))
                    break
        depth = self._own_depth()
        if depth is not None:
            hits.append(("self", depth))
        return hits + self._held_contacts()

    def _held_contacts(self) -> list[tuple[str, float]]:
        """(``attached/<id>``, depth) for each held object touching an obstacle, or a link
        that moves relative to it (on another segment of the chain) other than its own and
        those it may touch."""
        hits = []
        for oid, held in self.held.items():
            mine = self.chain.link_segment[held.link][0]
            rigid = {
                self.link_index[name]
                for name, (seg, _) in self.chain.link_segment.items()
                if seg == mine and name in self.link_index
            }
            allowed = rigid | {self.link_index[name] for name in held.allowed}
            depths = []
            for b, _, _ in self.held_bodies[oid]:
                pts = pb.getClosestPoints(b, self.robot, 0.0, physicsClientId=self.client)
                depths += [p[8] for p in pts if p[8] < 0 and p[4] not in allowed]
                for other in (x for xs in self.bodies.values() for x in xs):
                    pts = pb.getClosestPoints(b, other, 0.0, physicsClientId=self.client)
                    depths += [p[8] for p in pts if p[8] < 0]
            if depths:
                hits.append((ATTACHED_PREFIX + oid, float(min(depths))))
        return hits

    def in_self_contact(self) -> bool:
        """Whether the arm, as it stands, touches itself in a checked pair."""
        return self._own_depth() is not None

    def _own_depth(self) -> float | None:
        """The deepest contact of the arm with itself among the checked pairs, or None."""
        deepest = None
        for a, b in self.own_pairs:
            pts = pb.getClosestPoints(
                self.robot, self.robot, 0.0, a, b, physicsClientId=self.client
            )
            depth = min((p[8] for p in pts if p[8] < 0), default=None)
            if depth is not None and (deepest is None or depth < deepest):
                deepest = float(depth)
        return deepest

    def in_collision(self, q: np.ndarray) -> bool:
        return bool(self.contacts(q))

    def render(
        self,
        q: np.ndarray,
        width: int = 320,
        height: int = 240,
        eye=(1.6, 1.2, 1.3),
        target=(0.0, 0.05, 0.6),
    ) -> np.ndarray:
        """An RGB image of the arm at q (PyBullet's CPU renderer, no display needed)."""
        self.set_configuration(q)
        view = pb.computeViewMatrix(eye, target, (0, 0, 1), physicsClientId=self.client)
        proj = pb.computeProjectionMatrixFOV(
            50, width / height, 0.05, 20, physicsClientId=self.client
        )
        _, _, rgba, _, _ = pb.getCameraImage(
            width, height, view, proj, renderer=pb.ER_TINY_RENDERER, physicsClientId=self.client
        )
        return np.asarray(rgba, dtype=np.uint8).reshape(height, width, 4)[:, :, :3]

    def path_contacts(self, waypoints: np.ndarray, step: float = 0.01) -> int:
        """Configurations in contact along the polyline, sampled every ``step`` radians."""
        hits = 0
        for a, b in itertools.pairwise(np.asarray(waypoints, dtype=float)):
            n = max(2, int(np.ceil(np.linalg.norm(b - a) / step)) + 1)
            hits += sum(self.in_collision(a + (b - a) * t) for t in np.linspace(0, 1, n))
        return hits


def _quat_from_z(z: np.ndarray) -> tuple[float, float, float, float]:
    """A quaternion (x, y, z, w) rotating the z axis onto the unit vector z."""
    z = np.asarray(z, dtype=float)
    ref = np.array([0.0, 0.0, 1.0])
    v = np.cross(ref, z)
    c = float(ref @ z)
    if np.linalg.norm(v) < 1e-12:
        return (0.0, 0.0, 0.0, 1.0) if c > 0 else (1.0, 0.0, 0.0, 0.0)
    q = np.array([v[0], v[1], v[2], 1.0 + c])
    q /= np.linalg.norm(q)
    return (float(q[0]), float(q[1]), float(q[2]), float(q[3]))
