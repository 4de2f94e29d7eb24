"""The path the last plan returned, kept so that a change away from it is answered at once.

A world change cannot make a path invalid when no obstacle it puts may occupy a cell the
path's segments lie in: the path was valid in the world before, the obstacles the change
keeps are the same, and those it removes only free cells. Testing the cells a path spans is
the cell test alone (``OccupancyRaster.cells_hit``), a small part of rasterizing the obstacles
over the whole grid. Such a change is held at once with its cells left for later
(``CSpace.settle``), and a plan from the same start to the same goal before then answers with
the kept path: what a client waits for is the answer, and the rasterization follows it.

A segment along which a carried joint leaves the interval the cells hold it in (a join to an
exact end, planning/carried.py), where the cells say nothing, is checked as it was certified:
by the sphere model, against the obstacles put.
"""

from __future__ import annotations

import dataclasses
from dataclasses import dataclass, field

import numpy as np

from neuroplan.service.cspace.grid import Grid, unique_cells
from neuroplan.service.cspace.obstacles import Obstacle
from neuroplan.service.cspace.occupancy import CSpace
from neuroplan.service.planning.basis import BasisChoice
from neuroplan.service.planning.carried import CarriedJoints
from neuroplan.service.planning.result import PlanResult
from neuroplan.service.planning.sphere_model import SphereModel

SMALL_BOX = 4  # cells a side up to which the boxes are spanned all at once


def spanned_cells(grid: Grid, waypoints: np.ndarray, spans: np.ndarray | None = None) -> np.ndarray:
    """Flat indices of the closed cells each segment between consecutive waypoints (those
    ``spans`` flags, default all) lies in: for a step between the centres of two touching
    cells, those two (it meets any other only at their shared face, edge or corner); for any
    other segment, the box of cells its ends span."""
    top = np.array(grid.cells) - 1
    index = np.clip(np.floor((waypoints - grid.lower) / grid.widths).astype(int), 0, top)
    spans = np.ones(len(index) - 1, dtype=bool) if spans is None else spans
    lo, hi = np.minimum(index[:-1], index[1:]), np.maximum(index[:-1], index[1:])
    centred = np.all(waypoints == grid.centre(index), axis=1)
    boxed = spans & ~(centred[:-1] & centred[1:] & np.all(hi - lo <= 1, axis=1))
    small = boxed & np.all(hi - lo < SMALL_BOX, axis=1)  # a shortcut, an exact end's segment
    offsets = np.indices((SMALL_BOX,) * grid.dof).reshape(grid.dof, -1).T
    boxes = lo[small, None, :] + offsets
    ends = np.concatenate([index[:-1][spans], index[1:][spans], np.empty((0, grid.dof), int)])
    parts = [ends, boxes[np.all(boxes <= hi[small, None, :], axis=-1)]]
    parts += [  # the rest (a long certified join), box by box
        np.stack(np.meshgrid(*map(np.arange, a, b + 1), indexing="ij"), -1).reshape(-1, grid.dof)
        for a, b in zip(lo[boxed & ~small], hi[boxed & ~small], strict=True)
    ]
    return unique_cells(np.ravel_multi_index(tuple(np.concatenate(parts).T), grid.cells))


@dataclass
class StandingPath:
    """The last plan's path, its start, and (once a change asks) the cells it spans."""

    grid: Grid
    cspace: CSpace
    carried: CarriedJoints
    bases: BasisChoice  # its ``current``: the carried joints' interval the cells hold
    enabled: bool
    start: np.ndarray | None = None
    result: PlanResult | None = None
    _unchecked: int = -1  # ``cspace.unchecked`` when the path was kept
    # the cells the path's segments lie in, and the segments the cells do not hold (joins)
    _support: tuple[np.ndarray, np.ndarray] | None = field(default=None, repr=False)

    def kept(self, start: np.ndarray, result: PlanResult) -> PlanResult:
        """``result``, planned from ``start``, is the path a change must leave clear."""
        self.start, self.result, self._support = np.array(start, dtype=float), result, None
        self._unchecked = self.cspace.unchecked
        return result

    def drop(self) -> None:
        """No path stands: the goal changed."""
        self.result = self._support = None

    @property
    def _stands(self) -> bool:
        """A path planned to the goal, valid in the world as it is (every change since it was
        kept checked against it)."""
        return (
            self.enabled
            and self.result is not None
            and self.result.reached
            and self._unchecked == self.cspace.unchecked
        )

    def admits(self, obstacles: dict[str, Obstacle]) -> bool:
        """Whether putting ``obstacles`` leaves the kept path valid (so their cells may
        wait): ``CSpace.put_many``'s ``defer``."""
        if not self._stands:
            return False
        assert self.result is not None
        if self._support is None:
            self._support = self._support_of(self.result.waypoints)
        cells, joins = self._support
        if not self.cspace.clear_of(cells, obstacles):
            return False
        if len(joins) == 0 or not obstacles:
            return True
        allowed = self.cspace.allowed_contacts
        model = SphereModel(self.carried.chain, obstacles, allowed_contacts=allowed)
        return all(model.segment_free(a, b) for a, b in joins)

    def _support_of(self, waypoints: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
        """The cells of the segments whose carried joints stay in the cells' interval, and
        the other segments (pairs of waypoints)."""
        basis, carried = self.bases.current, self.carried.carried_part(waypoints)
        inside = np.ones(len(waypoints), dtype=bool)
        if basis is not None:
            inside = np.all((carried >= basis.lower) & (carried <= basis.upper), axis=1)
        held = inside[:-1] & inside[1:]
        cells = spanned_cells(self.grid, self.carried.grid_part(waypoints), held)
        return cells, np.stack([waypoints[:-1][~held], waypoints[1:][~held]], axis=1)

    def answer(self, start: np.ndarray, until: str, world_version: int) -> PlanResult | None:
        """The kept path as the plan from ``start`` in the world of ``world_version``, while
        the cells of a change it admitted wait; None otherwise, or for another start or a
        converged plan (which the field must give)."""
        if not (self._stands and self.cspace.pending and until == "valid"):
            return None
        if self.start is None or not np.array_equal(start, self.start):
            return None
        assert self.result is not None
        return dataclasses.replace(
            self.result,
            world_version=world_version,
            iterations_to_valid=0,
            converged=False,
            iterations_since_change=0,
            timings={"evolve": 0.0, "extract": 0.0},
            kept=True,
        )
