"""Running every kernel a planner uses once, on a probe, so that they compile before the first
real request (``warm_up``)."""

from __future__ import annotations

import time
from typing import TYPE_CHECKING

import numpy as np

from neuroplan.service.cspace.grid import Grid
from neuroplan.service.cspace.obstacles import parse_obstacle
from neuroplan.service.cspace.occupancy import CSpace
from neuroplan.service.robot.chain import PlanningChain

if TYPE_CHECKING:
    from neuroplan.kernels.field import ActivityField
    from neuroplan.service.planning.planner import Planner


def warm_up(planner: Planner) -> float:
    """Compile every kernel of ``planner`` before its first real request: a fresh machine
    compiles for tens of seconds, and the offline cache makes later starts fast. Leaves the
    planner as it was (its goal kept, a zero field); returns the seconds it took."""
    t0 = time.perf_counter()
    exercise_kernels(planner.field, planner.cspace, planner.cspace.chain, planner.grid, planner.mu)
    planner.field.set_target(planner.goal_cells)
    planner.restart()
    return time.perf_counter() - t0


def exercise_kernels(
    field: ActivityField, cspace: CSpace, chain: PlanningChain, grid: Grid, mu: float
) -> None:
    """Each field and rasterizer kernel, for both buffer orders, on a probe sphere and the
    middle cell. The cells it marks it frees again; the field's activity and target are
    left for the caller to reset."""
    from neuroplan.kernels.self_contact import self_contacts

    cell = tuple(g // 2 for g in grid.cells)
    probe = {
        "shape": "sphere",
        "center": chain.sphere_centers(grid.centre(cell))[-1].tolist(),
        "radius": 0.05,
    }
    touched = cspace.raster.rasterize(parse_obstacle(probe).primitives)
    # the arm against itself, which a held object checks even where the arm's links are not
    self_contacts(cspace.raster, np.array([[0, len(chain.sphere_radius) - 1]]))
    free = touched[~cspace.occupied.reshape(-1)[touched]][:1]
    field.set_cells(free, 1)
    field.set_cells(free, 0)
    if cspace.occupied[cell]:
        return
    flat = np.array([grid.flat(cell)])
    field.set_target(cell)
    field.reset()
    for _ in range(3):
        field.step(mu)
        field.ascend(cell)
        field.chain_is_clear(cell)
        field.predict_stale_share(flat)
        field.invalidate(flat)
        field.index_forest()  # and the same through the numbered forest, with a root
        beside = np.array([grid.flat(cell), 0])  # the first cell: one no activity reached
        field.predict_stale_share(beside)
        field.invalidate(beside)
        field.scheduled_blocks(cell, 1)
        field.reach_distance(cell, 1)
        field.zero_cells(flat)
        field.encoded_slice(cell[0])
