"""A change away from the kept path is answered before its cells are counted
(planning/standing.py), and those cells follow before anything else reads the world."""

import itertools

import numpy as np
import pytest

from neuroplan.clients.motion import advance, polyline_length
from neuroplan.clients.scenarios import seed_scenario
from neuroplan.service import Planner
from neuroplan.service.cspace.grid import Grid
from neuroplan.service.cspace.obstacles import parse_obstacle
from neuroplan.service.planning.standing import spanned_cells
from neuroplan.service.view.bullet_world import BulletWorld

# Spheres within the PUMA's reach, around the seed's obstacle-free path
CANDIDATES = [
    {"shape": "sphere", "center": list(c), "radius": 0.07}
    for c in [(0.0, 0.5, 0.4), (-0.3, -0.4, 0.9), (0.4, -0.4, 0.3), (0.5, 0.2, 1.1)]
]


@pytest.fixture(scope="module")
def converged(puma):
    """A planner with the seed's obstacle-free goal, and the seed's start (each test plans
    from a field at zero: ``_fresh``)."""
    sc = seed_scenario(False)
    p = Planner(chain=puma, cells=64)
    p.set_goal(sc.goal)
    yield p, np.array(sc.start)
    p.close()


def _fresh(p: Planner, start: np.ndarray):
    """The converged path of an empty world, planned again from the field's zero."""
    p.set_world({})
    p.restart()
    return p.plan(start, until="converged")


def _field_cells(p: Planner) -> np.ndarray:
    occ = p.field.state.occ.to_numpy()
    return occ[tuple(slice(1, c + 1) for c in p.grid.cells)].astype(bool)


def _contacts(p: Planner, world: dict, waypoints: np.ndarray) -> int:
    with BulletWorld(p.chain) as bullet:
        for k, o in world.items():
            bullet.put(k, o)
        return bullet.path_contacts(waypoints)


def test_a_change_away_from_the_path_is_answered_first_and_its_cells_follow(converged):
    p, start = converged
    before = _fresh(p, start)
    spanned = spanned_cells(p.grid, before.waypoints)
    clear = [
        o
        for o in CANDIDATES
        if (cells := p.cspace.raster.rasterize(parse_obstacle(o).primitives)).size > 500
        and not np.isin(cells, spanned).any()
    ]
    assert clear, "some candidate must occupy cells, none of them the path's"
    world = {"away": clear[0]}
    version = p.world_version
    change = p.put_obstacles(world)
    assert change.deferred and p.cspace.pending
    answer = p.plan(start)
    assert p.cspace.pending, "the answer did not wait for the cells"
    np.testing.assert_array_equal(answer.waypoints, before.waypoints)
    assert answer.reached and answer.kept and answer.world_version == version + 1
    assert _contacts(p, world, answer.waypoints) == 0
    p.step(1)  # the field's next iteration counts the cells first
    assert not p.cspace.pending
    with Planner(chain=p.chain, cells=64) as scratch:
        scratch.set_world(world)
        np.testing.assert_array_equal(p.occupied, scratch.occupied)
    np.testing.assert_array_equal(_field_cells(p), p.occupied)
    again = p.plan(start, until="converged")
    assert again.reached and _contacts(p, world, again.waypoints) == 0


def test_a_change_on_the_path_is_counted_before_the_answer(converged):
    p, start = converged
    before = _fresh(p, start)
    middle = advance(before.waypoints, polyline_length(before.waypoints) / 2)
    hand = p.chain.link_frames(middle)["flange"][:3, 3]
    world = {"dropped": {"shape": "sphere", "center": hand.tolist(), "radius": 0.05}}
    change = p.put_obstacles(world)
    assert not change.deferred and not p.cspace.pending and change.occupied.size
    after = p.plan(start)
    assert after.reached and not after.kept
    assert not any(p.occupied[tuple(c)] for c in after.cells)
    assert _contacts(p, world, after.waypoints) == 0


