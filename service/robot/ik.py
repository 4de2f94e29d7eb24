"""Inverse kinematics over the path's joints: every configuration that puts a link at a pose.

PyBullet's solver (damped least squares in C++, with its null-space variant keeping the joints
inside their limits), already a dependency, run from many seeds. PyBullet moves every movable
joint of the body it is given, so it is given the URDF with every joint the path does not move
fixed at its held value (geometry stripped: IK needs none), and it moves exactly the path's
joints. Each answer is kept only when our own forward kinematics puts the link within the
tolerance and the joints within their limits; answers within ``SAME`` radians of each other
are one solution. ``benchmarks/bench_ik.py`` measures speed and success per robot.
"""

from __future__ import annotations

import math
import os
import tempfile
import xml.etree.ElementTree as ET
from dataclasses import dataclass

import numpy as np

from neuroplan.service.robot.chain import PlanningChain
from neuroplan.service.robot.geometry import joint_motion, quat_matrix

SEEDS = 32  # random starts of the solver per pose
ITERATIONS = 200  # the solver's own iterations per start
SAME = 0.1  # radians (largest joint difference) within which two answers are one solution
DEFAULT_POSITION_TOL = 0.005  # metres
DEFAULT_ANGLE_TOL = 0.05  # radians


@dataclass(frozen=True)
class PoseTarget:
    """Where ``link`` must be: its frame's origin at ``position`` (metres, world frame) and,
    with ``quat`` (x, y, z, w), its orientation too, within the tolerances."""

    link: str
    position: np.ndarray
    quat: np.ndarray | None = None
    position_tol: float = DEFAULT_POSITION_TOL
    angle_tol: float = DEFAULT_ANGLE_TOL

    def error(self, frame: np.ndarray) -> tuple[float, float]:
        """(metres, radians) between a link frame and the target (0 radians without quat)."""
        dp = float(np.linalg.norm(frame[:3, 3] - self.position))
        if self.quat is None:
            return dp, 0.0
        R = quat_matrix(self.quat).T @ frame[:3, :3]
        return dp, float(math.acos(float(np.clip((np.trace(R) - 1) / 2, -1.0, 1.0))))

    def met(self, frame: np.ndarray) -> bool:
        dp, da = self.error(frame)
        return dp <= self.position_tol and da <= self.angle_tol


