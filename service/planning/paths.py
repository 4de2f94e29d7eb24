"""From the field's ascent to the waypoints a client gets: straightened, with exact ends.

Every segment stays inside free cells, so the conservative occupancy's guarantee carries over
from cells to the continuous motion.
"""

from __future__ import annotations

import numpy as np

from neuroplan.service.cspace.grid import Grid
from neuroplan.service.planning.refine import shortest_in_tube


def polyline_length(points) -> float:
    """Joint-space length of a path (radians)."""
    points = np.asarray(points, dtype=float)
    return float(np.linalg.norm(np.diff(points, axis=0), axis=1).sum()) if len(points) > 1 else 0.0


def box_free(occupied: np.ndarray, a, b) -> bool:
    """Whether every cell of the box spanned by cells a and b is free."""
    lo = np.minimum(a, b)
    hi = np.maximum(a, b) + 1
    return not occupied[tuple(slice(int(x), int(y)) for x, y in zip(lo, hi, strict=True))].any()


def shortcut(occupied: np.ndarray, cells: np.ndarray, reach: int = 3) -> int:
    """How many leading cell centres the exact endpoint can skip.

    A point of cell c0 and the centre of c_j span a box of cells; when every cell of that box
    is free the straight segment between them is collision-free (the box is convex and
    conservative). Skipping the own cell's centre keeps an arm that replans every step from
    stepping back to it each time."""
    skip = 0
    for j in range(1, min(reach, len(cells) - 1) + 1):
        if box_free(occupied, cells[0], cells[j]):
            skip = j
        else:
            break
    return skip


def waypoints_along(
    occupied: np.ndarray,
    grid: Grid,
    cells: np.ndarray,
    start: np.ndarray,
    goal: np.ndarray,
    goal_cell: tuple[int, ...],
    reached: bool,
    refine_radius: int,
) -> tuple[np.ndarray, np.ndarray]:
    """The waypoints (exact start, cell centres, exact goal when reached) and the cells they
    follow, from the ascent's ``cells``."""
    if reached and tuple(cells[-1]) != goal_cell:
        # Through the goal cell's centre: a segment between centres of touching cells stays
        # inside those two cells, one from the head to an arbitrary goal point may not.
        cells = np.vstack([cells, np.array(goal_cell, dtype=cells.dtype)])
    if reached and refine_radius > 0:
        cells = shortest_in_tube(occupied, cells, grid.widths, refine_radius).astype(cells.dtype)
    centres = grid.centre(cells)[shortcut(occupied, cells) :]
    if not reached:
        return np.vstack([start, centres]), cells
    last = shortcut(occupied, cells[::-1])
    if last:
        centres = centres[: len(centres) - last]
    return np.vstack([start, centres, goal]), cells
