"""Read-only pictures of the planner: what the ``world``, ``config`` and ``cspace`` queries
answer, and what ``--state-dir`` keeps across a crash."""

from __future__ import annotations

import logging
import time
from typing import TYPE_CHECKING, Any

from neuroplan.clients import protocol as proto
from neuroplan.service.cspace.held import parse_attached
from neuroplan.service.cspace.obstacles import parse_obstacle
from neuroplan.service.planning.errors import PlanningError
from neuroplan.service.robot.urdf import RobotModelError
from neuroplan.service.runtime import messages

if TYPE_CHECKING:
    from neuroplan.service.planning.planner import Planner
    from neuroplan.service.runtime.core import ServiceCore

log = logging.getLogger(__name__)


def world(p: Planner) -> messages.World:
    return messages.World(
        world_version=p.world_version,
        obstacles={k: o.to_message() for k, o in p.cspace.obstacles.items()},
        attached={k: a.to_message() for k, a in p.attached.items()},
    )


def config(p: Planner, robot_id: str) -> messages.Config:
    return messages.Config(
        robot=robot_id,
        protocol=proto.PROTOCOL_VERSION,
        urdf=p.chain.robot.urdf,
        joints=list(p.chain.planned),
        grid_joints=list(p.carried.grid_joints),
        hold=dict(p.chain.held),
        lower=p.lower.tolist(),
        upper=p.upper.tolist(),
        cells=list(p.grid.cells),
        params={**p.params.__dict__},
        joint_limits=p.joint_limits.to_message(),
        sphere_margin=p.chain.sphere_margin,
        min_clearance=p.ends.min_clearance,
    )


def cspace(p: Planner) -> messages.CSpace:
    return messages.CSpace(
        shape=list(p.grid.cells),
        world_version=p.world_version,
        occupied=proto.pack_occupancy(p.occupied),
    )


def persistent_state(core: ServiceCore) -> dict[str, Any]:
    """What must survive a crash: the world with its version, and the goal (the arm's state is
    live data and is not kept)."""
    goal = core.live_goal
    return {
        **messages.as_dict(world(core.planner)),
        "goal": None if goal is None else [float(v) for v in goal],
        "goal_pose": core.plans.live_goal_pose,  # a pose goal's request, solved again
        "goal_id": core.goal_id,
    }


def persistent_key(core: ServiceCore) -> tuple:
    """Changes exactly when ``persistent_state`` does, and costs nothing to compute."""
    goal = core.live_goal
    return (core.planner.world_version, None if goal is None else tuple(goal), core.goal_id)


def restore(core: ServiceCore, saved: dict[str, Any]) -> None:
    """Back to a saved state; versions continue from the saved one."""
    p = core.planner
    try:  # first: holding rasterizes the world again, restoring it sets its version
        p.hold(tuple(parse_attached(k, a) for k, a in saved.get("attached", {}).items()))
    except (RobotModelError, PlanningError) as exc:  # another robot or joints this time
        log.warning("saved attached objects not restored: %s", exc)
    obstacles = saved["obstacles"].items()
    p.set_world({k: parse_obstacle(o, core.limits.max_points) for k, o in obstacles})
    p.world_version = int(saved["world_version"])  # continuing from the saved one
    if saved.get("goal") is not None:
        try:
            pose = saved.get("goal_pose")
            p.set_goal(saved["goal"] if pose is None else core.poses.solutions(pose))
            core.goal_id = saved.get("goal_id")
        except PlanningError as exc:  # e.g. another grid in the config this time
            log.warning("saved goal not restored: %s", exc)
    core.world_changed("restored state", time.perf_counter())
