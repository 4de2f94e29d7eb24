"""Every joint moves: 7-joint arms with three joints on the grid and four carried, the arm
checked against itself, all against PyBullet on the URDF's own geometry."""

import itertools
import json
import math

import numpy as np
import pybullet_data
import pytest

from neuroplan.service import Planner
from neuroplan.service.cspace.grid import Grid
from neuroplan.service.cspace.obstacles import parse_obstacle
from neuroplan.service.cspace.occupancy import CSpace
from neuroplan.service.planning.carried import CarriedJoints, CarryBasis
from neuroplan.service.planning.errors import PlanningError
from neuroplan.service.planning.sphere_model import SphereModel
from neuroplan.service.planning.trajectory import stops, time_parametrize
from neuroplan.service.robot.chain import build_chain
from neuroplan.service.robot.urdf import RobotModelError, load_robot
from neuroplan.service.runtime import snapshot
from neuroplan.service.view.bullet_world import BulletWorld

DATA = pybullet_data.getDataPath()
KUKA = f"{DATA}/kuka_iiwa/model.urdf"
PANDA = f"{DATA}/franka_panda/panda.urdf"
KUKA_JOINTS = [f"lbr_iiwa_joint_{i}" for i in range(1, 8)]
PANDA_JOINTS = [f"panda_joint{i}" for i in range(1, 8)]
FLOOR = {"shape": "plane", "point": [0, 0, -0.01], "normal": [0, 0, 1]}
WORLD = {
    "floor": FLOOR,
    "box": {"shape": "box", "center": [0.45, 0.25, 0.55], "half_extents": [0.06, 0.06, 0.06]},
    "ball": {"shape": "sphere", "center": [-0.35, 0.35, 0.7], "radius": 0.08},
}
CHECK_STEP = math.radians(0.25)


pytestmark = pytest.mark.usefixtures("covering_cache")


@pytest.fixture(scope="module")
def kuka():
    chain = build_chain(load_robot(KUKA), planned=KUKA_JOINTS)
    with Planner(chain=chain, cells=32) as p:
        yield p


def contacts_along(bullet: BulletWorld, waypoints: np.ndarray) -> int:
    """Configurations in contact (obstacles or the arm itself) every 0.25 degrees per joint."""
    hits = 0
    for a, b in itertools.pairwise(waypoints):
        n = max(2, int(np.ceil(np.abs(b - a).max() / CHECK_STEP)) + 1)
        hits += sum(bullet.in_collision(a + (b - a) * t) for t in np.linspace(0, 1, n))
    return hits


def test_the_service_chooses_the_grid_joints_and_config_reports_every_joint(kuka):
    assert kuka.carried.grid_joints == ("lbr_iiwa_joint_1", "lbr_iiwa_joint_2", "lbr_iiwa_joint_4")
    c = snapshot.config(kuka, "iiwa")
    assert c.joints == KUKA_JOINTS and c.grid_joints == list(kuka.carried.grid_joints)
    assert len(c.lower) == len(c.upper) == 7 and c.cells == [32, 32, 32]
    np.testing.assert_allclose(c.lower, kuka.chain.lower)


def test_grid_joints_that_cannot_be_are_refused_by_name():
    chain = build_chain(load_robot(KUKA), planned=KUKA_JOINTS)
    with pytest.raises(RobotModelError, match="must start with the first"):
        CarriedJoints(chain, ("lbr_iiwa_joint_2", "lbr_iiwa_joint_3", "lbr_iiwa_joint_4"))
    with pytest.raises(RobotModelError, match="not in joints"):
        CarriedJoints(chain, ("lbr_iiwa_joint_1", "elbow"))
    with pytest.raises(RobotModelError, match="2-4 on the grid"):
        CarriedJoints(chain, tuple(KUKA_JOINTS[:5]))


