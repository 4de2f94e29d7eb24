"""World families and kinds of change for ``bench_peers``: a benchmark no one setting is tuned to.

Families (the PUMA 560, its shoulder 0.672 m above the base):

* ``today``: six obstacles 0.5-1.4 m from the base's axis, many beyond reach (the old worlds);
* ``clutter4``, ``clutter8``, ``clutter12``: that many obstacles 0.35-0.95 m from the shoulder,
  all within reach (boxes of 3-12 cm half extents, spheres of 4-12 cm, capsules);
* ``large``: four obstacles of up to 25 cm, 0.45-1.1 m from the shoulder;
* ``narrow``: two tall boxes 0.5-0.7 m from the base with a gap just wider than the forearm
  between them, and two small obstacles.

Changes, each applied to the converged field of the problem's world: a 4 cm sphere dropped on
the path (``drop``), the obstacle nearest the path's middle moved 5 cm towards it (``move``),
the three nearest moved 5 cm together (``cluster``), and a 12 cm sphere sweeping across the
path's middle in five 15 cm steps, each step replanned warm from the one before (``sweep``).
Each is put obstacle by obstacle, as a client publishing one message per obstacle does: the
cluster's three PUTs as one burst, which the service's loop takes together and applies as one
change (``Planner.put_obstacles``); ``cluster_world`` is the cluster published as one world
message (the whole world, three of its obstacles moved), as a perception system publishing its
world each frame does.
"""

from __future__ import annotations

import numpy as np

from tests.support.oracles import random_world

SHOULDER = np.array([0.0, 0.0, 0.672])
FAMILIES = ("today", "clutter4", "clutter8", "clutter12", "large", "narrow")
CHANGES = ("drop", "move", "cluster", "sweep", "cluster_world")
SWEEP_STEPS, SWEEP_STEP, SWEEP_RADIUS = 5, 0.15, 0.12


def _direction(rng: np.random.Generator) -> np.ndarray:
    v = rng.normal(size=3)
    return v / np.linalg.norm(v)


def _around_shoulder(rng: np.random.Generator, near: float, far: float) -> np.ndarray:
    """A point ``near``-``far`` m from the shoulder, above the floor."""
    while True:
        c = SHOULDER + rng.uniform(near, far) * _direction(rng)
        if c[2] > 0.05:
            return c


def _obstacle(rng: np.random.Generator, centre: np.ndarray, small: float, big: float) -> dict:
    kind = rng.choice(["box", "sphere", "capsule"])
    if kind == "box":
        q = rng.normal(size=4)
        return {
            "shape": "box",
            "center": centre.tolist(),
            "half_extents": rng.uniform(small, big, 3).tolist(),
            "quat": (q / np.linalg.norm(q)).tolist(),
        }
    if kind == "sphere":
        return {"shape": "sphere", "center": centre.tolist(), "radius": rng.uniform(small, big)}
    d = _direction(rng) * rng.uniform(small, 1.5 * big)
    return {
        "shape": "capsule",
        "p0": (centre - d).tolist(),
        "p1": (centre + d).tolist(),
        "radius": rng.uniform(small / 2, big / 2),
    }


def _placed(rng: np.random.Generator, near: float, far: float, small: float, big: float) -> dict:
    """An obstacle ``near``-``far`` m from the shoulder, its sizes ``small``-``big`` m."""
    return _obstacle(rng, _around_shoulder(rng, near, far), small, big)


def family_world(family: str, rng: np.random.Generator, link_width: float) -> dict:
    """One world of ``family``; ``link_width``: the forearm's width (its spheres' diameter),
    which the narrow passage's gap just exceeds."""
    if family == "today":
        return random_world(rng, 6)
    if family.startswith("clutter"):
        n = int(family.removeprefix("clutter"))
        return {
            f"o{i}": _obstacle(rng, _around_shoulder(rng, 0.35, 0.95), 0.03, 0.12) for i in range(n)
        }
    if family == "large":
        return {
            f"o{i}": _obstacle(rng, _around_shoulder(rng, 0.45, 1.1), 0.08, 0.25) for i in range(4)
        }
    if family == "narrow":
        a, r = rng.uniform(-np.pi, np.pi), rng.uniform(0.5, 0.7)
        radial = np.array([np.cos(a), np.sin(a), 0.0])
        across = np.array([-np.sin(a), np.cos(a), 0.0])
        gap, half = link_width + 0.03, np.array([0.08, 0.15, 0.45])
        world = {}
        for side, name in ((-1, "left"), (1, "right")):
            centre = r * radial + side * (gap / 2 + half[1]) * across + [0, 0, 0.6]
            yaw = np.array([0.0, 0.0, np.sin(a / 2), np.cos(a / 2)])  # its x along ``radial``
            world[name] = {
                "shape": "box",
                "center": centre.tolist(),
                "half_extents": half.tolist(),
                "quat": yaw.tolist(),
            }
        for i in range(2):
            world[f"o{i}"] = _placed(rng, 0.35, 0.95, 0.03, 0.08)
        return world
    raise ValueError(f"unknown family {family!r}; expected one of {', '.join(FAMILIES)}")


def centre_of(o: dict) -> np.ndarray:
    if o["shape"] == "capsule":
        return (np.array(o["p0"]) + np.array(o["p1"])) / 2
    return np.array(o["center"])


def moved(o: dict, step: np.ndarray) -> dict:
    out = dict(o)
    if o["shape"] == "capsule":
        out["p0"] = (np.array(o["p0"]) + step).tolist()
        out["p1"] = (np.array(o["p1"]) + step).tolist()
    else:
        out["center"] = (np.array(o["center"]) + step).tolist()
    return out


def change_steps(kind: str, world: dict, hand: np.ndarray, rng: np.random.Generator) -> list:
    """The change as steps, each the obstacles (id -> message) put in it; ``hand``: the flange
    halfway along the converged path."""

    def towards(points: list[np.ndarray], by: float) -> np.ndarray:
        d = hand - np.mean(points, axis=0)
        return d / max(float(np.linalg.norm(d)), 1e-9) * by

    by_distance = sorted(world, key=lambda k: float(np.linalg.norm(centre_of(world[k]) - hand)))
    if kind == "drop":
        return [{"dropped": {"shape": "sphere", "center": hand.tolist(), "radius": 0.04}}]
    if kind == "move":
        k = by_distance[0]
        return [{k: moved(world[k], towards([centre_of(world[k])], 0.05))}]
    if kind in ("cluster", "cluster_world"):
        ks = by_distance[:3]
        step = towards([centre_of(world[k]) for k in ks], 0.05)
        return [{k: moved(world[k], step) for k in ks}]
    if kind == "sweep":
        d = _direction(rng)
        centres = [hand + (i - SWEEP_STEPS // 2) * SWEEP_STEP * d for i in range(SWEEP_STEPS)]
        return [
            {"sweeper": {"shape": "sphere", "center": c.tolist(), "radius": SWEEP_RADIUS}}
            for c in centres
        ]
    raise ValueError(f"unknown change {kind!r}")


def apply_change(p, kind: str, world: dict, puts: dict) -> None:
    """One step of a change to planner ``p``, whose world is ``world`` before it."""
    if kind == "cluster_world":
        p.set_world({**world, **puts})
    else:
        p.put_obstacles(puts)
