"""Exact starts and goals: a configuration is refused only when it collides itself.

Cells are conservative, so a configuration the arm can really hold may lie in an occupied cell.
Such a configuration is checked in the planner's own geometric model (the spheres covering the
URDF, margin included) and, when free, joined to a nearby free cell by a straight joint-space
motion certified collision-free by conservative advancement: from x, every sphere's centre
moves by at most sum_j r_j(x) |dq_j| (service/robot/chain.py), so a step that keeps that below
the sphere's clearance cannot touch anything. The field then plans from and to the joined cell.
"""

from __future__ import annotations

from collections.abc import Callable
from dataclasses import dataclass

import numpy as np

from neuroplan.service.cspace.grid import OutOfRangeError
from neuroplan.service.cspace.obstacles import Obstacle, primitive_sdf
from neuroplan.service.planning.errors import OutOfRange, PlanningError, Unreachable
from neuroplan.service.robot.chain import PlanningChain

JOIN_RADIUS = 6  # cells (Chebyshev) searched around an end for a free cell to join
JOIN_TRIES = 48  # the nearest free candidates whose segment is tried
MIN_CLEARANCE = 1e-4  # metres: closer than this counts as touching (advancement would crawl)
MAX_STEPS = 4000


@dataclass(frozen=True)
class Anchor:
    """Where an exact configuration meets the field: ``cell``, and ``via``, the centre of that
    cell when ``q`` itself lies outside it (joined by a certified segment)."""

    q: np.ndarray
    cell: tuple[int, ...]
    via: np.ndarray | None = None
    revision: int = -1  # the configuration space's revision it was anchored in


@dataclass(frozen=True)
class Contact:
    link: str
    obstacle: str
    depth: float  # metres the sphere (margin included) reaches into the obstacle


class SphereModel:
    """The planner's collision model for one world: its spheres against its obstacles."""

    def __init__(
        self,
        chain: PlanningChain,
        obstacles: dict[str, Obstacle],
        shrink: float = 0.0,
        allowed_contacts: dict[str, set[str]] | None = None,
    ):
        self.chain = chain
        self.ids = list(obstacles)
        self.prims = [obstacles[k].primitives for k in self.ids]
        self.radius = chain.sphere_radius - shrink
        allowed = allowed_contacts or {}
        links = np.array(chain.sphere_link)
        # (S, obstacles): the pairs whose contact is allowed never count
        self.ignored = np.array(
            [np.isin(links, list(allowed.get(k, ()))) for k in self.ids]
        ).T.reshape(len(links), len(self.ids))

    def distances(self, q: np.ndarray) -> np.ndarray:
        """(S, obstacles) signed distances from the sphere centres, less their radii."""
        centres = self.chain.sphere_centers(q)
        out = np.empty((len(centres), len(self.prims)))
        for k, prims in enumerate(self.prims):
            out[:, k] = primitive_sdf(prims, centres) - self.radius
        out[self.ignored] = np.inf
        return out

    def contact(self, q: np.ndarray) -> Contact | None:
        """The deepest contact at q, or None when q is collision-free in this model."""
        if not self.prims:
            return None
        d = self.distances(q)
        s, k = np.unravel_index(int(np.argmin(d)), d.shape)
        if d[s, k] > 0:
            return None
        return Contact(self.chain.sphere_link[s], self.ids[k], float(-d[s, k]))

    def segment_free(self, a: np.ndarray, b: np.ndarray) -> bool:
        """Whether the straight motion from a to b is collision-free, certified: each step
        advances by what the smallest clearance allows under the axis-distance bound."""
        if not self.prims:
            return True
        u = np.asarray(b, dtype=float) - np.asarray(a, dtype=float)
        t = 0.0
        for _ in range(MAX_STEPS):
            x = a + t * u
            clearance = self.distances(x).min(axis=1)
            if clearance.min() <= MIN_CLEARANCE:
                return False
            speed = self.chain.axis_distances(x) @ np.abs(u)  # metres per unit t, per sphere
            with np.errstate(divide="ignore"):
                step = np.where(speed > 0, clearance / speed, np.inf).min()
            t += step
            if t >= 1.0:
                return True
        return False


