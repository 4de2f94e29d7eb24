"""The arm against itself on its meshes: where one configuration decides (an end, a step of a
certified motion, a pair the grid joints do not move apart), the planner measures its own link
pairs on the URDF's geometry; PyBullet's contact check on the same URDF is the oracle."""

import math
from dataclasses import replace

import numpy as np
import pybullet_data
import pytest

from neuroplan.service.cspace.grid import Grid
from neuroplan.service.cspace.occupancy import CSpace
from neuroplan.service.planning.carried import CarriedJoints, CarryBasis
from neuroplan.service.planning.sphere_model import SphereModel
from neuroplan.service.robot.chain import build_chain
from neuroplan.service.robot.link_distance import LinkDistances
from neuroplan.service.robot.self_collision import self_pairs
from neuroplan.service.robot.urdf import load_robot
from neuroplan.service.view.bullet_world import BulletWorld

DATA = pybullet_data.getDataPath()
CHECK_STEP = math.radians(0.25)


pytestmark = pytest.mark.usefixtures("covering_cache")


@pytest.fixture(scope="module")
def panda():
    robot = load_robot(f"{DATA}/franka_panda/panda.urdf")
    chain = build_chain(robot, planned=[f"panda_joint{i}" for i in range(1, 8)])
    meshes = LinkDistances(robot)
    yield chain, meshes
    meshes.close()


def test_the_planner_sees_the_arm_touch_itself_where_pybullet_does(panda, tmp_path):
    """Over random configurations the model finds every self-contact PyBullet finds, and
    few more (the spheres alone see several times as many)."""
    chain, meshes = panda
    own = self_pairs(chain)
    exact = SphereModel(chain, {}, own=own, meshes=meshes)
    spheres = SphereModel(chain, {}, own=own)
    rng = np.random.default_rng(5)
    qs = rng.uniform(chain.lower, chain.upper, (300, chain.dof))
    with BulletWorld(chain, own=own) as bullet:
        oracle = np.array([bullet.in_collision(q) for q in qs])
    ours = np.array([exact.contact(q) is not None for q in qs])
    coarse = np.array([spheres.contact(q) is not None for q in qs])
    assert oracle.any()
    assert not np.any(oracle & ~ours)  # nothing PyBullet finds is missed
    assert ours.sum() <= oracle.sum() + 0.03 * len(qs)
    assert coarse.sum() > ours.sum() + 0.1 * len(qs)


def test_a_pair_the_spheres_cannot_tell_apart_is_measured_on_its_meshes(panda):
    """A pair left unresolved (its spheres overlapping nearly always, so the cells cannot
    hold it) is still measured at every configuration: the model misses none of its
    contacts, and alone it refuses just those PyBullet finds touching (these 200 lie none
    within the 1 mm tolerance)."""
    chain, meshes = panda
    own = self_pairs(chain)
    pair = ("panda_link5", "panda_link7")
    unresolved = replace(own, pairs=tuple(p for p in own.pairs if p != pair), unresolved=(pair,))
    model = SphereModel(chain, {}, own=unresolved, meshes=meshes)
    alone = SphereModel(chain, {}, own=replace(own, pairs=(), unresolved=(pair,)), meshes=meshes)
    rng = np.random.default_rng(9)
    qs = rng.uniform(chain.lower, chain.upper, (200, chain.dof))
    oracle = np.array(
        [meshes.between(chain.full_configuration(q), [pair], 0.0)[0] < -1e-3 for q in qs]
    )
    with BulletWorld(chain, own=own) as bullet:
        whole = np.array([bullet.in_collision(q) for q in qs])
    assert oracle.any() and not np.all(oracle)
    assert not np.any(whole & ~np.array([model.contact(q) is not None for q in qs]))
    np.testing.assert_array_equal([alone.contact(q) is not None for q in qs], oracle)


def test_a_certified_turn_of_the_wrist_never_touches_the_arm(panda):
    """Straight motions of the wrist's joints between configurations clear of the arm: those
    the model certifies have no self-contact every 0.25 degrees in PyBullet, and the
    forearm's pairs are measured, not refused by their spheres, so most are certified."""
    chain, meshes = panda
    own = self_pairs(chain)
    model = SphereModel(chain, {}, own=own, meshes=meshes)
    rng = np.random.default_rng(8)
    certified = refused = 0
    with BulletWorld(chain, own=own) as bullet:
        while certified + refused < 12:
            a = rng.uniform(chain.lower, chain.upper)
            b = a.copy()
            b[4:] = rng.uniform(chain.lower[4:], chain.upper[4:])
            if model.contact(a) is not None or model.contact(b) is not None:
                continue
            if not model.segment_free(a, b):
                refused += 1
                continue
            certified += 1
            n = int(np.ceil(np.abs(b - a).max() / CHECK_STEP)) + 1
            assert not any(bullet.in_collision(a + (b - a) * t) for t in np.linspace(0, 1, n))
    assert certified > refused


def test_a_pair_no_grid_joint_moves_apart_is_decided_once_for_every_cell():
    """The iiwa's links 5 and 7 ride on one segment of the field's chain (joints 5-7 carried):
    measured apart, they add no cell; touching (joint 6 at its limit), they occupy all."""
    robot = load_robot(f"{DATA}/kuka_iiwa/model.urdf")
    chain = build_chain(robot, planned=[f"lbr_iiwa_joint_{i}" for i in range(1, 8)])
    carried = CarriedJoints(chain)
    own = self_pairs(chain)
    pair = ("lbr_iiwa_link_5", "lbr_iiwa_link_7")
    assert pair in own.pairs
    meshes = LinkDistances(robot)
    try:
        for q6, touching in ((0.0, False), (chain.upper[5], True)):
            q = np.zeros(7)
            q[5] = q6
            field_chain = carried.field_chain(CarryBasis.at(carried.carried_part(q)))
            grid = Grid.for_chain(field_chain, 12)
            with_meshes = CSpace(field_chain, grid, own=own, meshes=meshes)
            apart = meshes.between(chain.full_configuration(q), [pair], 0.01)[0]
            assert (apart <= 0) == touching
            if touching:
                assert with_meshes.own_cells == grid.size
            else:
                spheres = CSpace(field_chain, grid, own=own)
                assert with_meshes.own_cells < grid.size
                assert with_meshes.own_cells <= spheres.own_cells
    finally:
        meshes.close()
