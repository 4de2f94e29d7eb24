"""Independent oracles for paths: Dijkstra on the same 3^K-1 grid, PyBullet along a path."""

import itertools

import numpy as np
from scipy.sparse import coo_matrix
from scipy.sparse.csgraph import dijkstra

from neuroplan.service.cspace.grid import Grid
from neuroplan.service.cspace.obstacles import primitive_sdf


def grid_graph(occupied: np.ndarray, widths: np.ndarray):
    """Free cells joined to their 3^K-1 free neighbours, edge length = centre distance."""
    shape = occupied.shape
    index = np.arange(occupied.size).reshape(shape)
    rows, cols, data = [], [], []
    for off in itertools.product((-1, 0, 1), repeat=len(shape)):
        if not any(off):
            continue
        src = tuple(slice(max(0, -o), n - max(0, o)) for o, n in zip(off, shape, strict=True))
        dst = tuple(slice(max(0, o), n - max(0, -o)) for o, n in zip(off, shape, strict=True))
        ok = ~occupied[src] & ~occupied[dst]
        rows.append(index[src][ok])
        cols.append(index[dst][ok])
        data.append(np.full(ok.sum(), np.linalg.norm(np.array(off) * widths)))
    rows, cols, data = map(np.concatenate, (rows, cols, data))
    return coo_matrix((data, (rows, cols)), shape=(occupied.size, occupied.size)).tocsr()


def dijkstra_length(occupied, widths, start_cell, goal_cell) -> float:
    """Shortest cell-centre path length (radians); inf when unreachable."""
    graph = grid_graph(occupied, widths)
    s = np.ravel_multi_index(tuple(start_cell), occupied.shape)
    g = np.ravel_multi_index(tuple(goal_cell), occupied.shape)
    return float(dijkstra(graph, indices=g)[s])


def cell_path_length(cells: np.ndarray, widths: np.ndarray) -> float:
    return float(np.linalg.norm(np.diff(cells, axis=0) * widths, axis=1).sum())


def brute_force_occupancy(chain, grid: Grid, primitives: np.ndarray) -> np.ndarray:
    """NumPy reference: the same conservative rule evaluated cell by cell, no culling."""
    centres = grid.centres().reshape(-1, grid.dof)
    occ = np.zeros(len(centres), dtype=bool)
    for n, q in enumerate(centres):
        reach = chain.sphere_radius + chain.axis_distances(q) @ (grid.widths / 2)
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
