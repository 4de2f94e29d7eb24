"""Exact ends: a start or goal is refused only when it collides in the planner's sphere model;
otherwise it is joined to the field by a certified motion and the path ends exactly there."""

import itertools

import numpy as np
import pytest

from neuroplan.service import Planner
from neuroplan.service.planning.ends import DEFAULT_MIN_CLEARANCE
from neuroplan.service.planning.errors import GoalInCollision, StartInCollision
from neuroplan.service.planning.sphere_model import SphereModel
from neuroplan.service.robot.chain import build_chain
from neuroplan.service.view.bullet_world import BulletWorld

from .support.scenarios import SEED_GOAL

BLOCK = {"shape": "box", "center": [0.45, 0.25, 0.75], "half_extents": [0.06, 0.06, 0.25]}
STEP = np.radians(0.25)


def dense(waypoints: np.ndarray) -> np.ndarray:
    """Every configuration along the polyline, 0.25 degrees apart per joint."""
    out = [waypoints[:1]]
    for a, b in itertools.pairwise(waypoints):
        n = max(2, int(np.ceil(np.abs(b - a).max() / STEP)) + 1)
        out.append(a + (b - a) * np.linspace(0, 1, n)[1:, None])
    return np.vstack(out)


@pytest.fixture(scope="module")
def world(puma):
    """A planner with one block, and configurations whose cell is occupied but which are
    collision-free in the sphere model (what cells used to refuse)."""
    with Planner(chain=puma, cells=32) as p, BulletWorld(puma) as bullet:
        p.put_obstacle("block", BLOCK)
        bullet.put("block", BLOCK)
        model = SphereModel(puma, p.cspace.obstacles)
        rng = np.random.default_rng(19)
        near = []
        while len(near) < 6:
            q = rng.uniform(p.grid.lower, p.grid.upper)
            if p.occupied[p.grid.cell_of(q)] and model.contact(q) is None:
                near.append(q)
        yield p, bullet, model, near


def test_segment_certificate_agrees_with_dense_sampling(world):
    p, bullet, model, near = world
    rng = np.random.default_rng(3)
    certified = refused = 0
    for q in near:
        for _ in range(8):
            b = q + rng.normal(size=3) * 0.15
            b = np.clip(b, p.grid.lower, p.grid.upper)
            samples = dense(np.vstack([q, b]))
            touching = any(model.contact(x) is not None for x in samples)
            if model.segment_free(q, b):
                certified += 1
                assert not touching
                assert not any(bullet.in_collision(x) for x in samples)
            else:
                refused += touching
    assert certified > 10 and refused > 0  # both answers were exercised


def test_start_in_an_occupied_cell_is_planned_from_exactly(world):
    p, bullet, _, near = world
    p.set_goal(SEED_GOAL)
    planned = 0
    for q in near:
        r = p.plan(q)
        assert r.reached
        np.testing.assert_array_equal(r.waypoints[0], q)
        np.testing.assert_allclose(r.waypoints[-1], SEED_GOAL)
        assert not any(bullet.in_collision(x) for x in dense(r.waypoints))
        planned += 1
    assert planned == len(near)


def test_goal_in_an_occupied_cell_is_reached_exactly(world):
    p, bullet, _, near = world
    goal = near[0]
    p.set_goal(goal)
    assert p.occupied[p.grid.cell_of(goal)] and p.goal_cell != p.grid.cell_of(goal)
    r = p.plan([0.0, 0.0, 0.0])
    assert r.reached
    np.testing.assert_array_equal(r.waypoints[-1], goal)
    assert not any(bullet.in_collision(x) for x in dense(r.waypoints))


def test_a_configuration_that_collides_is_refused_naming_link_and_obstacle(world):
    p, _, model, _ = world
    rng = np.random.default_rng(4)
    while True:
        q = rng.uniform(p.grid.lower, p.grid.upper)
        if model.contact(q) is not None and model.contact(q).depth > 0.02:
            break
    with pytest.raises(StartInCollision, match=r"link \w+ reaches .* mm into obstacle 'block'"):
        p.start_cell(q)
    goal_before = p.goal_cell
    with pytest.raises(GoalInCollision, match="'block'"):
        p.set_goal(q)
    assert p.goal_cell == goal_before  # a refused goal changes nothing


