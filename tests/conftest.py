import numpy as np
import pytest
from neuroplan.service.cspace.grid import Grid
from neuroplan.service.cspace.obstacles import primitive_sdf
from neuroplan.service.robot.chain import build_chain
from neuroplan.service.robot.urdf import load_robot


@pytest.fixture(scope="session")
def puma():
    return build_chain(load_robot("puma560"))


@pytest.fixture(scope="session")
def planar():
    return build_chain(load_robot("planar2"))


def brute_force_occupancy(chain, grid: Grid, primitives: np.ndarray) -> np.ndarray:
    """NumPy reference: the same conservative rule evaluated cell by cell, no culling."""
    centres = grid.centres().reshape(-1, grid.dof)
    reach = chain.sphere_radius + chain.sphere_lever @ (grid.widths / 2)
    occ = np.zeros(len(centres), dtype=bool)
    for n, q in enumerate(centres):
        occ[n] = np.any(primitive_sdf(primitives, chain.sphere_centers(q)) <= reach)
    return occ


def random_world(rng: np.random.Generator, n: int, planar: bool = False) -> dict:
    """Random boxes, spheres and capsules around a robot's workspace."""
    world = {}
    for i in range(n):
        kind = rng.choice(["box", "sphere", "capsule"])
        r = rng.uniform(0.5, 1.4)
        ang = rng.uniform(-np.pi, np.pi)
        z = 0.0 if planar else rng.uniform(0.2, 1.3)
        c = [r * np.cos(ang), r * np.sin(ang), z]
        if kind == "box":
            q = rng.normal(size=4)
            world[f"o{i}"] = {
                "shape": "box",
                "center": c,
                "half_extents": rng.uniform(0.03, 0.15, 3).tolist(),
                "quat": (q / np.linalg.norm(q)).tolist(),
            }
        elif kind == "sphere":
            world[f"o{i}"] = {"shape": "sphere", "center": c, "radius": rng.uniform(0.03, 0.15)}
        else:
            d = rng.normal(size=3) * 0.15
            if planar:
                d[2] = 0
            world[f"o{i}"] = {
                "shape": "capsule",
                "p0": (np.array(c) - d).tolist(),
                "p1": (np.array(c) + d).tolist(),
                "radius": rng.uniform(0.02, 0.08),
            }
    return world
