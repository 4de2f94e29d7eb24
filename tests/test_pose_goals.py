"""Goals as poses: inverse kinematics checked against PyBullet's forward kinematics, every
solution a target of the field at once, and a pose that cannot be reached refused with why."""

from __future__ import annotations

import numpy as np
import pybullet_data
import pytest
from scipy.spatial.transform import Rotation

from neuroplan.service.robot.chain import build_chain
from neuroplan.service.robot.geometry import quat_matrix
from neuroplan.service.robot.ik import InverseKinematics, PoseTarget
from neuroplan.service.robot.urdf import load_robot
from neuroplan.service.view.bullet_world import BulletWorld

from .test_service_core import CELLS, KEYS, START, Transport, tick_until

PANDA = f"{pybullet_data.getDataPath()}/franka_panda/panda.urdf"
PANDA_JOINTS = [f"panda_joint{i}" for i in range(1, 8)]


def _bullet_pose(chain, q, link) -> tuple[np.ndarray, np.ndarray]:
    """PyBullet's own forward kinematics: the oracle for ours and the solver's."""
    with BulletWorld(chain) as bullet:
        bullet.set_configuration(np.asarray(q))
        pos, orn = bullet.link_pose(link)
    return np.array(pos), quat_matrix(orn)


@pytest.mark.parametrize("robot", ["puma560", "panda"])
def test_every_solution_puts_the_link_at_the_pose(robot, puma):
    """PUMA positions of the flange; Panda full poses of its hand with all seven joints."""
    chain = puma if robot == "puma560" else build_chain(load_robot(PANDA), planned=PANDA_JOINTS)
    link = "flange" if robot == "puma560" else "panda_hand"
    ik = InverseKinematics(chain)
    rng = np.random.default_rng(5)
    solved = 0
    for _ in range(6):
        q = rng.uniform(chain.lower, chain.upper)
        pos, R = _bullet_pose(chain, q, link)
        quat = None if robot == "puma560" else Rotation.from_matrix(R).as_quat()
        solutions = ik.solve(PoseTarget(link, pos, quat))
        solved += bool(solutions)
        for s in solutions:
            assert np.all(s >= chain.lower) and np.all(s <= chain.upper)
            got, Rs = _bullet_pose(chain, s, link)
            assert np.linalg.norm(got - pos) <= 0.005
            if quat is not None:
                angle = Rotation.from_matrix(R.T @ Rs).magnitude()
                assert angle <= 0.05
        assert len({tuple(np.round(s, 1)) for s in solutions}) == len(solutions)  # distinct
    assert solved >= 5
    ik.close()


@pytest.fixture
def core():
    from neuroplan.service.planning.planner import Planner
    from neuroplan.service.runtime.core import ServiceCore
    from neuroplan.service.runtime.limits import Limits

    planner = Planner("puma560", cells=CELLS)
    core = ServiceCore(planner, "puma560", 1, 60.0, 3600.0, Limits())
    try:
        yield core
    finally:
        core.poses.close()
        planner.close()


# a flange position with two solutions within the limits: [-1.79, 1.59, 0.93] and
# [2.35, -0.9, 0.93] radians
Q_POSE = np.array([2.35, -0.9, 0.93])


def _pose_goal(chain) -> dict:
    pos, _ = _bullet_pose(chain, Q_POSE, "flange")
    return {"pose": {"link": "flange", "position": pos.tolist()}, "id": "place"}


def test_a_pose_goal_ends_at_a_solution_and_another_where_the_first_is_blocked(core, puma):
    t = Transport(core)
    goal = _pose_goal(puma)
    target = np.array(goal["pose"]["position"])
    t.put(KEYS.state, {"q": START})
    (outcome,) = [m for s, m in t.put(KEYS.goal, goal) if s == "outcomes"]
    assert outcome["outcome"] == "accepted", outcome
    assert len(core.planner.goal_cells) == 2  # both solutions are targets
    tick_until(t, lambda: t.stream("path"))
    path = t.stream("path")[-1]
    assert path["goal_pose"]["pose"] == goal["pose"]
    assert path["goal_pose"]["tolerance"] == {"position": 0.005, "angle": 0.05}
    end = np.array(path["waypoints"][-1])
    np.testing.assert_allclose(end, path["goal"])
    assert np.linalg.norm(_bullet_pose(puma, end, "flange")[0] - target) <= 0.005
    # an obstacle on the elbow of the solution reached: the path goes to the other one
    elbow = puma.link_frames(end)["link3"][:3, 3]
    t.put(KEYS.obstacle("block"), {"shape": "sphere", "center": elbow.tolist(), "radius": 0.08})
    n = len(t.stream("path"))
    tick_until(t, lambda: len(t.stream("path")) > n and t.stream("path")[-1]["world_version"] == 1)
    other = np.array(t.stream("path")[-1]["waypoints"][-1])
    assert np.max(np.abs(other - end)) > 0.5
    assert np.linalg.norm(_bullet_pose(puma, other, "flange")[0] - target) <= 0.005
    with BulletWorld(puma) as bullet:
        bullet.put("block", core.planner.cspace.obstacles["block"])
        assert bullet.path_contacts(np.array(t.stream("path")[-1]["waypoints"]), 0.005) == 0
    # a plan query to a pose of its own changes nothing live
    t.get(KEYS.plan, {"start": START, "goal": {"pose": goal["pose"]}})
    tick_until(t, lambda: t.replies)
    ok, reply = t.replies[-1]
    assert ok and reply["goal_pose"]["pose"] == goal["pose"]


@pytest.mark.parametrize(
    ("pose", "code", "words"),
    [
        ({"link": "flange", "position": [3.0, 0.0, 0.5]}, "no_solution", "no configuration"),
        ({"link": "base_link", "position": [0.0, 0.0, 0.1]}, "no_solution", "not moved"),
        ({"link": "hand", "position": [0.5, 0.0, 0.5]}, "no_solution", "not moved"),
        ({"link": "flange", "position": [0.5, 0.0]}, "invalid", "position"),
        ({"link": "flange", "position": [0.5, 0, 1], "quat": [0, 0, 0, 0]}, "invalid", "zero"),
        ({"position": [0.5, 0, 1]}, "invalid", "link"),
    ],
)
def test_a_pose_that_cannot_be_reached_says_why_and_changes_nothing(core, pose, code, words):
    t = Transport(core)
    t.put(KEYS.goal, {"q": [0.5, 0.2, 0.1]})
    out = t.put(KEYS.goal, {"pose": pose})
    (outcome,) = [m for s, m in out if s == "outcomes"]
    assert (outcome["outcome"], outcome["code"]) == ("rejected", code), outcome
    assert words in outcome["detail"]
    np.testing.assert_allclose(core.planner.goal, [0.5, 0.2, 0.1])
