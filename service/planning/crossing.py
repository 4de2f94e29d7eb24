"""Crossings: a certified straight motion over the occupied cells between two components.

A cell is occupied when any configuration in it may collide, and half a cell of the first
joints moves the wrist by centimetres. So where the arm passes between obstacles closely, the
cells can wall off a passage the collision model itself leaves open: the start's and the
goal's components of free cells fall apart although the arm could pass. When they do, pairs of
their boundary cells nearest each other in joint space are tried, each a straight motion
between the two cells' centres, certified in the planner's sphere model (margin included) by
the conservative advancement that certifies an exact end's join (planning/sphere_model.py). Where no
pair holds with the margin, they are tried again keeping only the planner's ``min_clearance``,
as an end that lies that close is joined (the path then says so: ``PlanResult.clearance``).
The first that holds joins the goal to the start's component: the goal's anchor moves to the
crossing's cell on the start's side, and its join runs back over the crossing and along the
shortest chain of free cells through the goal's own component to the goal. The field then
plans to that cell as to any joined goal, and every part of the path is certified: the free
cells, the crossing and the goal's own join.
"""

from __future__ import annotations

import numpy as np
from scipy import ndimage
from scipy.spatial import cKDTree

from neuroplan.service.cspace.grid import Grid
from neuroplan.service.cspace.occupancy import CSpace
from neuroplan.service.planning.carried import CarriedJoints
from neuroplan.service.planning.ends import Anchor, EndAnchors, least_clearance
from neuroplan.service.planning.paths import waypoints_along
from neuroplan.service.planning.refine import shortest_among
from neuroplan.service.planning.sphere_model import SphereModel

CROSSING_TRIES = 48  # pairs certified before the components count as apart
CROSSING_SPREAD = 2  # cells (Chebyshev) around a tried pair's start-side cell not tried again
MAX_CROSSING = 16  # cells: the longest crossing tried (in the grid's widest step)
PRECHECK_STEP = 0.5  # cells between the configurations tested before a crossing is certified


def candidate_pairs(grid: Grid, labels: np.ndarray, near: int, far: int) -> np.ndarray:
    """(n, 2, dof) pairs of boundary cells (touching an occupied one), one of component
    ``near`` and its nearest of ``far`` (joint space, at most ``MAX_CROSSING`` cells apart),
    nearest pairs first."""
    wall = ndimage.binary_dilation(labels == 0, structure=np.ones((3,) * labels.ndim, bool))
    mine, theirs = (np.argwhere((labels == k) & wall) for k in (near, far))
    if not len(mine) or not len(theirs):
        return np.empty((0, 2, grid.dof), dtype=int)
    bound = MAX_CROSSING * float(np.max(grid.widths))
    d, j = cKDTree(grid.centre(theirs)).query(grid.centre(mine), distance_upper_bound=bound)
    found = np.isfinite(d)
    order = np.argsort(d[found], kind="stable")
    return np.stack([mine[found][order], theirs[j[found]][order]], axis=1)


def shortest_chain(grid: Grid, inside: np.ndarray, source, target) -> np.ndarray:
    """(n, dof) the shortest chain of touching cells (faces, edges, corners; joint-space
    lengths) from ``source`` to ``target`` through the cells ``inside`` marks; both must be
    among them and connected."""
    flat = np.flatnonzero(inside)
    ends = (np.ravel_multi_index(tuple(c), grid.cells) for c in (source, target))
    found = shortest_among(flat, tuple(grid.cells), grid.widths, *ends)
    if found is None:
        raise ValueError(f"cells {list(source)} and {list(target)} are not connected")
    return found[0]


class Crossings:
    """Finds a certified crossing for a goal outside the start's component and joins the goal
    to the start's component through it; remembers where none was found, until the
    configuration space changes."""

    def __init__(self, ends: EndAnchors, refine_radius: int):
        self.ends = ends
        self.grid: Grid = ends.grid
        self.cspace: CSpace = ends.cspace
        self.carried: CarriedJoints = ends.carried
        self.refine_radius = refine_radius
        self._apart: set[tuple] = set()  # (revision, start label, goal cell, goal) found apart

    def _prechecked(self, model: SphereModel, a: np.ndarray, b: np.ndarray) -> bool:
        """Whether configurations every ``PRECHECK_STEP`` cells along a to b are clear: a
        cheap refusal of most pairs before the certification."""
        cells = np.max(np.abs(self.carried.grid_part(b - a)) / self.grid.widths)
        n = max(2, int(np.ceil(cells / PRECHECK_STEP)) + 1)
        return model.clear_at(a + (b - a) * np.linspace(0, 1, n)[1:-1, None])

    def find(
        self, pairs: np.ndarray, held: np.ndarray, model: SphereModel
    ) -> tuple[tuple[int, ...], tuple[int, ...]] | None:
        """The first of ``pairs`` (``candidate_pairs``) certified in ``model``, the carried
        joints at ``held``; None after ``CROSSING_TRIES`` pairs."""
        near_tried = np.zeros(tuple(self.grid.cells), dtype=bool)  # near a tried pair
        tries = 0
        for mine, theirs in pairs:
            if near_tried[tuple(mine)]:
                continue
            lo, hi = np.maximum(mine - CROSSING_SPREAD, 0), mine + CROSSING_SPREAD + 1
            near_tried[tuple(slice(x, y) for x, y in zip(lo, hi, strict=True))] = True
            a, b = (self.carried.compose(self.grid.centre(c), held) for c in (mine, theirs))
            if self._prechecked(model, a, b) and model.segment_free(a, b):
                return tuple(int(v) for v in mine), tuple(int(v) for v in theirs)
            tries += 1
            if tries >= CROSSING_TRIES:
                break
        return None

    def join(self, goal: Anchor, labels: np.ndarray, start_label: int) -> Anchor | None:
        """``goal`` (anchored in its own component) joined into the start's component over a
        crossing, or None when none is found."""
        key = (self.cspace.revision, start_label, goal.cell, goal.q.tobytes())
        if self.cspace.raw_grid or key in self._apart:  # no geometry: the cells are all there is
            return None
        self._apart = {k for k in self._apart if k[0] == self.cspace.revision}
        full = goal.q if goal.via is None else goal.via
        held = self.carried.carried_part(full)
        far_label = int(labels[goal.cell])
        strict, close = self.ends.model(), self.ends.close_model()
        pairs = candidate_pairs(self.grid, labels, start_label, far_label)
        pair = None
        for model in [strict] if close is strict else [strict, close]:
            pair = self.find(pairs, held, model)
            if pair is not None:
                break
        if pair is None:
            self._apart.add(key)
            return None
        near, far = pair
        chain = shortest_chain(self.grid, labels == far_label, goal.cell, far)
        back, _ = waypoints_along(
            self.cspace.occupied,
            self.grid,
            chain,
            self.carried.grid_part(full),
            self.grid.centre(far),
            far,
            True,
            self.refine_radius,
        )
        through = (
            *goal.through,
            *([] if goal.via is None else [goal.via]),
            *(self.carried.compose(p, held) for p in back[1:]),
        )
        via = self.carried.compose(self.grid.centre(near), held)
        clearance = least_clearance(goal.clearance, None if model is strict else model.clearance)
        return Anchor(goal.q, near, via, self.cspace.revision, through, clearance)
