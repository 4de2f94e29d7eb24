"""Compiling every kernel a planner uses before the first real request: a fresh machine
compiles for tens of seconds, and the offline cache makes later starts fast."""

from __future__ import annotations

import time
from typing import TYPE_CHECKING

import numpy as np

from neuroplan.service.cspace.obstacles import parse_obstacle

if TYPE_CHECKING:
    from neuroplan.service.planning.planner import Planner


def compile_kernels(planner: Planner) -> float:
    """Run each field and rasterizer kernel, for both buffer orders, on a probe; leaves the
    planner as it was (its goal kept, a zero field). Returns the seconds it took."""
    p = planner
    t0 = time.perf_counter()
    cell = tuple(g // 2 for g in p.grid.cells)
    probe = {
        "shape": "sphere",
        "center": p.chain.sphere_centers(p.grid.centre(cell))[-1].tolist(),
        "radius": 0.05,
    }
    touched = p.cspace.raster.rasterize(parse_obstacle(probe).primitives)
    free = touched[~p.cspace.occupied.reshape(-1)[touched]][:1]
    p.field.set_cells(free, 1)
    p.field.set_cells(free, 0)
    if not p.cspace.occupied[cell]:
        flat = np.array([p.grid.flat(cell)])
        p.field.set_target(cell)
        p.field.reset()
        for _ in range(3):
            p.field.step(p.mu)
            p.field.ascend(cell)
            p.field.predict_stale_share(flat)
            p.field.invalidate(flat)
            p.field.scheduled_blocks()
            p.field.reach_distance(cell, 1)
            p.field.zero_cells(flat)
            p.field.encoded_slice(cell[0])
    p.field.set_target(p.goal_cell)
    p._restart()
    return time.perf_counter() - t0