class InverseKinematics:
    """Solutions over ``chain``'s joints (``chain.planned``) for pose targets; one PyBullet
    client per instance."""

    def __init__(self, chain: PlanningChain, seeds: int = SEEDS, rng_seed: int = 0):
        import pybullet as pb

        self.chain, self.seeds = chain, seeds
        self.rng = np.random.default_rng(rng_seed)
        self.client = pb.connect(pb.DIRECT)
        fd, path = tempfile.mkstemp(suffix=".urdf")
        with os.fdopen(fd, "w") as f:
            f.write(_path_joints_only(chain))
        try:
            self.body = pb.loadURDF(path, useFixedBase=True, physicsClientId=self.client)
        finally:
            os.unlink(path)
        self.joint_index, self.link_index = {}, {}
        for i in range(pb.getNumJoints(self.body, physicsClientId=self.client)):
            info = pb.getJointInfo(self.body, i, physicsClientId=self.client)
            self.link_index[info[12].decode()] = i
            if info[2] != pb.JOINT_FIXED:
                self.joint_index[info[1].decode()] = i
        order = sorted(self.joint_index, key=lambda name: self.joint_index[name])  # answers
        self._from_answer = np.array([order.index(name) for name in chain.planned])

    def close(self) -> None:
        import pybullet as pb

        if self.client is not None:
            pb.disconnect(self.client)
            self.client = None

    def _answers(self, link: int, target: PoseTarget, seed: np.ndarray) -> list[np.ndarray]:
        """PyBullet's answers from one seed, over the path's joints: its plain solver (exact
        where it converges), and its null-space solver (which keeps the joints near the seed
        and inside their limits, less exactly) polished by the plain one."""
        c = self.chain
        limits = {
            "lowerLimits": c.lower.tolist(),
            "upperLimits": c.upper.tolist(),
            "jointRanges": (c.upper - c.lower).tolist(),
            "restPoses": list(seed),
        }
        plain = self._solve(link, target, seed)
        near_seed = self._solve(link, target, self._solve(link, target, seed, limits))
        return [plain, near_seed]

    def _solve(self, link: int, target: PoseTarget, start: np.ndarray, limits=None) -> np.ndarray:
        """One run of PyBullet's solver from ``start`` (null-space with ``limits``)."""
        import pybullet as pb

        self._set(start)
        answer = pb.calculateInverseKinematics(
            self.body,
            link,
            list(target.position),
            **({} if target.quat is None else {"targetOrientation": list(target.quat)}),
            **(limits or {}),
            maxNumIterations=ITERATIONS,
            residualThreshold=1e-8,
            physicsClientId=self.client,
        )
        return np.asarray(answer, dtype=float)[self._from_answer]

    def _set(self, q: np.ndarray) -> None:
        import pybullet as pb

        for name, v in zip(self.chain.planned, q, strict=True):
            pb.resetJointState(
                self.body, self.joint_index[name], float(v), physicsClientId=self.client
            )

    def solve(self, target: PoseTarget) -> list[np.ndarray]:
        """Every distinct solution found, the one nearest the joints' middles first; empty
        when none meets the target within the limits. ValueError for a link no path joint
        moves."""
        c = self.chain
        if target.link not in c.link_segment or c.link_segment[target.link][0] == 0:
            moved = sorted(k for k, (seg, _) in c.link_segment.items() if seg > 0)
            raise ValueError(
                f"link {target.link!r} is not moved by the path's joints (links they move: "
                f"{', '.join(moved)})"
            )
        link = self.link_index[target.link]
        lower, upper = c.lower, c.upper
        found: list[np.ndarray] = []
        middle = (lower + upper) / 2
        seeds = [middle, *self.rng.uniform(lower, upper, (self.seeds - 1, c.dof))]
        for seed in seeds:
            for answer in self._answers(link, target, seed):
                q = _into_limits(answer, lower, upper)
                if q is None or not target.met(c.link_frames(q)[target.link]):
                    continue
                if all(np.max(np.abs(q - s)) > SAME for s in found):
                    found.append(q)
        return sorted(found, key=lambda q: float(np.linalg.norm((q - middle) / (upper - lower))))


def _into_limits(q: np.ndarray, lower: np.ndarray, upper: np.ndarray) -> np.ndarray | None:
    """q with each angle outside its limits turned by a whole turn into them, where that
    lands inside; None when a joint cannot be."""
    q = q.copy()
    for turn in (2 * math.pi, -2 * math.pi):
        q = np.where(
            (q < lower - 1e-9) & (q + turn <= upper + 1e-9) & (q + turn >= lower - 1e-9),
            q + turn,
            q,
        )
        q = np.where(
            (q > upper + 1e-9) & (q - turn >= lower - 1e-9) & (q - turn <= upper + 1e-9),
            q - turn,
            q,
        )
    if np.any(q < lower - 1e-9) or np.any(q > upper + 1e-9):
        return None
    return np.clip(q, lower, upper)


def _path_joints_only(chain: PlanningChain) -> str:
    """The URDF with every movable joint the path does not move fixed at its held value, and
    no geometry."""
    root = ET.fromstring(chain.robot.urdf)
    for link in root.iter("link"):
        for tag in ("visual", "collision"):
            for el in link.findall(tag):
                link.remove(el)
    for joint in root.iter("joint"):
        name = joint.get("name")
        if name not in chain.held:
            continue
        model = next(j for j in chain.robot.joints if j.name == name)
        T = model.origin @ joint_motion(model.kind, model.axis, chain.held[name])
        joint.set("type", "fixed")
        origin = joint.find("origin")
        if origin is None:
            origin = ET.SubElement(joint, "origin")
        origin.set("xyz", " ".join(f"{v:.12g}" for v in T[:3, 3]))
        origin.set("rpy", " ".join(f"{v:.12g}" for v in _rpy(T[:3, :3])))
    return ET.tostring(root, encoding="unicode")


def _rpy(R: np.ndarray) -> tuple[float, float, float]:
    """URDF's roll, pitch, yaw (fixed axes x, y, z) of a rotation matrix."""
    from scipy.spatial.transform import Rotation

    roll, pitch, yaw = Rotation.from_matrix(R).as_euler("xyz")
    return float(roll), float(pitch), float(yaw)
