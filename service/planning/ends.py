"""Exact starts and goals: a configuration is refused only when it collides itself.

Cells are conservative, so a configuration the arm can really hold may lie in an occupied cell.
Such a configuration is checked in the planner's own geometric model (the spheres covering the
URDF, keeping only the planner's ``min_clearance`` when it lies closer than the margin) and,
when free, joined to a nearby free cell by a straight joint-space motion (or, turning carried
joints, one joint at a time) certified collision-free by conservative advancement: from x,
every sphere's centre moves by at most sum_j r_j(x) |dq_j| (service/robot/chain.py), so a step
that keeps that below the sphere's clearance cannot touch anything (planning/sphere_model.py).
The field then plans from and to the joined cell.
"""

from __future__ import annotations

from collections.abc import Callable
from dataclasses import dataclass

import numpy as np

from neuroplan.service.cspace.grid import OutOfRangeError
from neuroplan.service.planning.carried import CarriedJoints, CarryBasis
from neuroplan.service.planning.errors import OutOfRange, PlanningError, Unreachable
from neuroplan.service.planning.sphere_model import MIN_CLEARANCE, SphereModel
from neuroplan.service.robot.chain import PlanningChain
from neuroplan.service.robot.self_collision import SelfPairs

JOIN_RADIUS = 6  # cells (Chebyshev) searched around an end for a free cell to join
JOIN_TRIES = 48  # the nearest free candidates whose segment is tried
# Metres of clearance a path still keeps where it passes closer than the margin (an end that
# lies that close, a passage no path with the margin reaches): PyBullet's geometry and the
# covering's differ by about a millimetre (docs/performance.md), so touching is not decided at
# the spheres' own surface.
DEFAULT_MIN_CLEARANCE = 2e-3


@dataclass(frozen=True)
class Anchor:
    """Where an exact configuration meets the field: ``cell``, and ``via``, the centre of that
    cell when ``q`` itself lies outside it (joined by a certified segment)."""

    q: np.ndarray
    cell: tuple[int, ...]
    via: np.ndarray | None = None
    revision: int = -1  # the configuration space's revision it was anchored in
    # corners of the certified join between q and via, when it is not one straight motion
    through: tuple[np.ndarray, ...] = ()
    # metres from every obstacle (beyond the covering spheres) its join was certified to keep,
    # where less than the margin; None: the margin
    clearance: float | None = None


def least_clearance(*kept: float | None) -> float | None:
    """The least of the clearances given (None among them: the margin, kept); None when all
    keep the margin."""
    return min((c for c in kept if c is not None), default=None)


def join_candidates(
    occupied: np.ndarray, grid, q: np.ndarray, labels=None, label=None, tries: int = JOIN_TRIES
):
    """The ``tries`` free cells within ``JOIN_RADIUS`` of q's cell nearest it, nearest centre
    first (joint space); only those of component ``label`` when one is given."""
    home = np.array(grid.cell_of(q))
    lo = np.maximum(home - JOIN_RADIUS, 0)
    hi = np.minimum(home + JOIN_RADIUS + 1, np.array(grid.cells))
    box = tuple(slice(int(a), int(b)) for a, b in zip(lo, hi, strict=True))
    free = ~occupied[box]
    if labels is not None and label is not None:
        free &= labels[box] == label
    cells = np.argwhere(free) + lo
    if cells.size == 0:
        return []
    dist = np.linalg.norm(grid.centre(cells) - q, axis=1)
    order = np.argsort(dist, kind="stable")[:tries]
    return [tuple(int(v) for v in cells[i]) for i in order]


def _shortened(model: SphereModel, q: np.ndarray, waypoints: np.ndarray, reach: int = 4) -> int:
    """How many waypoints after q a certified segment from q may skip (0: none), trying the
    farthest first: the join's detour through its cell's centre is mostly not needed."""
    for k in range(min(reach, len(waypoints) - 1), 0, -1):
        if model.segment_free(q, waypoints[k]):
            return k - 1
    return 0


