"""Real robot cells: a floor and a table under the arm, mesh URDFs (the KUKA iiwa and the Franka
Panda shipped with PyBullet), the joints a user chooses with the others held."""

from pathlib import Path

import numpy as np
import pybullet_data
import pytest

from neuroplan.service import Planner
from neuroplan.service.robot.chain import build_chain
from neuroplan.service.robot.geometry import Mesh
from neuroplan.service.robot.spheres import mesh_covering
from neuroplan.service.robot.urdf import RobotModelError, load_robot, parse_urdf
from neuroplan.service.view.bullet_world import BulletWorld

from .support.scenarios import SEED_GOAL, SEED_START
from .test_ends import dense

DATA = pybullet_data.getDataPath()
KUKA = f"{DATA}/kuka_iiwa/model.urdf"
PANDA = f"{DATA}/franka_panda/panda.urdf"
ARMS = {
    "kuka": (KUKA, ["lbr_iiwa_joint_1", "lbr_iiwa_joint_2", "lbr_iiwa_joint_4"], {}),
    "panda": (
        PANDA,
        ["panda_joint1", "panda_joint2", "panda_joint4"],
        {"panda_finger_joint1": 0.02, "panda_finger_joint2": 0.02, "panda_joint6": 1.5},
    ),
}
FLOOR = {"shape": "plane", "point": [0, 0, 0], "normal": [0, 0, 1]}
TABLE = {"shape": "box", "center": [0, 0, -0.2], "half_extents": [0.5, 0.5, 0.2]}


pytestmark = pytest.mark.usefixtures("covering_cache")


def in_cell_violations(p: Planner, bullet: BulletWorld, n: int, seed: int) -> int:
    rng = np.random.default_rng(seed)
    free = np.flatnonzero(~p.occupied.reshape(-1))
    cells = rng.choice(free, n)
    corner = p.grid.lower + np.array(np.unravel_index(cells, p.grid.cells)).T * p.grid.widths
    qs = corner + rng.uniform(0, 1, (n, p.grid.dof)) * p.grid.widths
    return sum(bullet.in_collision(q) for q in qs)


def test_the_seed_scenario_plans_on_a_floor_and_a_table(puma):
    world = {"floor": FLOOR, "table": TABLE}
    with Planner(chain=puma, cells=32) as p, BulletWorld(puma) as bullet:
        p.set_world(world)
        assert p.fixed_contacts() == {"floor": ["base_link"], "table": ["base_link"]}
        assert not p.occupied.all()
        for k, o in world.items():
            bullet.put(k, o)
        p.set_goal(SEED_GOAL)
        r = p.plan(SEED_START)
        assert r.reached
        assert not any(bullet.in_collision(x) for x in dense(r.waypoints))
        assert in_cell_violations(p, bullet, 2000, 1) == 0


def test_allowed_contacts_ignore_the_links_they_name(puma):
    """A collar around the column touches link1 in every configuration: without the allowance
    every cell is occupied; with it only what the collar does to the other links is."""
    collar = {"shape": "box", "center": [0, 0, 0.56], "half_extents": [0.12, 0.12, 0.01]}
    with Planner(chain=puma, cells=16) as p:
        p.put_obstacle("collar", collar)
        assert p.occupied.all()
    with Planner(chain=puma, cells=16, allowed_contacts={"collar": ["link1"]}) as p:
        p.put_obstacle("collar", collar)
        assert p.occupied.mean() < 0.9
        p.set_goal([2.5, 0.6, 0.2])  # the upper arm raised, clear of the collar
        assert p.plan([0.0, 0.6, 0.0]).reached


def test_a_mesh_covering_contains_its_hull_and_is_cached(tmp_path, monkeypatch):
    import trimesh

    monkeypatch.setenv("NEUROPLAN_CACHE_DIR", str(tmp_path))
    mesh = Mesh(f"{DATA}/kuka_iiwa/meshes/link_2.stl", (1.0, 1.0, 1.2))
    first = mesh_covering(mesh)
    again = mesh_covering(mesh)
    assert not first.cached and again.cached
    np.testing.assert_array_equal(first.centres, again.centres)
    assert 1.0 <= first.tightness < 4.0
    hull = trimesh.load(mesh.path, force="mesh")
    hull.apply_scale(mesh.scale)
    hull = hull.convex_hull
    rng = np.random.default_rng(2)
    v = hull.vertices
    w = rng.dirichlet(np.ones(4), 20000)  # points inside: convex combinations of 4 vertices
    pts = np.einsum("nk,nkd->nd", w, v[rng.integers(0, len(v), (20000, 4))])
    pts = np.vstack([pts, v, hull.sample(5000)])
    d = np.linalg.norm(pts[:, None, :] - first.centres[None], axis=2) - first.radii
    assert d.min(axis=1).max() <= 1e-9  # every point of the hull lies in some sphere


@pytest.mark.parametrize("arm", list(ARMS))
def test_real_arms_plan_collision_free_with_the_other_joints_held(arm):
    path, joints, hold = ARMS[arm]
    chain = build_chain(load_robot(path), planned=joints, held=hold)
    assert chain.planned == tuple(joints)
    world = {
        "floor": FLOOR,
        "ball": {"shape": "sphere", "center": [0.45, 0.1, 0.5], "radius": 0.1},
        "post": {"shape": "capsule", "p0": [-0.4, 0.3, 0], "p1": [-0.4, 0.3, 0.9], "radius": 0.05},
    }
    with Planner(chain=chain, cells=24) as p, BulletWorld(chain) as bullet:
        p.set_world(world)
        for k, o in world.items():
            bullet.put(k, o)
        assert 0.05 < p.occupied.mean() < 0.9
        assert in_cell_violations(p, bullet, 3000, 3) == 0
        rng = np.random.default_rng(7)
        planned = 0
        while planned < 3:
            start, goal = rng.uniform(p.grid.lower, p.grid.upper, (2, 3))
            if bullet.in_collision(start) or bullet.in_collision(goal):
                continue
            p.set_goal(goal)
            r = p.plan(start)
            assert r.reached
            np.testing.assert_array_equal(r.waypoints[0], start)
            assert not any(bullet.in_collision(x) for x in dense(r.waypoints))
            planned += 1


