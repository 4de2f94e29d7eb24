"""Distances between the arm's own links on the URDF's collision geometry (PyBullet).

The covering spheres are conservative by construction, and between two links of the wrist they
are far too conservative: a Panda's or an iiwa's spheres see the wrist touch the forearm in
configurations where the meshes stand centimetres apart. So wherever one configuration decides
(an exact start or goal, a step of a certified join, a pair whose relative pose the grid joints
do not change), the arm's own pairs are measured on the same geometry the oracle checks, and the
spheres are kept only as the cheap lower bound that spares most of the queries.
"""

from __future__ import annotations

import os
import tempfile
from collections.abc import Sequence

import numpy as np

from neuroplan.service.robot.urdf import Robot

# metres taken off every distance PyBullet reports: its convex solver's own tolerance
TOLERANCE = 1e-3


def load_body(pb, client: int, robot: Robot) -> int:
    """The robot as a fixed-base PyBullet body: from its file where it has one (so meshes
    resolve beside it), else from its URDF text through a temporary file."""
    if robot.path is not None:
        return pb.loadURDF(robot.path, useFixedBase=True, physicsClientId=client)
    fd, path = tempfile.mkstemp(suffix=".urdf")
    with os.fdopen(fd, "w") as f:
        f.write(robot.urdf)
    try:
        return pb.loadURDF(path, useFixedBase=True, physicsClientId=client)
    finally:
        os.unlink(path)


class LinkDistances:
    """One PyBullet client holding the robot; ``between`` measures link pairs in one of its
    configurations (every movable joint, in ``robot.movable_joints`` order)."""

    def __init__(self, robot: Robot):
        import pybullet as pb

        self._pb = pb
        self.robot = robot
        self.client = pb.connect(pb.DIRECT)
        self.body = load_body(pb, self.client, robot)
        self.link_index = {robot.root: -1}
        joint_index = {}
        for i in range(pb.getNumJoints(self.body, physicsClientId=self.client)):
            info = pb.getJointInfo(self.body, i, physicsClientId=self.client)
            self.link_index[info[12].decode()] = i
            joint_index[info[1].decode()] = i
        self._movable = [joint_index[j.name] for j in robot.movable_joints]
        self._at: np.ndarray | None = None

    def has(self, link: str) -> bool:
        return link in self.link_index

    def between(
        self, full_q: np.ndarray, pairs: Sequence[tuple[str, str]], cap: float
    ) -> np.ndarray:
        """(len(pairs),) each pair's distance at ``full_q`` less ``TOLERANCE`` (negative: the
        links may touch), ``cap`` less it when they are farther apart than ``cap`` (PyBullet
        reports nothing beyond it: with ``cap`` 0 only contacts count)."""
        pb = self._pb
        full_q = np.asarray(full_q, dtype=float)
        if self._at is None or not np.array_equal(self._at, full_q):
            for j, v in zip(self._movable, full_q, strict=True):
                pb.resetJointState(self.body, j, float(v), physicsClientId=self.client)
            self._at = full_q.copy()
        out = np.empty(len(pairs))
        for k, (a, b) in enumerate(pairs):
            pts = pb.getClosestPoints(
                self.body,
                self.body,
                cap,
                self.link_index[a],
                self.link_index[b],
                physicsClientId=self.client,
            )
            out[k] = min((p[8] for p in pts), default=cap) - TOLERANCE
        return out

    def close(self) -> None:
        if self.client is not None:
            self._pb.disconnect(self.client)
            self.client = None
