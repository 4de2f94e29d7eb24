"""Crossings (service/planning/crossing.py): a goal the conservative cells wall off from the
start is reached over a certified straight motion, and the path is collision-free in PyBullet
on the URDF."""

import itertools

import numpy as np
import pybullet as pb
import pytest

from neuroplan.service import Planner, Unreachable
from neuroplan.service.planning.crossing import shortest_chain
from neuroplan.service.planning.ends import DEFAULT_MIN_CLEARANCE
from neuroplan.service.planning.paths import box_free
from neuroplan.service.robot.chain import build_chain
from neuroplan.service.view.bullet_world import BulletWorld

from .support.oracles import dijkstra_length

# Twelve obstacles within the PUMA's reach (drawn by bench_peers' clutter12 family): at 32^3
# the cells part the ends, and RRTConnect on the exact geometry finds a path 2 cm clear.
WALLED = {
    "o0": {"shape": "sphere", "center": [0.3011, 0.2336, 0.7649], "radius": 0.0374},
    "o1": {"shape": "sphere", "center": [0.3075, -0.7636, 0.5847], "radius": 0.0903},
    "o2": {
        "shape": "capsule",
        "p0": [0.4466, -0.2248, 1.1713],
        "p1": [0.4183, -0.0762, 0.9669],
        "radius": 0.032,
    },
    "o3": {
        "shape": "capsule",
        "p0": [-0.1738, -0.3621, 0.7397],
        "p1": [-0.252, -0.4487, 0.757],
        "radius": 0.0229,
    },
    "o4": {
        "shape": "box",
        "center": [-0.116, -0.6254, 0.4175],
        "half_extents": [0.115, 0.0809, 0.1056],
        "quat": [0.3627, 0.7689, 0.5208, -0.0776],
    },
    "o5": {"shape": "sphere", "center": [0.1886, 0.4953, 0.3146], "radius": 0.0329},
    "o6": {
        "shape": "capsule",
        "p0": [-0.1442, -0.5713, 0.5878],
        "p1": [-0.1226, -0.3108, 0.7563],
        "radius": 0.0362,
    },
    "o7": {"shape": "sphere", "center": [0.061, -0.1258, 1.213], "radius": 0.089},
    "o8": {"shape": "sphere", "center": [0.2424, 0.2197, 0.4151], "radius": 0.0762},
    "o9": {
        "shape": "box",
        "center": [0.0042, 0.6017, 1.2364],
        "half_extents": [0.0424, 0.1144, 0.0887],
        "quat": [-0.0537, -0.1073, -0.8956, 0.4284],
    },
    "o10": {
        "shape": "box",
        "center": [0.2749, 0.3772, 0.6948],
        "half_extents": [0.096, 0.0614, 0.0324],
        "quat": [0.8752, -0.4667, -0.04, 0.121],
    },
    "o11": {
        "shape": "box",
        "center": [-0.7411, -0.1516, 0.1607],
        "half_extents": [0.0404, 0.0507, 0.0998],
        "quat": [-0.6717, -0.5335, 0.3398, 0.3857],
    },
}
START = np.array([-0.5759, 1.9967, -1.7153])
GOAL = np.array([-1.6515, 0.6774, 1.8484])


def _in_free_cells(occupied: np.ndarray, grid, a: np.ndarray, b: np.ndarray) -> bool:
    """Whether the segment's box of cells is free (``paths.box_free``)."""
    return box_free(occupied, grid.cell_of(a), grid.cell_of(b))


