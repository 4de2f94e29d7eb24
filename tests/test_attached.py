"""Held objects: covered by their spheres, kept clear of the world and of the arm in every free
cell (PyBullet is the oracle), picked from the world and placed back where the arm holds them,
and refused, changing nothing, when the write is wrong."""

from __future__ import annotations

import numpy as np
import pytest

from neuroplan.service.cspace.held import covering, parse_attached
from neuroplan.service.planning.errors import InvalidObstacle
from neuroplan.service.planning.planner import Planner
from neuroplan.service.robot.geometry import quat_matrix
from neuroplan.service.runtime.core import ServiceCore
from neuroplan.service.runtime.limits import Limits
from neuroplan.service.view.bullet_world import BulletWorld

from .test_service_core import CELLS, KEYS, START, Transport

BOX = {"shape": "box", "center": [0.0, 0.0, 0.2], "half_extents": [0.05, 0.05, 0.2]}
HELD = {"link": "flange", **BOX}


def _inside_some(points: np.ndarray, centres: np.ndarray, radii: np.ndarray) -> np.ndarray:
    d = np.linalg.norm(points[:, None] - centres[None], axis=2)
    return np.any(d <= radii[None] + 1e-9, axis=1)


def test_the_spheres_of_a_held_object_contain_all_of_it():
    rng = np.random.default_rng(0)
    quat = np.array([0.2, -0.3, 0.1, 0.9]) / np.linalg.norm([0.2, -0.3, 0.1, 0.9])
    box = {"shape": "box", "center": [0.1, -0.2, 0.3], "half_extents": [0.02, 0.07, 0.2]}
    centres, radii = covering({**box, "quat": quat.tolist()})
    local = rng.uniform(-1, 1, (20_000, 3)) * box["half_extents"]
    corners = np.array(np.meshgrid(*[[-1, 1]] * 3)).reshape(3, -1).T * box["half_extents"]
    pts = np.vstack([local, corners]) @ quat_matrix(quat).T + box["center"]
    assert _inside_some(pts, centres, radii).all()
    assert radii.max() < 0.03  # split finer than its shortest side, not one fat ball
    cap = {"shape": "capsule", "p0": [0, 0, 0], "p1": [0.1, 0.2, -0.1], "radius": 0.03}
    centres, radii = covering(cap)
    t = rng.uniform(0, 1, (5000, 1))
    direction = rng.normal(size=(5000, 3))
    direction *= rng.uniform(0, 0.03, (5000, 1)) / np.linalg.norm(direction, axis=1)[:, None]
    pts = t * np.array(cap["p1"]) + direction
    assert _inside_some(pts, centres, radii).all()


@pytest.mark.parametrize(
    ("msg", "field"),
    [
        ({"shape": "plane", "point": [0, 0, 0], "normal": [0, 0, 1], "link": "flange"}, "shape"),
        (BOX, "link"),
        ({**HELD, "allowed_contacts": "link6"}, "allowed_contacts"),
        ({**HELD, "half_extents": [0.05, -1, 0.2]}, "half_extents"),
    ],
)
def test_a_malformed_held_object_names_its_field(msg, field):
    with pytest.raises(InvalidObstacle) as info:
        parse_attached("box", msg)
    assert info.value.field == field


@pytest.fixture(scope="module")
def planner():
    p = Planner("puma560", cells=CELLS)
    yield p
    p.close()


@pytest.fixture
def core(planner):
    planner.hold(())
    planner.set_world({})
    planner.clear_goal()
    yield ServiceCore(planner, "puma560", 1, 60.0, 3600.0, Limits())