def join_candidates(occupied: np.ndarray, grid, q: np.ndarray, labels=None, label=None):
    """Free cells within ``JOIN_RADIUS`` of q's cell, nearest centre first (joint space); only
    those of component ``label`` when one is given."""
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
    order = np.argsort(dist, kind="stable")[:JOIN_TRIES]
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
        waypoints = np.vstack([start.q, waypoints])
        skip = _shortened(model, start.q, waypoints)
        waypoints = np.delete(waypoints, range(1, 1 + skip), axis=0)
    if goal is not None and goal.via is not None:
        back = np.vstack([goal.q, waypoints[::-1]])
        skip = _shortened(model, goal.q, back)
        waypoints = np.delete(back, range(1, 1 + skip), axis=0)[::-1]
    keep = np.r_[True, np.any(np.diff(waypoints, axis=0) != 0, axis=1)]
    return waypoints[keep]


class EndAnchors:
    """Anchors the planner's ends in its current world; the sphere model is rebuilt only when
    the configuration space changed."""

    def __init__(self, chain: PlanningChain, grid, cspace):
        self.chain, self.grid, self.cspace = chain, grid, cspace
        self._model: SphereModel | None = None
        self._revision = -1

    def model(self) -> SphereModel:
        if self._model is None or self._revision != self.cspace.revision:
            self._model = SphereModel(
                self.chain, self.cspace.obstacles, allowed_contacts=self.cspace.allowed_contacts
            )
            self._revision = self.cspace.revision
        return self._model

    def anchor(
        self,
        q: np.ndarray,
        what: str,
        error: type[PlanningError],
        component: Callable[[], tuple[np.ndarray, int]] | None = None,
        escape: bool = False,
    ) -> Anchor:
        """q's own free cell, or a free cell (of the component ``component()`` names: labels
        and label, asked only when a join is needed) joined to q by a certified segment.
        Raises ``error`` when q itself collides, ``Unreachable`` when no join is found.

        ``escape`` (the arm's own state): an obstacle that came closer than the margin does
        not freeze the arm where it would be hit next; it may leave by a segment certified
        against the spheres without the margin, which still cover the links."""
        try:
            cell = self.grid.cell_of(q)
        except OutOfRangeError as exc:
            raise OutOfRange(f"{what}: {exc}") from None
        occupied = self.cspace.occupied
        if not occupied[cell]:
            return Anchor(q, cell, None, self.cspace.revision)
        where = f"{what} {np.round(q, 4).tolist()} rad"
        if self.cspace.raw_grid:  # no geometry to check against: the cell is all we know
            raise error(f"{where} lies in an occupied cell {list(cell)}")
        model = self.model()
        contact = model.contact(q)
        margin = self.chain.sphere_margin
        if contact is not None and escape and contact.depth < margin - MIN_CLEARANCE:
            model = SphereModel(
                self.chain, self.cspace.obstacles, margin, self.cspace.allowed_contacts
            )
            contact = None
        if contact is not None:
            raise error(
                f"{where} collides: link {contact.link} reaches {contact.depth * 1e3:.1f} mm into "
                f"obstacle {contact.obstacle!r} (the planner's spheres, margin included)"
            )
        labels, label = component() if component is not None else (None, None)
        for c in join_candidates(occupied, self.grid, q, labels, label):
            via = self.grid.centre(c)
            if model.segment_free(q, via):
                return Anchor(q, c, via, self.cspace.revision)
        within = " in the other end's component" if label is not None else ""
        raise Unreachable(
            f"{where} is collision-free, but no certified straight motion joins it to a free "
            f"cell within {JOIN_RADIUS} cells{within}"
        )
