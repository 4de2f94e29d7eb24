"""Trajectories a controller can follow: within the joint limits, at rest at both ends, and never
outside the free cells of their path (PyBullet on the URDF as the independent check)."""

import math

import numpy as np
import pytest

from neuroplan.clients.motion import sample_trajectory
from neuroplan.clients.scenarios import seed_scenario
from neuroplan.service import Planner, PlanningError
from neuroplan.service.planning.joint_limits import DEFAULT_ACCELERATION, resolve
from neuroplan.service.planning.trajectory import MAX_SAMPLES, BlendedPath
from neuroplan.service.view.bullet_world import BulletWorld

from .support.oracles import random_world

STEP = math.radians(0.25)


def _run(p: Planner, waypoints: np.ndarray, world: dict) -> tuple:
    return (p.joint_limits, p.grid, p.occupied.copy(), waypoints, p.trajectory(waypoints), world)


@pytest.fixture(scope="module")
def seed_runs():
    """The seed path with its obstacles, and paths in random worlds, with their planners'
    limits: (planner settings, waypoints, trajectory, world)."""
    out = []
    sc = seed_scenario()
    limits = {"joint1": {"velocity": 1.5, "acceleration": 3.0}}
    with Planner("puma560", cells=64, joint_limits=limits) as p:
        p.set_world(sc.obstacles)
        p.set_goal(sc.goal)
        r = p.plan(sc.start, until="converged")
        out.append(_run(p, r.waypoints, sc.obstacles))
        rng = np.random.default_rng(21)
        for _ in range(2):
            world = random_world(rng, 5)
            p.set_world(world)
            free = np.argwhere(~p.occupied)
            for _ in range(20):
                a, b = free[rng.choice(len(free), 2, replace=False)]
                p.set_goal(p.grid.centre(b))
                try:
                    r = p.plan(p.grid.centre(a))
                except PlanningError:  # an end in an occupied cell, or no route: draw again
                    continue
                if r.reached and len(r.waypoints) > 4:
                    out.append(_run(p, r.waypoints, world))
                    break
    return out


def test_every_sample_within_the_limits_and_at_rest_at_both_ends(seed_runs):
    for limits, _, _, waypoints, tr, _ in seed_runs:
        assert np.all(np.abs(tr.qd) <= limits.velocity * (1 + 1e-6))
        assert np.all(np.abs(tr.qdd) <= limits.acceleration * (1 + 1e-6))
        fd = np.diff(tr.qd, axis=0) / np.diff(tr.t)[:, None]
        assert np.all(np.abs(fd) <= limits.acceleration * 1.05), np.abs(fd).max(axis=0)
        np.testing.assert_array_equal(tr.q[0], waypoints[0])
        np.testing.assert_array_equal(tr.q[-1], waypoints[-1])
        assert not tr.qd[0].any() and not tr.qd[-1].any()
        assert np.all(np.diff(tr.t) > 0) and len(tr.t) <= MAX_SAMPLES


def test_the_trajectory_never_leaves_the_free_cells_and_never_touches(seed_runs, puma):
    with BulletWorld(puma) as bullet:
        for _, grid, occupied, _, tr, world in seed_runs:
            for k in list(bullet.bodies):
                bullet.remove(k)
            for k, o in world.items():
                bullet.put(k, o)
            message = tr.to_message()
            # densely enough that no joint moves more than 0.25 degrees between checks
            step = np.abs(np.diff(tr.q, axis=0)).max(axis=1)
            times = np.concatenate(
                [
                    np.linspace(a, b, int(np.ceil(s / STEP)) + 1)
                    for a, b, s in zip(tr.t[:-1], tr.t[1:], step, strict=True)
                ]
            )
            qs = np.array([sample_trajectory(message, t)[0] for t in times])
            cells = [grid.cell_of(q) for q in qs]
            assert not any(occupied[c] for c in cells)
            assert not any(bullet.in_collision(q) for q in qs[:: max(1, len(qs) // 400)])
            assert bullet.path_contacts(tr.q, step=STEP) == 0


def test_blends_stay_in_the_corner_cell(seed_runs):
    _, grid, _, waypoints, _, _ = seed_runs[0]
    path = BlendedPath(waypoints, grid.widths / 2)
    blends = path.blends()
    assert len(blends) > 5  # the seed path turns at many of its waypoints
    for s0, s1, corner in blends:
        assert any(np.array_equal(corner, w) for w in waypoints[1:-1])  # a waypoint's cell
        q = path(np.linspace(s0, s1, 200))
        assert np.all(np.abs(q - corner) <= grid.widths / 2 + 1e-12)  # inside that cell
    s = np.linspace(*path.path_interval, 5000)
    tangent = path(s, 1)
    jumps = np.linalg.norm(np.diff(tangent, axis=0), axis=1)
    assert jumps.max() < 0.1  # the tangent turns smoothly: no velocity jump at a corner


def test_a_moving_start_keeps_its_velocity_along_the_path(seed_runs):
    limits, grid, _, waypoints, _, _ = seed_runs[0]
    path = BlendedPath(waypoints, grid.widths / 2)
    along = path(0.0, 1) * 0.3  # 0.3 rad/s of path speed, along the first segment
    from neuroplan.service.planning.trajectory import time_parametrize

    tr = time_parametrize(waypoints, grid.widths / 2, limits, start_velocity=along)
    np.testing.assert_allclose(tr.qd[0], along, atol=1e-6)
    assert not tr.qd[-1].any()


def test_limits_come_from_the_urdf_and_the_settings(puma):
    limits = resolve(puma, None)
    assert limits.velocity.tolist() == [2.0, 2.0, 2.0]  # the PUMA URDF's <limit velocity>
    assert limits.acceleration.tolist() == [DEFAULT_ACCELERATION] * 3
    over = resolve(puma, {"joint2": {"acceleration": 0.5}}).to_message()
    assert over["joint2"] == {"velocity": 2.0, "acceleration": 0.5}
    for bad, names in (
        ({"joint9": {"velocity": 1.0}}, "joint9"),
        ({"joint1": {"velocity": 0}}, "joint_limits.joint1.velocity"),
        ({"joint1": {"speed": 1.0}}, "joint_limits.joint1"),
    ):
        with pytest.raises(ValueError, match=names):
            resolve(puma, bad)


def test_sampling_a_trajectory_returns_its_samples(seed_runs):
    tr = seed_runs[0][4]
    message = tr.to_message()
    for i in (0, len(tr.t) // 2, len(tr.t) - 1):
        q, qd = sample_trajectory(message, float(message["t"][i]))
        np.testing.assert_allclose(q, tr.q[i], atol=1e-9)
        np.testing.assert_allclose(qd, tr.qd[i], atol=1e-6)
