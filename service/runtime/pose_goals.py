"""Pose goals to the planner's goals: every configuration of the path's joints that puts the
link at the pose (``robot.ik``), all of them the field's targets together."""

from __future__ import annotations

import numpy as np

from neuroplan.service.planning.errors import NoSolution
from neuroplan.service.planning.goal import PoseSolutions
from neuroplan.service.planning.planner import Planner
from neuroplan.service.robot.ik import InverseKinematics, PoseTarget


class PoseGoals:
    """Inverse kinematics for one planner's joints, started on the first pose asked for."""

    def __init__(self, planner: Planner):
        self.planner = planner
        self._ik: InverseKinematics | None = None

    def close(self) -> None:
        if self._ik is not None:
            self._ik.close()
            self._ik = None

    def solutions(self, request: dict) -> PoseSolutions:
        """The request's solutions; NoSolution naming the pose when no configuration within
        the joint limits reaches it, or the link is not one the path's joints move."""
        pose, tol = request["pose"], request["tolerance"]
        quat = pose.get("quat")
        target = PoseTarget(
            pose["link"],
            np.array(pose["position"]),
            None if quat is None else np.array(quat),
            tol["position"],
            tol["angle"],
        )
        if self._ik is None:
            self._ik = InverseKinematics(self.planner.chain)
        try:
            found = self._ik.solve(target)
        except ValueError as exc:
            raise NoSolution(f"goal.pose: {exc}") from None
        if not found:
            what = "position" if quat is None else "position and orientation"
            within = f"{tol['position'] * 1e3:g} mm" + (
                "" if quat is None else f", {tol['angle']:g} rad"
            )
            joints = ", ".join(self.planner.chain.planned)
            raise NoSolution(
                f"goal.pose: no configuration of the joints {joints} within their limits puts "
                f"{pose['link']} at the {what} asked for (within {within})"
            )
        return PoseSolutions(tuple(found), request)