def test_an_unchecked_change_ends_the_kept_path(converged):
    """A change that cut the path, put without a plan after it, leaves no path to answer
    with: the next change is not checked against the old one, and waits for nothing."""
    p, start = converged
    before = _fresh(p, start)
    middle = advance(before.waypoints, polyline_length(before.waypoints) / 2)
    hand = p.chain.link_frames(middle)["flange"][:3, 3]
    p.put_obstacles({"cut": {"shape": "sphere", "center": hand.tolist(), "radius": 0.05}})
    assert not p.standing.admits({})
    change = p.put_obstacles({"away": {"shape": "sphere", "center": [0, 0, 1.6], "radius": 0.05}})
    assert not change.deferred and not p.cspace.pending
    after = p.plan(start)
    assert after.reached and not any(p.occupied[tuple(c)] for c in after.cells)


def test_another_start_or_goal_waits_for_the_cells(converged):
    p, start = converged
    before = _fresh(p, start)
    spanned = spanned_cells(p.grid, before.waypoints)
    o = next(
        o
        for o in CANDIDATES
        if not np.isin(p.cspace.raster.rasterize(parse_obstacle(o).primitives), spanned).any()
    )
    assert p.put_obstacles({"away": o}).deferred
    other = p.plan(start + 0.05)
    assert not p.cspace.pending and other.reached
    np.testing.assert_allclose(other.waypoints[0], start + 0.05)
    p.put_obstacles({"away": {**o, "radius": 0.06}})
    p.set_goal(p.goal)  # the same goal set again still ends the kept path
    assert not p.cspace.pending and not p.standing.admits({})


def test_spanned_cells_hold_every_point_of_the_path_and_no_more_between_centres():
    """Every point sampled along every segment (ends, faces and corners included) lies in a
    spanned cell, for steps between touching cells' centres, shortcuts and long segments (a
    certified join); a path from centre to centre spans its own cells only."""
    grid = Grid(np.full(3, -np.pi), np.full(3, np.pi), (64, 64, 64))
    rng = np.random.default_rng(0)
    for trial in range(30):
        cells = np.cumsum(rng.integers(-1, 2, (int(rng.integers(2, 30)), 3)), axis=0) + 32
        w = grid.centre(cells)
        if trial % 3 == 0:
            np.testing.assert_array_equal(
                spanned_cells(grid, w), np.unique([grid.flat(c) for c in cells])
            )
        w[0] += rng.uniform(-0.5, 0.5, 3) * grid.widths  # an exact start in its cell
        if trial % 3 == 1:
            w[-1] = w[-2] + rng.choice([-1.0, 1.0], 3)  # a long segment to the goal
        w = np.clip(w, -np.pi, np.pi)
        spanned = set(spanned_cells(grid, w).tolist())
        for a, b in itertools.pairwise(w):
            x = (a + np.linspace(0, 1, 401)[:, None] * (b - a) - grid.lower) / grid.widths
            # each point's closed cells (several on a face, an edge or a corner): one spanned
            lows = np.clip(np.floor(x - 1e-9).astype(int), 0, 63)
            highs = np.clip(np.floor(x + 1e-9).astype(int), 0, 63)
            for low, high in zip(lows, highs, strict=True):
                around = itertools.product(
                    *(range(i, j + 1) for i, j in zip(low, high, strict=True))
                )
                assert any(grid.flat(c) in spanned for c in around)


def test_the_same_world_again_leaves_nothing_waiting(converged):
    """A sensor publishing the world it published: no change is deferred (the field is not
    told of a change with no cells to wait for)."""
    p, start = converged
    _fresh(p, start)
    world = {"far": {"shape": "sphere", "center": [0.0, 0.0, 3.0], "radius": 0.1}}
    p.set_world(world)
    p.plan(start, until="converged")
    assert p.standing.admits({})
    change = p.set_world(world)
    assert change.empty and not change.deferred and not p.cspace.pending
