"""A cloud's cells exactly as one ball a point would make them, at the cost of its distance field.

The distance field finds a cloud's cells with one look-up a test, but its bound is loose by up
to a few voxels, and loosest beside the field's box (a person's cylinder leaves the box's
corners empty): cells a band wider than the balls. The band is decided on the points: the
field's cells are tested sphere by sphere between the field's lower and upper bounds
(kernels/cloud_band.py), and only the pairs between them ask the cloud's k-d tree for the exact
distance (Obstacle.within). So a cloud costs its field, a pass over the field's cells and a
query a pair in the band, never a test a point.
"""

from __future__ import annotations

import numpy as np

from neuroplan.kernels.cloud_band import HIT, UNDECIDED, band_tests
from neuroplan.kernels.occupancy import OccupancyRaster
from neuroplan.service.cspace.obstacles import Obstacle


def exact_cells(
    raster: OccupancyRaster,
    cells: np.ndarray,
    obstacle: Obstacle,
    exclude: np.ndarray | None = None,
) -> np.ndarray:
    """Of ``cells`` (sorted flat indices its field made occupied), those the obstacle's own
    primitives occupy: the cell test of each sphere on the exact distance."""
    if cells.size == 0 or obstacle.coarse is None:
        return cells
    coords = np.array(np.unravel_index(cells, tuple(raster.cells))).T
    assert obstacle.field is not None
    status, centres, limit = band_tests(raster, coords, obstacle.coarse, obstacle.field, exclude)
    hit = np.any(status == HIT, axis=1)
    pending = (status == UNDECIDED) & ~hit[:, None]
    if pending.any():
        decided = np.zeros_like(pending)
        decided[pending] = obstacle.within(centres[pending], limit[pending])
        hit |= decided.any(axis=1)
    return cells[hit]