def test_a_goal_the_cells_wall_off_is_reached_over_a_certified_crossing(puma):
    with Planner(chain=puma, cells=32) as p, BulletWorld(puma) as bullet:
        for k, v in WALLED.items():
            bullet.put(k, v)
        p.set_world(WALLED)
        p.set_goal(GOAL)
        joined = p.goal_cell  # the goal's own cell is occupied: joined to a free one near it
        start_cell = p.grid.cell_of(START)
        assert not p.occupied[start_cell]
        # the oracle: no chain of free cells joins the ends' cells
        assert not np.isfinite(dijkstra_length(p.occupied, p.grid.widths, start_cell, joined))
        r = p.plan(START, until="converged")
        assert r.reached
        np.testing.assert_allclose(r.waypoints[[0, -1]], [START, GOAL])
        assert bullet.path_contacts(r.waypoints) == 0
        assert bullet.path_contacts(p.trajectory(r.waypoints).q) == 0
        # it leaves the free cells, and only by motions the sphere model certifies
        over = [
            (a, b)
            for a, b in itertools.pairwise(r.waypoints)
            if not _in_free_cells(p.occupied, p.grid, a, b)
        ]
        assert over
        model = p.ends.model()
        assert all(model.segment_free(a, b) for a, b in over)


def test_a_crossing_is_not_taken_once_an_obstacle_stands_on_it(puma):
    """An obstacle put where the arm passes mid-crossing: the crossing is certified again in
    the new world, so the plan takes another (or none) and never the blocked one."""
    with Planner(chain=puma, cells=32) as p, BulletWorld(puma) as bullet:
        world = dict(WALLED)
        p.set_world(world)
        p.set_goal(GOAL)
        first = p.plan(START)
        crossing = next(
            (a, b)
            for a, b in itertools.pairwise(first.waypoints)
            if not _in_free_cells(p.occupied, p.grid, a, b)
        )
        mid = (crossing[0] + crossing[1]) / 2
        elbow = p.chain.link_frames(mid)["link3"][:3, 3]
        world["on_it"] = {"shape": "sphere", "center": elbow.tolist(), "radius": 0.05}
        for k, v in world.items():
            bullet.put(k, v)
        p.put_obstacle("on_it", world["on_it"])
        try:
            again = p.plan(START)
        except Unreachable:  # refusing is a right answer too
            return
        assert bullet.path_contacts(again.waypoints) == 0
        assert not any(
            np.allclose(a, crossing[0]) and np.allclose(b, crossing[1])
            for a, b in itertools.pairwise(again.waypoints)
        )


# A sweep step of bench_peers' first world (today's family): the sweeping sphere came so close
# to the start that no straight motion joins it to the goal's free cells; it does join a
# pocket of its own, walled off from the goal's component.
POCKETED = {
    "o0": {
        "shape": "capsule",
        "p0": [-0.1035, 0.7654, 0.4833],
        "p1": [-0.3977, 0.5845, 0.7137],
        "radius": 0.0255,
    },
    "o1": {"shape": "sphere", "center": [-0.1927, 0.763, 0.9627], "radius": 0.1408},
    "o2": {
        "shape": "box",
        "center": [-0.2796, -1.0377, 0.5828],
        "half_extents": [0.0812, 0.1016, 0.1089],
        "quat": [0.8496, -0.2086, 0.2936, 0.3853],
    },
    "o3": {"shape": "sphere", "center": [-1.1997, 0.3189, 0.8283], "radius": 0.1232},
    "o4": {
        "shape": "box",
        "center": [-0.6846, -0.5494, 1.0108],
        "half_extents": [0.0492, 0.1247, 0.0787],
        "quat": [-0.1554, -0.5698, 0.5232, -0.6144],
    },
    "o5": {"shape": "sphere", "center": [0.2219, 0.4911, 0.7077], "radius": 0.0641},
    "sweeper": {"shape": "sphere", "center": [-0.1364, -0.1585, 0.9351], "radius": 0.12},
}
POCKETED_START = np.array([1.592, -0.6798, -0.1348])
POCKETED_GOAL = np.array([-0.8955, 3.1254, 1.3594])