def test_free_cells_keep_the_held_box_clear_of_the_world_and_the_arm(planner):
    """Every configuration sampled in a free cell is free in PyBullet with the box on the
    flange, and the box occupies cells the bare arm left free."""
    table = {"shape": "box", "center": [0.45, 0.0, 0.35], "half_extents": [0.25, 0.4, 0.02]}
    planner.hold(())
    planner.set_world({"table": table})
    bare = planner.occupied.copy()
    held = parse_attached("box", HELD)
    planner.hold((held,))
    occupied = planner.occupied
    assert occupied.sum() > bare.sum() and not (bare & ~occupied).any()
    rng = np.random.default_rng(3)
    with BulletWorld(planner.chain) as bullet:
        bullet.put("table", table)
        bullet.attach(held)
        free = boxed = 0
        for q in rng.uniform(planner.lower, planner.upper, (600, 3)):
            hits = bullet.contacts(q)
            boxed += any(oid == "attached/box" for oid, _ in hits)
            if not occupied[planner.grid.cell_of(q)]:
                free += 1
                assert not hits, (q, hits)
    assert free > 100 and boxed > 50  # both kinds were sampled


def test_picking_and_placing_through_the_core(core):
    t = Transport(core)
    p = core.planner
    t.put(KEYS.state, {"q": START})
    with BulletWorld(p.chain) as bullet:  # where PyBullet puts the flange at the state
        bullet.set_configuration(np.array(START))
        pos, orn = bullet.link_pose("flange")
    where = np.array(pos) + quat_matrix(orn) @ np.array(BOX["center"])
    t.put(KEYS.obstacle("box"), {**BOX, "center": where.tolist(), "quat": list(orn)})
    out = t.put(KEYS.attachment("box"), HELD, "c/1")
    assert [m["outcome"] for s, m in out if s == "outcomes"] == ["accepted"]
    world = _world(t)
    assert "box" not in world["obstacles"]
    assert world["attached"]["box"]["link"] == "flange"
    assert world["attached"]["box"]["half_extents"] == BOX["half_extents"]
    t.put(KEYS.state, {"q": [0.4, -0.3, 0.2]})  # moved while holding it
    t.put(KEYS.attachment("box"), None)
    world = _world(t)
    assert not world["attached"]
    with BulletWorld(p.chain) as bullet:
        bullet.set_configuration(np.array([0.4, -0.3, 0.2]))
        pos, orn = bullet.link_pose("flange")
    centre = np.array(pos) + quat_matrix(orn) @ np.array(BOX["center"])
    assert np.linalg.norm(np.array(world["obstacles"]["box"]["center"]) - centre) < 0.01
    t.put(KEYS.attachment("box"), HELD)
    t.put(KEYS.state, None)
    out = t.put(KEYS.attachment("box"), None)
    (outcome,) = [m for s, m in out if s == "outcomes"]
    assert outcome["outcome"] == "accepted" and "dropped" in outcome["detail"]
    assert "box" not in _world(t)["obstacles"]


def _world(t: Transport) -> dict:
    t.get(KEYS.world)
    return t.replies[-1][1]


@pytest.mark.parametrize(
    ("key", "msg", "code"),
    [
        ("attached/box", {**HELD, "link": "hand"}, "unknown_link"),
        ("attached/box", {**HELD, "link": "base_link"}, "invalid"),
        ("attached/box", {**HELD, "allowed_contacts": ["finger"]}, "unknown_link"),
        ("attached/box", {**HELD, "shape": "voxels"}, "invalid"),
        ("attached/other", None, "unknown_attached"),
        ("obstacles/box", BOX, "held"),
    ],
)
def test_a_wrong_attachment_changes_nothing(core, key, msg, code):
    t = Transport(core)
    t.put(KEYS.attachment("box"), HELD)
    p = core.planner
    version, held, occupied = p.world_version, dict(p.attached), p.occupied.copy()
    out = t.put(f"{KEYS.obstacles.rsplit('/', 1)[0]}/{key}", msg)
    (outcome,) = [m for s, m in out if s == "outcomes"]
    assert (outcome["outcome"], outcome["code"]) == ("rejected", code), outcome
    assert [m["code"] for s, m in out if s == "events"] == [code]
    assert p.world_version == version and p.attached == held
    assert (p.occupied == occupied).all()