def join_ends(
    model: SphereModel, waypoints: np.ndarray, start: Anchor, goal: Anchor | None
) -> np.ndarray:
    """The exact ends put back on a path between joined cells, each by its certified
    segment, skipping the cell centres a certified segment does not need (``goal`` None: the
    path does not reach the goal yet)."""
    if start.via is None and (goal is None or goal.via is None):
        return waypoints
    if start.via is not None:
        waypoints = np.vstack([start.q, *start.through, waypoints])
        skip = _shortened(model, start.q, waypoints)
        waypoints = np.delete(waypoints, range(1, 1 + skip), axis=0)
    if goal is not None and goal.via is not None:
        back = np.vstack([goal.q, *goal.through, waypoints[::-1]])
        skip = _shortened(model, goal.q, back)
        waypoints = np.delete(back, range(1, 1 + skip), axis=0)[::-1]
    keep = np.r_[True, np.any(np.diff(waypoints, axis=0) != 0, axis=1)]
    return waypoints[keep]


class EndAnchors:
    """Anchors the planner's ends in its current world; the sphere model is rebuilt only when
    the configuration space changed.

    Configurations are over every joint the path moves (``chain``); the field's side of a join
    has the carried joints within the current basis (planning/carried.py), so a carried joint
    outside it turns along the certified join."""

    def __init__(
        self,
        grid,
        cspace,
        carried: CarriedJoints,
        basis: Callable[[], CarryBasis | None],
        min_clearance: float | None = None,
    ):
        """``min_clearance``: metres an end closer than the margin, or a crossing where none
        keeps it (planning/crossing.py), still keeps; the margin itself: never closer; None:
        ``DEFAULT_MIN_CLEARANCE`` (the margin where that is less)."""
        margin = carried.chain.sphere_margin
        if min_clearance is None:
            min_clearance = min(DEFAULT_MIN_CLEARANCE, margin)
        if not isinstance(min_clearance, int | float) or not 0.0 <= min_clearance <= margin:
            raise ValueError(
                f"min_clearance must lie within [0, sphere_margin = {margin:g}] metres, "
                f"not {min_clearance!r}"
            )
        self.grid, self.cspace = grid, cspace
        self.carried, self.basis = carried, basis
        self.min_clearance = min_clearance
        self._models: dict[float, SphereModel] = {}  # by shrink, for one revision
        self._revision = -1

    @property
    def chain(self) -> PlanningChain:
        """Every joint the path moves, and what the arm holds (``CarriedJoints.chain``)."""
        return self.carried.chain

    @property
    def own(self) -> SelfPairs | None:
        """The pairs the arm is checked against itself with (``CSpace.own``)."""
        return self.cspace.own

    def model(self) -> SphereModel:
        """The sphere model of the current world, margin included."""
        return self.sphere_model(0.0)

    def close_model(self) -> SphereModel:
        """The sphere model keeping only ``min_clearance``: where a path may pass closer."""
        return self.sphere_model(max(self.chain.sphere_margin - self.min_clearance, 0.0))

    def sphere_model(self, shrink: float) -> SphereModel:
        """The sphere model of the current world, its spheres ``shrink`` metres smaller (the
        margin is part of their radii), built once for each revision of the world."""
        if self._revision != self.cspace.revision:
            self._models, self._revision = {}, self.cspace.revision
        if shrink not in self._models:
            self._models[shrink] = SphereModel(
                self.chain,
                self.cspace.obstacles,
                shrink,
                self.cspace.allowed_contacts,
                self.own,
                self.cspace.meshes,
            )
        return self._models[shrink]

    def cell_of(self, q: np.ndarray, what: str) -> tuple[int, ...]:
        """q's grid cell; OutOfRange when q has the wrong length or lies outside the grid's
        ranges or a carried joint's limits."""
        c = self.chain
        q = np.asarray(q, dtype=float)
        if q.shape != (c.dof,) or not np.all(np.isfinite(q)):
            raise OutOfRange(f"{what}: expected {c.dof} finite joint values, got {q.tolist()}")
        outside = [
            f"{c.planned[i]} = {q[i]:.4g} not in [{c.lower[i]:.4g}, {c.upper[i]:.4g}]"
            for i in self.carried.carried_index
            if not c.lower[i] <= q[i] <= c.upper[i]
        ]
        if outside:
            raise OutOfRange(f"{what}: outside the joint ranges: {'; '.join(outside)}")
        try:
            return self.grid.cell_of(self.carried.grid_part(q))
        except OutOfRangeError as exc:
            raise OutOfRange(f"{what}: {exc}") from None

    def _joint_by_joint(
        self, model: SphereModel, q: np.ndarray, via: np.ndarray
    ) -> tuple[np.ndarray, ...] | None:
        """A turn of the carried joints one at a time, the wrist's first or the one nearest
        the base first, each move certified; its corners, or None when neither order is."""
        moving = [int(i) for i in self.carried.carried_index if q[i] != via[i]]
        for order in (moving[::-1], moving):
            corners, x = [], q.copy()
            for i in order:
                y = x.copy()
                y[i] = via[i]
                if not model.segment_free(x, y):
                    break
                corners.append(y)
                x = y
            else:
                return tuple(corners[:-1])  # the last corner is via itself
        return None

    def check(self, q: np.ndarray, what: str, error: type[PlanningError]) -> None:
        """OutOfRange or ``error`` unless q could be a path's end: in range and clear itself
        (whether it joins the field depends on the goal's cells when joints are carried)."""
        self.cell_of(q, what)
        self.clear(q, what, error)

    def clear(self, q: np.ndarray, what: str, error: type[PlanningError]) -> SphereModel:
        """``error`` unless q itself is clear of the world and the arm; the sphere model its
        joins are certified in (keeping only ``min_clearance`` when q lies closer than the
        margin)."""
        model = self.model()
        contact = model.contact(q)
        margin = self.chain.sphere_margin
        if contact is not None and contact.depth < margin - self.min_clearance - MIN_CLEARANCE:
            model, contact = self.close_model(), None
        if contact is not None:
            raise error(
                f"{what} {np.round(q, 4).tolist()} rad collides: {contact.describe()} (the "
                f"planner's spheres, {margin * 1e3:g} mm margin included, "
                f"{self.min_clearance * 1e3:g} mm kept at the least)"
            )
        return model

    def anchor(
        self,
        q: np.ndarray,
        what: str,
        error: type[PlanningError],
        component: Callable[[], tuple[np.ndarray, int]] | None = None,
        tries: int = JOIN_TRIES,
    ) -> Anchor:
        """q's own free cell, or a free cell (of the component ``component()`` names: labels
        and label, asked only when a join is needed) joined to q by a certified segment.
        Raises ``error`` when q itself collides, ``Unreachable`` when no join is found.

        An end closer to an obstacle than the margin is not refused: an obstacle that came
        that close does not freeze the arm where it would be hit next, and a grasp lies close
        to its table. It is joined by a segment certified against the spheres keeping only
        ``min_clearance``, which still cover the links."""
        q = np.asarray(q, dtype=float)
        cell = self.cell_of(q, what)
        basis = self.basis()
        carried = self.carried.carried_part(q)
        inside = basis.clamp(carried) if basis is not None else carried
        turns = not np.array_equal(inside, carried)
        occupied = self.cspace.occupied
        if not occupied[cell] and not turns:
            return Anchor(q, cell, None, self.cspace.revision)
        where = f"{what} {np.round(q, 4).tolist()} rad"
        if self.cspace.raw_grid:  # no geometry to check against: the cell is all we know
            raise error(f"{where} lies in an occupied cell {list(cell)}")
        model = self.clear(q, what, error)
        grid_q = self.carried.grid_part(q)
        vias = [(cell, grid_q)] if turns and not occupied[cell] else []
        labels, label = component() if component is not None else (None, None)
        vias += [
            (c, self.grid.centre(c))
            for c in join_candidates(occupied, self.grid, grid_q, labels, label, tries)
        ]
        close = model.clearance if model.clearance < self.chain.sphere_margin else None
        for c, point in vias:
            via = self.carried.compose(point, inside)
            if model.segment_free(q, via):
                return Anchor(q, c, via, self.cspace.revision, clearance=close)
        if turns and not occupied[cell]:
            via = self.carried.compose(grid_q, inside)
            through = self._joint_by_joint(model, q, via)
            if through is not None:
                return Anchor(q, cell, via, self.cspace.revision, through, close)
        within = " in the other end's component" if label is not None else ""
        turning = " with the carried joints turned into the field's interval" if turns else ""
        raise Unreachable(
            f"{where} is collision-free, but no certified straight motion joins it to a free "
            f"cell within {JOIN_RADIUS} cells{within}{turning}"
        )
