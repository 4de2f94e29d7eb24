"""The grid's cells split in two along every joint, for deciding cells where whole cells close
a gap.

A cell's test inflates each sphere by what the cell's configurations can move it, which grows
with the cell's width: a gap a little wider than a link can close on a grid that is fine
everywhere else. Testing the 2^K half cells of a cell instead, each with half the inflation,
and calling the cell free when every half cell is, keeps the guarantee (every configuration of
the cell is in a half cell whose test covers it) and frees such cells. The half cells are
the cells of a grid of twice the cells over the same ranges: the same rasterizer, split once.
"""

from __future__ import annotations

from typing import TYPE_CHECKING

import numpy as np

from neuroplan.service.cspace.grid import Grid
from neuroplan.service.robot.chain import PlanningChain

if TYPE_CHECKING:
    from neuroplan.kernels.occupancy import OccupancyRaster


def raster(grid: Grid, chain: PlanningChain, split: int) -> OccupancyRaster:
    """The rasterizer of ``grid``'s cells, each split ``split`` times along every joint."""
    from neuroplan.kernels.occupancy import OccupancyRaster

    return OccupancyRaster(
        grid.lower,
        np.asarray(grid.widths) / split,
        tuple(split * n for n in grid.cells),
        chain.origins,
        chain.axes,
        chain.sphere_segment,
        chain.sphere_center,
        chain.sphere_radius,
    )


def cells_of(half: np.ndarray, grid: Grid) -> np.ndarray:
    """The sorted flat indices of ``grid``'s cells holding the half cells ``half`` (flat
    indices of the grid split twice)."""
    coords = np.array(np.unravel_index(half, tuple(2 * n for n in grid.cells))) // 2
    return np.unique(np.ravel_multi_index(tuple(coords), grid.cells))