def test_bad_robot_input_names_the_file_and_element(tmp_path):
    urdf = tmp_path / "arm.urdf"
    urdf.write_text(
        "<robot name='arm'><link name='base'/><link name='a'><collision><geometry>"
        "<mesh filename='package://arm/meshes/missing.stl'/></geometry></collision></link>"
        "<joint name='j1' type='revolute'><parent link='base'/><child link='a'/>"
        "<limit lower='-1' upper='1'/></joint></robot>"
    )
    with pytest.raises(RobotModelError, match=r"link 'a' collision 0: mesh file .*missing\.stl"):
        load_robot(urdf)
    kuka = load_robot(KUKA)
    with pytest.raises(RobotModelError, match=r"\['elbow'\] are not movable joints of lbr_iiwa"):
        build_chain(kuka, planned=["lbr_iiwa_joint_1", "elbow"])
    with pytest.raises(RobotModelError, match="from the base outwards"):
        build_chain(kuka, planned=["lbr_iiwa_joint_2", "lbr_iiwa_joint_1"])
    with pytest.raises(RobotModelError, match="outside its limits"):
        build_chain(kuka, planned=["lbr_iiwa_joint_1"], held={"lbr_iiwa_joint_2": 3.0})
    fork = parse_urdf(
        "<robot name='fork'><link name='base'/><link name='a'/><link name='b'/><link name='c'/>"
        + "".join(
            f"<joint name='{j}' type='revolute'><parent link='{p}'/><child link='{c}'/>"
            "<limit lower='-1' upper='1'/></joint>"
            for j, p, c in [("j1", "base", "a"), ("j2", "a", "b"), ("j3", "a", "c")]
        )
        + "</robot>"
    )
    with pytest.raises(RobotModelError, match=r"'j3' is not on the chain of \['j1', 'j2'\]"):
        build_chain(fork, planned=["j1", "j2", "j3"])
    with pytest.raises(RobotModelError, match="prismatic"):
        build_chain(load_robot(PANDA), planned=["panda_finger_joint1"])


def test_a_branching_tree_is_read_with_every_link():
    robot = parse_urdf(Path(PANDA).read_text(), PANDA)
    assert {"panda_leftfinger", "panda_rightfinger"} <= set(robot.links)
    frames = robot.link_frames(np.zeros(len(robot.movable_joints)))
    assert set(frames) == set(robot.links)


@pytest.mark.slow  # runs the service as a process
def test_the_service_plans_a_urdf_file_with_chosen_joints(tmp_path):
    from neuroplan.clients import PlannerClient

    from .support.service_proc import free_port, service_output, start_service, stop, wait_alive

    path, joints, hold = ARMS["panda"]
    port = free_port()
    endpoint = f"tcp/127.0.0.1:{port}"
    proc = start_service(
        tmp_path,
        port,
        extra=["--robot", path],
        settings={"joints": joints, "hold": hold},
    )
    try:
        wait_alive(proc, endpoint, robot="panda")
        with PlannerClient(connect=[endpoint], robot="panda", timeout=10) as c:
            config = c.config()
            assert config["robot"] == "panda" and config["joints"] == joints
            assert config["hold"]["panda_finger_joint1"] == 0.02
            assert config["hold"]["panda_joint3"] == 0.0  # unnamed: 0, inside its limits
            events = c.subscribe("events")
            c.put_obstacle("floor", FLOOR)
            e = events.wait(lambda m: m["code"] == "touches_fixed_link", timeout=30)
            assert "'floor'" in e["detail"] and "panda_link0" in e["detail"]
            c.set_goal([1.0, 0.5, -1.5])
            r = c.plan([-1.0, 0.3, -2.0], timeout=30)
            np.testing.assert_allclose(r["waypoints"][-1], [1.0, 0.5, -1.5])
    finally:
        assert stop(proc) == 0, service_output(proc)


def test_a_grid_this_machine_cannot_hold_is_refused_with_what_to_change(tmp_path):
    """Every joint of the iiwa on the grid would be 64^7 cells: serve stops with exit 3 and
    one message saying the grid's size, the room there is and what to change (by default
    three of the seven are on the grid: test_whole_arm)."""
    from .support.service_proc import free_port, service_output, start_service

    path = str(Path(pybullet_data.getDataPath()) / "kuka_iiwa" / "model.urdf")
    joints = [f"lbr_iiwa_joint_{i}" for i in range(1, 8)]
    proc = start_service(
        tmp_path,
        free_port(),
        extra=["--robot", path],
        settings={"cells": 64, "joints": joints, "grid_joints": joints},
    )
    assert proc.wait(timeout=120) == 3
    out = service_output(proc)
    assert "a grid of 64 x 64 x 64 x 64 x 64 x 64 x 64 cells" in out
    assert "does not fit in the" in out and "put fewer joints in 'grid_joints'" in out
    assert "Traceback" not in out and "MemoryError" not in out