def test_a_goal_joined_after_a_world_change(world):
    """A goal whose cell a new obstacle occupies is re-joined, not refused, while it stays
    collision-free itself; one the obstacle covers is refused at plan time."""
    p, bullet, _, _ = world
    p.set_goal(SEED_GOAL)
    p.plan([0.0, 0.0, 0.0])
    hand = p.chain.link_frames(np.array(SEED_GOAL))["flange"][:3, 3]
    goal_cell = p.grid.cell_of(SEED_GOAL)
    for lift in np.arange(0.06, 0.3, 0.01):  # the nearest sphere above the hand that the
        centre = hand + np.array([0.0, 0.0, lift])  # goal itself stays clear of
        near_hand = {"shape": "sphere", "center": centre.tolist(), "radius": 0.04}
        p.put_obstacle("near", near_hand)
        if SphereModel(p.chain, p.cspace.obstacles).contact(np.array(SEED_GOAL)) is None:
            break
    assert p.occupied[goal_cell]  # the goal's own cell is lost: it must be joined
    bullet.put("near", near_hand)
    try:
        r = p.plan([0.0, 0.0, 0.0])
        assert r.reached
        np.testing.assert_allclose(r.waypoints[-1], SEED_GOAL)
        assert not any(bullet.in_collision(x) for x in dense(r.waypoints))
        p.put_obstacle("near", {"shape": "sphere", "center": hand.tolist(), "radius": 0.04})
        with pytest.raises(GoalInCollision, match="collides"):
            p.plan([0.0, 0.0, 0.0])
    finally:
        p.remove_obstacle("near")
        bullet.remove("near")


def test_a_state_inside_the_margin_may_leave(world, puma):
    """An obstacle closer than the margin (but clear of the margin-free spheres) does not
    freeze the arm: the start is joined by a segment certified with what is left of it."""
    p, bullet, model, _ = world
    p.set_goal(SEED_GOAL)
    rng = np.random.default_rng(8)
    bare = SphereModel(puma, p.cspace.obstacles, shrink=puma.sphere_margin)
    found = 0
    for _ in range(4000):
        q = rng.uniform(p.grid.lower, p.grid.upper)
        c = model.contact(q)
        if c is None or c.depth > puma.sphere_margin * 0.8 or bare.contact(q) is not None:
            continue
        r = p.plan(q)
        assert r.reached
        np.testing.assert_array_equal(r.waypoints[0], q)
        assert not any(bullet.in_collision(x) for x in dense(r.waypoints))
        found += 1
        if found == 2:
            break
    assert found == 2


def test_an_end_within_the_kept_clearance_is_refused(world, puma):
    """Closer than the margin, an end still keeps ``min_clearance`` (by default
    DEFAULT_MIN_CLEARANCE): where the bare spheres clear every obstacle by less (PyBullet's
    hulls and the covering differ by about a millimetre), the start is refused, naming the
    obstacle; just outside it, it is planned from."""
    p, _, _, _ = world
    p.set_goal(SEED_GOAL)
    rng = np.random.default_rng(21)
    bare = SphereModel(puma, p.cspace.obstacles, shrink=puma.sphere_margin)
    kept = SphereModel(puma, p.cspace.obstacles, shrink=puma.sphere_margin - DEFAULT_MIN_CLEARANCE)
    seen = {"refused": 0, "planned": 0}
    for q in rng.uniform(p.grid.lower, p.grid.upper, (20000, puma.dof)):
        if bare.contact(q) is not None:
            continue
        if kept.contact(q) is not None and seen["refused"] < 2:
            with pytest.raises(StartInCollision, match="into obstacle"):
                p.start_cell(q)
            seen["refused"] += 1
        elif kept.contact(q) is None and model_depth(p, q) > 0 and seen["planned"] < 1:
            assert p.plan(q).reached
            seen["planned"] += 1
        if seen == {"refused": 2, "planned": 1}:
            break
    assert seen == {"refused": 2, "planned": 1}


def model_depth(p, q) -> float:
    """How far the margin-grown spheres reach into an obstacle at q (0: clear)."""
    c = p.ends.model().contact(q)
    return 0.0 if c is None else c.depth


def test_a_min_clearance_beyond_the_margin_is_refused_naming_it(puma):
    with pytest.raises(ValueError, match="min_clearance must lie within"):
        Planner(chain=puma, cells=8, min_clearance=puma.sphere_margin + 0.001)
    thin = build_chain(puma.robot, sphere_margin=0.001)
    with Planner(chain=thin, cells=8) as p:
        assert p.ends.min_clearance == 0.001  # the default, kept within the margin