def test_cells_hold_for_carried_joints_anywhere_in_their_interval():
    """A basis of +-0.15 rad on the carried joints: configurations with the grid joints in a
    free cell and the carried ones anywhere in the interval never touch the obstacle (the
    NumPy sphere model of the whole arm as the oracle)."""
    chain = build_chain(load_robot(KUKA), planned=KUKA_JOINTS)
    carried = CarriedJoints(chain)
    rng = np.random.default_rng(4)
    middle = carried.carried_part((chain.lower + chain.upper) / 2) + rng.uniform(-1, 1, 4)
    basis = CarryBasis(middle - 0.15, middle + 0.15)
    field_chain = carried.field_chain(basis)
    grid = Grid.for_chain(field_chain, 24)
    cspace = CSpace(field_chain, grid)
    box = {"shape": "box", "center": [0.35, 0.0, 0.75], "half_extents": [0.08, 0.08, 0.08]}
    cspace.put("box", box)
    model = SphereModel(chain, {"box": parse_obstacle(box)})
    free = np.flatnonzero(~cspace.occupied.reshape(-1))
    assert 0 < free.size < grid.size
    cells = np.array(np.unravel_index(rng.choice(free, 3000), grid.cells)).T
    grid_q = grid.lower + (cells + rng.uniform(0, 1, cells.shape)) * grid.widths
    carried_q = rng.uniform(basis.lower, basis.upper, (len(cells), 4))
    hits = sum(model.contact(q) is not None for q in carried.compose(grid_q, carried_q))
    assert hits == 0


def free(p: Planner, bullet: BulletWorld, rng: np.random.Generator) -> np.ndarray:
    """A configuration clear of the world and of the arm itself, in PyBullet and in the
    planner's sphere model."""
    while True:
        q = rng.uniform(p.lower, p.upper)
        if not bullet.in_collision(q) and p.ends.model().contact(q) is None:
            return q


def test_seven_joint_paths_run_exactly_from_start_to_goal_without_contacts(kuka):
    """Random 7-joint problems in a world with a floor: every path starts and ends exactly,
    stays within the limits, and PyBullet finds no contact of the arm with the world or
    itself every 0.25 degrees; so does its trajectory."""
    kuka.set_world(WORLD)
    rng = np.random.default_rng(11)
    solved = 0
    with BulletWorld(kuka.chain, own=kuka.own) as bullet:
        for name, o in WORLD.items():
            bullet.put(name, o)

        for _ in range(5):
            start, goal = free(kuka, bullet, rng), free(kuka, bullet, rng)
            try:
                kuka.set_goal(goal)
                r = kuka.plan(start)
            except PlanningError:
                continue
            w = r.waypoints
            assert r.reached and w.shape[1] == 7
            np.testing.assert_array_equal(w[0], start)
            np.testing.assert_array_equal(w[-1], goal)
            assert np.all(w >= kuka.lower - 1e-12) and np.all(w <= kuka.upper + 1e-12)
            assert contacts_along(bullet, w) == 0
            tr = kuka.trajectory(w)
            np.testing.assert_allclose(tr.q[[0, -1]], w[[0, -1]])
            assert np.all(tr.q >= kuka.lower - 1e-9) and np.all(tr.q <= kuka.upper + 1e-9)
            solved += 1
    assert solved >= 3


def test_free_cells_of_the_panda_hold_no_contact_of_the_arm_with_itself():
    """With its wrist held, the Panda's own-link cells (which pairs: sampled, as MoveIt's
    setup assistant does) leave free only configurations where PyBullet finds the arm clear
    of itself."""
    chain = build_chain(load_robot(PANDA), planned=PANDA_JOINTS)
    with Planner(chain=chain, cells=24) as p:
        assert p.own is not None and p.own.pairs
        goal = np.array([0.0, -0.4, 0.0, -2.2, 0.0, 1.9, 0.8])
        p.set_goal(goal)  # the wrist held at the goal's values
        assert 0 < p.cspace.own_cells < p.grid.size
        free = np.flatnonzero(~p.occupied.reshape(-1))
        rng = np.random.default_rng(2)
        cells = np.array(np.unravel_index(rng.choice(free, 1500), p.grid.cells)).T
        grid_q = p.grid.lower + (cells + rng.uniform(0, 1, cells.shape)) * p.grid.widths
        qs = p.carried.compose(grid_q, np.tile(p.carried.carried_part(goal), (len(cells), 1)))
        with BulletWorld(chain, own=p.own) as bullet:
            assert sum(bullet.in_collision(q) for q in qs) == 0