def test_a_start_in_a_pocket_of_its_own_crosses_to_the_goal(puma):
    """The start joins the free cells of its own pocket, and the plan crosses from there to
    the goal's component, keeping the margin, with 0 contacts in PyBullet."""
    with Planner(chain=puma, cells=32) as p, BulletWorld(puma) as bullet:
        for k, v in POCKETED.items():
            bullet.put(k, v)
        p.set_world(POCKETED)
        p.set_goal(POCKETED_GOAL)
        labels = p.cspace.component_labels()
        assert p.occupied[p.grid.cell_of(POCKETED_START)]
        assert labels[p.start_cell(POCKETED_START)] != labels[p.goal_cell]  # apart
        r = p.plan(POCKETED_START, until="converged")
        assert r.reached and r.clearance == puma.sphere_margin
        np.testing.assert_allclose(r.waypoints[[0, -1]], [POCKETED_START, POCKETED_GOAL])
        assert bullet.path_contacts(r.waypoints) == 0
        assert bullet.path_contacts(p.trajectory(r.waypoints).q) == 0


def _exact_clearance(bullet: BulletWorld, waypoints: np.ndarray, step: float) -> float:
    """The least distance PyBullet finds between the arm's moving links and the obstacles,
    every ``step`` radians along the polyline."""
    least = np.inf
    for a, b in itertools.pairwise(waypoints):
        for t in np.linspace(0, 1, max(2, int(np.ceil(np.abs(b - a).max() / step)) + 1)):
            bullet.set_configuration(a + (b - a) * t)
            for body in itertools.chain(*bullet.bodies.values()):
                for pt in pb.getClosestPoints(
                    bullet.robot, body, 0.05, physicsClientId=bullet.client
                ):
                    if pt[3] not in bullet.fixed_links:
                        least = min(least, pt[8])
    return least


def test_a_passage_only_closer_than_the_margin_is_crossed_keeping_min_clearance(puma):
    """With a 3 cm margin no crossing of the walled-off world keeps it: strictly (the margin as
    ``min_clearance``) the goal is unreachable; by default the crossing keeps 2 mm, the path
    says so, and PyBullet finds the arm at least that far from every obstacle."""
    margin = 0.03
    chain = build_chain(puma.robot, sphere_margin=margin)
    with Planner(chain=chain, cells=32, min_clearance=margin) as strict:
        strict.set_world(WALLED)
        strict.set_goal(GOAL)
        with pytest.raises(Unreachable):
            strict.plan(START)
    with Planner(chain=chain, cells=32) as p, BulletWorld(chain) as bullet:
        for k, v in WALLED.items():
            bullet.put(k, v)
        p.set_world(WALLED)
        p.set_goal(GOAL)
        r = p.plan(START, until="converged")
        assert r.reached and r.clearance == pytest.approx(DEFAULT_MIN_CLEARANCE)
        over = [
            (a, b)
            for a, b in itertools.pairwise(r.waypoints)
            if not _in_free_cells(p.occupied, p.grid, a, b)
        ]
        close = p.ends.close_model()
        assert all(close.segment_free(a, b) for a, b in over)
        assert not all(p.ends.model().segment_free(a, b) for a, b in over)
        assert bullet.path_contacts(p.trajectory(r.waypoints).q) == 0
        # PyBullet's convex solver reports distances to about a millimetre
        assert (
            _exact_clearance(bullet, r.waypoints, np.radians(0.25)) > DEFAULT_MIN_CLEARANCE - 1e-3
        )


def test_the_chain_through_a_component_is_as_short_as_dijkstra_finds(puma):
    rng = np.random.default_rng(3)
    with Planner(chain=puma, cells=24) as p:
        occupied = rng.uniform(size=p.grid.cells) < 0.3
        inside = ~occupied
        free = np.argwhere(inside)
        for _ in range(5):
            a, b = (tuple(int(v) for v in c) for c in free[rng.choice(len(free), 2)])
            optimum = dijkstra_length(occupied, p.grid.widths, a, b)
            if not np.isfinite(optimum):
                continue
            chain = shortest_chain(p.grid, inside, a, b)
            assert tuple(chain[0]) == a and tuple(chain[-1]) == b
            assert inside[tuple(chain.T)].all()
            assert np.abs(np.diff(chain, axis=0)).max() == 1  # touching cells
            steps = np.linalg.norm(np.diff(chain, axis=0) * p.grid.widths, axis=1).sum()
            assert abs(steps - optimum) < 1e-9
