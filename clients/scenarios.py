"""Reusable scenarios, as protocol messages (no planner imports)."""

from __future__ import annotations

import math
from collections.abc import Callable
from dataclasses import dataclass, field


@dataclass(frozen=True)
class Scenario:
    name: str
    robot: str
    start: list[float]  # radians
    goal: list[float]
    obstacles: dict[str, dict] = field(default_factory=dict)


def open_box(centre, size, wall: float, open_axis: int = 0) -> dict[str, dict]:
    """A box open on the two faces normal to ``open_axis``: four walls as four boxes."""
    out = {}
    for axis in range(3):
        if axis == open_axis:
            continue
        for sign, side in ((-1, "lo"), (1, "hi")):
            c = list(centre)
            c[axis] += sign * (size[axis] / 2 - wall / 2)
            half = [s / 2 for s in size]
            half[axis] = wall / 2
            out[f"open_box_{'xyz'[axis]}{side}"] = {
                "shape": "box",
                "center": c,
                "half_extents": half,
                "quat": [0.0, 0.0, 0.0, 1.0],
            }
    return out


def seed_scenario(with_obstacles: bool = True) -> Scenario:
    """The seed's experiment: PUMA 560 from [0, 0, 0] to [170, -45, 80] degrees.

    The seed gives no obstacle coordinates. Ours: a box open on its two x faces, straddling the
    elbow's sweep half way along the obstacle-free path (the wall at low y cuts that path), and a
    half-space just behind the robot (x < -0.45 m), close enough to forbid the tight backward
    swings the detour would otherwise take.
    """
    obstacles: dict[str, dict] = {}
    if with_obstacles:
        obstacles.update(open_box((0.15, 0.45, 0.42), (0.36, 0.34, 0.36), wall=0.03))
        obstacles["plane"] = {
            "shape": "plane",
            "point": [-0.45, 0.0, 0.0],
            "normal": [1.0, 0.0, 0.0],
        }
    return Scenario(
        "seed" if with_obstacles else "seed-free",
        "puma560",
        [0.0, 0.0, 0.0],
        [math.radians(170), math.radians(-45), math.radians(80)],
        obstacles,
    )


def crossing_sphere(
    centre_from, centre_to, radius: float, steps: int, obstacle_id: str = "crossing"
) -> Callable[[int], dict[str, dict]]:
    """A sphere moving in a straight line over ``steps`` control steps, then resting:
    ``world_at(k)`` is what perception reports at step k ({} once it has stopped). A moving
    sphere is reported as the capsule it sweeps until the next report, as a perception layer
    that tracks velocities does: the planner's margin covers the arm's motion, not the
    obstacle's, so an obstacle reported only where it is would run into an arm that planned
    around it one step earlier."""

    def centre(k: int) -> list[float]:
        t = min(k / steps, 1.0)
        return [a + (b - a) * t for a, b in zip(centre_from, centre_to, strict=True)]

    def world_at(k: int) -> dict[str, dict]:
        if k > steps:
            return {}
        return {
            obstacle_id: {
                "shape": "capsule",
                "p0": centre(k),
                "p1": centre(k + 1),
                "radius": radius,
            }
        }

    return world_at


def seed_crossing(steps: int = 20) -> Callable[[int], dict[str, dict]]:
    """The seed's dynamic case: an 8 cm sphere crossing the obstacle-free seed path."""
    return crossing_sphere([0.1, 0.9, 0.42], [0.08, 0.33, 0.42], 0.08, steps)


@dataclass(frozen=True)
class PickAndPlace:
    """The arm picks ``object_id`` from one table, carries it past an obstacle only the held
    object would hit, and places it on another table. ``held`` is the ``attached/<id>``
    payload (the object in ``link``'s frame), ``at_pick`` the same object in the world, where
    the arm at ``pick`` holds it."""

    name: str
    robot: str
    pick: list[float]  # radians
    place: list[float]
    object_id: str
    held: dict
    at_pick: dict
    obstacles: dict[str, dict] = field(default_factory=dict)


def pick_and_place() -> PickAndPlace:
    """The PUMA 560 carries a 10 x 10 x 40 cm box hanging from its flange (the wrist held at
    zero points the flange's x axis down at both ends) a quarter turn around its base. A post
    halfway stands 20 cm into the box's sweep and 20 cm below the flange: the bare arm's path
    passes over it and drives the box through it; holding the box, the arm must lift it over.
    The box is lifted 3 cm off its table once grasped."""
    tables = {
        "pick_table": [0.417, -0.767],
        "place_table": [0.652, 0.58],
    }
    obstacles: dict[str, dict] = {
        name: {
            "shape": "box",
            "center": [x, y, 0.0675],
            "half_extents": [0.12, 0.12, 0.0675],
            "quat": [0.0, 0.0, 0.0, 1.0],
        }
        for name, (x, y) in tables.items()
    }
    obstacles["post"] = {
        "shape": "capsule",
        "p0": [0.86, -0.15, 0.0],
        "p1": [0.86, -0.15, 0.365],
        "radius": 0.04,
    }
    held = {
        "link": "flange",
        "shape": "box",
        "center": [0.21, 0.0, 0.0],
        "half_extents": [0.2, 0.05, 0.05],
    }
    at_pick = {
        "shape": "box",
        "center": [0.417, -0.767, 0.365],
        "half_extents": [0.2, 0.05, 0.05],
        "quat": [0.3044, 0.6301, -0.3107, 0.6433],
    }
    pick, place = [-0.9, -0.2, -1.35], [0.9, -0.2, -1.35]
    return PickAndPlace("pick-and-place", "puma560", pick, place, "box", held, at_pick, obstacles)