def test_a_change_away_from_a_seven_joint_path_is_answered_with_it(kuka):
    """The kept path (planning/standing.py) with four joints carried: a change that leaves
    the cells it spans free, and its joins (where carried joints leave the cells' interval)
    clear in the sphere model, gets it at once; PyBullet finds it clear of the changed world,
    and the cells follow."""
    kuka.set_world(WORLD)
    rng = np.random.default_rng(5)
    with BulletWorld(kuka.chain, own=kuka.own) as bullet:
        for name, o in WORLD.items():
            bullet.put(name, o)

        answered = 0
        for _ in range(6):
            start, goal = free(kuka, bullet, rng), free(kuka, bullet, rng)
            try:
                kuka.set_goal(goal)
                kuka.plan(start, until="converged")
            except PlanningError:
                continue
            for _ in range(20):
                centre = rng.uniform([-0.7, -0.7, 0.1], [0.7, 0.7, 1.2])
                o = {"shape": "sphere", "center": centre.tolist(), "radius": 0.06}
                some = kuka.cspace.raster.rasterize(parse_obstacle(o).primitives).size > 0
                if some and kuka.standing.admits({"new": parse_obstacle(o)}):
                    break
            else:
                continue
            assert kuka.put_obstacles({"new": o}).deferred
            r = kuka.plan(start)
            assert r.kept and kuka.cspace.pending
            bullet.put("new", o)
            assert contacts_along(bullet, r.waypoints) == 0
            bullet.remove("new")
            kuka.remove_obstacle("new")
            assert not kuka.cspace.pending
            answered += 1
    assert answered >= 2


def test_a_corner_where_a_held_joint_turns_is_passed_at_rest(kuka):
    """A carried joint held on the grid's side turns only along its certified join: the
    trajectory does not blend that corner, it stops there."""
    w = np.array([[0.0, 0.0, 0.0], [0.0, 0.0, 0.5], [0.4, 0.2, 0.5], [0.8, 0.0, 0.5]])
    half = np.array([0.05, 0.05, 0.0])  # the third joint may not stray
    assert stops(w, half) == [1]
    tr = time_parametrize(w, half, kuka.joint_limits.__class__(("a", "b", "c"), *[np.ones(3)] * 2))
    at_corner = np.flatnonzero(np.all(np.isclose(tr.q, w[1]), axis=1))
    assert at_corner.size and np.allclose(tr.qd[at_corner], 0.0)


def test_the_whole_arm_demo_turns_the_wrist_past_the_post(tmp_path):
    """``neuroplan demo --arm``: a path over all seven joints, exactly between the scenario's
    grasps, without contacts; its figures and a recording in which every link moves."""
    from neuroplan.service.sim.whole_arm import run_whole_arm_demo

    from .support.rrd import column, entities

    assert run_whole_arm_demo(tmp_path, cells=32, arch="cpu") == 0  # the fixture's field
    summary = json.loads((tmp_path / "whole_arm_summary.json").read_text())
    assert summary["reached"] and summary["exact_ends"] and summary["pybullet_contacts"] == 0
    for f in summary["files"].values():
        assert (tmp_path / f).stat().st_size > 0
    ents = entities(tmp_path / summary["files"]["recording"])
    wrist = np.array(column(ents["/world/arm/lbr_iiwa_link_7"], "Transform3D:mat3x3"))
    assert len(wrist) > 50 and np.ptp(wrist, axis=0).max() > 1.0  # the wrist turns


def test_the_service_serves_all_seven_joints_of_the_iiwa(tmp_path):
    """The 7-joint config that used to crash the service: ``config`` reports every joint
    and the grid's, and a plan query over all seven answers with a path that starts and ends
    exactly; a state with six values is refused by name."""
    from neuroplan.clients import PlannerClient, PlannerError

    from .support.service_proc import free_port, start_service, stop, wait_alive

    port = free_port()
    endpoint = f"tcp/127.0.0.1:{port}"
    proc = start_service(
        tmp_path,
        port,
        extra=["--robot", KUKA, "--no-playback"],
        settings={"cells": 24, "joints": KUKA_JOINTS},
    )
    try:
        wait_alive(proc, endpoint, robot="lbr_iiwa")
        with PlannerClient(robot="lbr_iiwa", connect=[endpoint], timeout=30) as c:
            cfg = c.config()
            assert cfg["joints"] == KUKA_JOINTS
            assert cfg["grid_joints"] == [KUKA_JOINTS[0], KUKA_JOINTS[1], KUKA_JOINTS[3]]
            assert len(cfg["lower"]) == 7 and cfg["cells"] == [24, 24, 24]
            c.set_world({"floor": FLOOR})
            start = [0.3, 0.5, 0.2, -1.0, 0.4, 0.8, -0.5]
            goal = [-0.6, 0.6, -0.4, -1.2, -0.6, 1.1, 0.9]
            path = c.plan(start, goal, timeout=30)
            w = np.array(path["waypoints"])
            assert w.shape[1] == 7
            np.testing.assert_allclose(w[[0, -1]], [start, goal], atol=1e-9)
            assert np.array(path["trajectory"]["q"]).shape[1] == 7
            with pytest.raises(PlannerError, match="7"):
                c.report_state([0.0] * 6)
    finally:
        assert stop(proc) == 0
