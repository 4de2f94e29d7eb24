"""The configuration space: obstacles by id and the occupancy grid they make.

Each obstacle is rasterized on its own and remembered as the set of cells it occupies, with a
per-cell count of obstacles. Putting, moving or removing one obstacle then touches only the cells
of that obstacle, and the grid equals a rasterization from scratch (tested). Every change reports
which cells became occupied and which became free: the warm start needs exactly that. A change
may wait for its cells (``put_many``'s ``defer``, planning/standing.py): its obstacles are held
at once, and every reader of the cells has them counted first (``settle``).
"""

from __future__ import annotations

import logging
import time
from collections.abc import Callable, Mapping
from dataclasses import dataclass, field

import numpy as np

from neuroplan.service.cspace.cloud_cells import exact_cells
from neuroplan.service.cspace.grid import Grid, unique_cells
from neuroplan.service.cspace.obstacles import Obstacle, parse_obstacle
from neuroplan.service.robot.chain import PlanningChain
from neuroplan.service.robot.link_distance import LinkDistances
from neuroplan.service.robot.self_collision import SelfPairs, fixed_link_spheres

log = logging.getLogger(__name__)


@dataclass
class CSpaceChange:
    """Flat cell indices whose occupancy flipped in one change."""

    occupied: np.ndarray = field(default_factory=lambda: np.empty(0, dtype=np.int64))
    freed: np.ndarray = field(default_factory=lambda: np.empty(0, dtype=np.int64))
    seconds: float = 0.0
    deferred: bool = False  # the obstacles are held, their cells wait (``CSpace.settle``)

    @property
    def empty(self) -> bool:
        return self.occupied.size == 0 and self.freed.size == 0


def table_bytes(cells: tuple[int, ...], chain: PlanningChain) -> int:
    """What the rasterizer tabulates of ``chain`` on a grid of ``cells`` (``check_fits``)."""
    from neuroplan.kernels.occupancy import OccupancyRaster
    from neuroplan.kernels.sphere_rows import table_bytes as rows_bytes

    return rows_bytes(cells, len(chain.sphere_radius), OccupancyRaster.LEVELS)


class CSpace:
    """``allowed_contacts``: obstacle id -> links that obstacle may touch (ignored for it);
    ``own``: the link pairs of the arm checked against each other (their cells are occupied
    like an obstacle's, whatever the world holds); ``meshes``: where those of the robot's
    links are measured exactly (planning/self_gaps.py), as every cell is for a pair whose
    relative pose no grid joint changes."""

    def __init__(
        self,
        chain: PlanningChain,
        grid: Grid,
        allowed_contacts: dict[str, list[str]] | None = None,
        own: SelfPairs | None = None,
        meshes: LinkDistances | None = None,
    ):
        from neuroplan.kernels import runtime

        runtime.init()
        self.grid = grid
        self.own = own
        self.meshes = meshes
        self.count = np.zeros(grid.size, dtype=np.int32)
        self._use_chain(chain)
        self.count[self._own_cells] += 1
        self.allowed_contacts = {k: set(v) for k, v in (allowed_contacts or {}).items()}
        self.obstacles: dict[str, Obstacle] = {}
        self._cells: dict[str, np.ndarray] = {}
        self._stale: set[str] = set()  # obstacles put or removed, their cells not yet counted
        self.unchecked = 0  # changes applied without a ``defer`` check (planning/standing.py)
        self.on_settled: Callable[[CSpaceChange], object] | None = None  # what ``settle`` changed
        self.touching: dict[str, list[str]] = {}  # obstacle id -> fixed links it touches
        self.raw_grid = False  # loaded as cells (load_grid): no obstacle geometry behind it
        self.revision = 0  # counts every change; what caches of this world are keyed on
        self._labels: tuple[int, np.ndarray] | None = None  # (revision, labels)
        self._occupied: tuple[int, np.ndarray] | None = None  # (revision, occupancy)

    def _use_chain(self, chain: PlanningChain) -> None:
        from neuroplan.kernels.occupancy import OccupancyRaster

        self.chain = chain
        self.raster = OccupancyRaster(
            self.grid.lower,
            self.grid.widths,
            self.grid.cells,
            chain.origins,
            chain.axes,
            chain.sphere_segment,
            chain.sphere_center,
            chain.sphere_radius,
        )
        self._own_cells = self._self_contacts()

    def _self_contacts(self) -> np.ndarray:
        """Cells where the arm may touch itself: pairs of moving links, and moving links
        against those no joint moves (rasterized as obstacles made of their spheres)."""
        if self.own is None:
            return np.empty(0, dtype=np.int64)
        chain = self.chain
        from neuroplan.kernels.self_contact import self_contacts

        pairs = self.own.sphere_pairs(chain)
        rigid = self._rigid_pairs(pairs)
        if rigid:
            assert self.meshes is not None
            middle = (self.grid.lower + self.grid.upper) / 2  # any cell: the pose is the same
            apart = self.meshes.between(chain.full_configuration(middle), rigid, cap=0.01)
            if np.any(apart <= 0):
                touching = [p for p, d in zip(rigid, apart, strict=True) if d <= 0]
                log.warning("the arm touches itself wherever the grid joints are: %s", touching)
                return np.arange(self.grid.size, dtype=np.int64)
            links = chain.sphere_link
            keep = [(links[a], links[b]) not in set(rigid) for a, b in pairs]
            pairs = pairs[np.array(keep, dtype=bool)]
        parts = [self_contacts(self.raster, pairs, chain.sphere_margin)]
        for link in sorted(set(chain.fixed_link)):
            checked = self.own.against_fixed(chain, link)
            if checked.any():
                parts.append(self.raster.rasterize(fixed_link_spheres(chain, link), ~checked))
        return unique_cells(np.concatenate(parts))

    def _rigid_pairs(self, pairs: np.ndarray) -> list[tuple[str, str]]:
        """The robot link pairs among the sphere ``pairs`` and the unresolved ones that no
        grid joint moves apart (on one segment of a chain whose carried joints are held at one
        value): one exact measurement decides them for every cell."""
        chain, meshes = self.chain, self.meshes
        if meshes is None or any(hi > lo for lo, hi in chain.carried.values()):
            return []
        links, seg = chain.sphere_link, chain.sphere_segment
        rigid = {(links[a], links[b]) for a, b in pairs if seg[a] == seg[b]}
        segment = {name: s for name, (s, _) in chain.link_segment.items()}
        assert self.own is not None
        rigid |= {  # those the spheres cannot tell apart too
            (a, b) for a, b in self.own.unresolved if a in segment and segment[a] == segment.get(b)
        }
        return sorted(p for p in rigid if meshes.has(p[0]) and meshes.has(p[1]))

    def close(self) -> None:
        if self.meshes is not None:
            self.meshes.close()

    @property
    def own_cells(self) -> int:
        """How many cells the arm's own links make occupied."""
        return int(self._own_cells.size)

    def rechain(
        self, chain: PlanningChain, obstacles: dict[str, Obstacle] | None = None
    ) -> CSpaceChange:
        """The obstacles (these ``obstacles`` where given) rasterized for another chain of the
        same grid joints: the carried joints' interval moved, or the arm holds other objects;
        a raw grid has no obstacles to rasterize again."""
        self._use_chain(chain)
        if self.raw_grid:
            return CSpaceChange()
        world: dict[str, Obstacle | dict] = dict(self.obstacles if obstacles is None else obstacles)
        return self.replace_all(world, reuse=False)

    @property
    def occupied(self) -> np.ndarray:
        """Boolean occupancy, shape grid.cells, C order; computed once a revision (every
        plan reads it several times), read-only."""
        self.settle()
        if self._occupied is None or self._occupied[0] != self.revision:
            occupied = (self.count > 0).reshape(self.grid.cells)
            occupied.flags.writeable = False  # shared by every reader of this revision
            self._occupied = (self.revision, occupied)
        return self._occupied[1]

    def component_labels(self) -> np.ndarray:
        """The free cells' connected components (0: occupied), as the field's wave spreads:
        through faces, edges and corners."""
        self.settle()
        if self._labels is None or self._labels[0] != self.revision:
            from scipy import ndimage

            structure = np.ones((3,) * self.grid.dof, dtype=bool)
            self._labels = (self.revision, ndimage.label(~self.occupied, structure=structure)[0])
        return self._labels[1]

    def _apply(self, add: np.ndarray, remove: np.ndarray) -> CSpaceChange:
        """One cell count added for each entry of ``add`` and taken for each of ``remove``
        (several obstacles' cells: an index may repeat); the cells whose occupancy flipped."""
        self.revision += 1
        before = self.count > 0
        n, dtype = self.count.size, self.count.dtype
        self.count += np.bincount(add, minlength=n).astype(dtype)
        self.count -= np.bincount(remove, minlength=n).astype(dtype)
        after = self.count > 0
        flipped = np.flatnonzero(after != before)
        return CSpaceChange(flipped[after[flipped]], flipped[before[flipped]])

    def excluded(self, obstacle_id: str) -> np.ndarray | None:
        """Which spheres ``obstacle_id`` may touch (its allowed links), or None."""
        links = self.allowed_contacts.get(obstacle_id)
        if not links:
            return None
        return np.array([link in links for link in self.chain.sphere_link], dtype=bool)

    def _rasterize_all(self, obstacles: dict[str, Obstacle]) -> dict[str, np.ndarray]:
        """Each obstacle's cells, all rasterized together: through its distance field where it
        has one, the field's band then decided on its points (cspace/cloud_cells.py)."""
        exclude = {k: self.excluded(k) for k in obstacles}
        cells = self.raster.rasterize_many(
            [(o.raster_primitives, exclude[k], o.field) for k, o in obstacles.items()]
        )
        return {
            k: exact_cells(self.raster, c, o, exclude[k])
            for (k, o), c in zip(obstacles.items(), cells, strict=True)
        }

    def fixed_contacts(self, obstacle_id: str, obstacle: Obstacle) -> list[str]:
        allowed = self.allowed_contacts.get(obstacle_id, set())
        touched = self.chain.fixed_links_touched(obstacle.distance)
        return [link for link in touched if link not in allowed]

    def put(self, obstacle_id: str, obstacle: Obstacle | dict) -> CSpaceChange:
        """Add or replace one obstacle; only its old and new cells are touched."""
        return self.put_many({obstacle_id: obstacle})

    def put_many(
        self,
        obstacles: Mapping[str, Obstacle | dict],
        drop: tuple[str, ...] = (),
        defer: Callable[[dict[str, Obstacle]], bool] | None = None,
    ) -> CSpaceChange:
        """Add or replace these obstacles (and remove those of ``drop``) in one change,
        rasterized together: parsed first, so a bad one changes nothing; only their old and
        new cells are counted again (a cell in both nets out), and one held with the same
        geometry keeps its cells (a sensor publishing every obstacle each frame).

        ``defer``: asked with the obstacles to rasterize; where it says so, the obstacles are
        held at once and their cells wait for ``settle`` (an empty change, ``deferred``)."""
        parsed = {
            k: o if isinstance(o, Obstacle) else parse_obstacle(o) for k, o in obstacles.items()
        }
        t0 = time.perf_counter()
        moved = {k: o for k, o in parsed.items() if not self._holds(k, o)}
        later = defer is not None and bool(moved or drop) and defer(moved)
        for k in drop:
            del self.obstacles[k]
            self.touching.pop(k, None)
        for k, o in moved.items():
            self.obstacles[k] = o
            touched = self.fixed_contacts(k, o)
            self.touching.pop(k, None)
            if touched:
                self.touching[k] = touched
        self._stale |= {*drop, *moved}
        if later:
            self.revision += 1  # the obstacles changed (what reads them), not the cells yet
            log.debug("obstacles %s: held, their cells wait", ", ".join(moved) or "(removed)")
            return CSpaceChange(deferred=True)
        self.unchecked += bool(moved)  # a removal only frees cells
        change = self._rasterize_stale()
        change.seconds = time.perf_counter() - t0
        log.debug(
            "obstacles %s: +%d -%d cells in %.1f ms",
            ", ".join(moved) or "(unchanged)",
            change.occupied.size,
            change.freed.size,
            change.seconds * 1e3,
        )
        return change

    @property
    def pending(self) -> bool:
        """Whether a deferred change's cells are still to be counted (``settle``)."""
        return bool(self._stale)

    def settle(self) -> None:
        """Rasterize what deferred changes left (``put_many``'s ``defer``), the change to
        ``on_settled``. Every reader of the cells settles first."""
        if self._stale:
            t0 = time.perf_counter()
            change = self._rasterize_stale()
            log.debug(
                "waiting cells counted: +%d -%d in %.1f ms",
                change.occupied.size,
                change.freed.size,
                (time.perf_counter() - t0) * 1e3,
            )
            if self.on_settled is not None:
                self.on_settled(change)

    def clear_of(self, cells: np.ndarray, obstacles: dict[str, Obstacle]) -> bool:
        """Whether none of ``obstacles`` would make any of the flat ``cells`` occupied."""
        if not obstacles or cells.size == 0:
            return True
        coords = np.stack(np.unravel_index(cells, self.grid.cells), axis=1)
        items = [(o.raster_primitives, self.excluded(k), o.field) for k, o in obstacles.items()]
        return not self.raster.cells_hit(coords, items).any()

    def _rasterize_stale(self) -> CSpaceChange:
        """The cells of every obstacle put or removed since they were last rasterized."""
        stale, self._stale = self._stale, set()
        new = self._rasterize_all({k: self.obstacles[k] for k in stale if k in self.obstacles})
        empty = np.empty(0, dtype=np.int64)
        old = [self._cells.pop(k, empty) for k in stale]
        self._cells.update(new)
        return self._apply(np.concatenate([empty, *new.values()]), np.concatenate([empty, *old]))

    def remove(self, obstacle_id: str) -> CSpaceChange:
        if obstacle_id not in self.obstacles:
            raise KeyError(obstacle_id)
        return self.put_many({}, drop=(obstacle_id,))

    def replace_all(
        self,
        obstacles: dict[str, Obstacle | dict],
        reuse: bool = True,
        defer: Callable[[dict[str, Obstacle]], bool] | None = None,
    ) -> CSpaceChange:
        """Replace the whole world: parse everything first, so a bad entry changes nothing.
        With ``reuse`` (off when the chain changed) it is one ``put_many`` (``defer`` as
        there): an obstacle held under the same id with the same geometry keeps its cells,
        so a world message where a few obstacles moved rasterizes only those, all together,
        and touches only their cells."""
        parsed = {
            k: o if isinstance(o, Obstacle) else parse_obstacle(o) for k, o in obstacles.items()
        }
        if reuse and not self.raw_grid:
            drop = tuple(k for k in self.obstacles if k not in parsed)
            return self.put_many(parsed, drop=drop, defer=defer)
        t0 = time.perf_counter()
        fresh = self._rasterize_all(parsed)
        before = self.count > 0
        self.count[:] = 0
        self.count[self._own_cells] += 1
        self.obstacles, self._cells, self._stale = {}, {}, set()
        self.unchecked += 1
        self.raw_grid = False
        self.revision += 1
        contacts = {}
        for k, o in parsed.items():
            touched = self.fixed_contacts(k, o)
            if touched:
                contacts[k] = touched
            self.count[fresh[k]] += 1
            self.obstacles[k] = o
            self._cells[k] = fresh[k]
        after = self.count > 0
        self.touching = contacts
        return CSpaceChange(
            np.flatnonzero(after & ~before),
            np.flatnonzero(before & ~after),
            time.perf_counter() - t0,
        )

    def _holds(self, obstacle_id: str, obstacle: Obstacle) -> bool:
        """Whether ``obstacle_id`` is held with this very geometry (so the same cells)."""
        held = self.obstacles.get(obstacle_id)
        return (
            held is not None
            and held.shape == obstacle.shape
            and all(
                _same(getattr(held, name), getattr(obstacle, name))
                for name in ("primitives", "coarse", "field")
            )
        )

    def load_grid(self, occupied: np.ndarray) -> CSpaceChange:
        """Replace the world by a raw occupancy grid (synthetic worlds: mazes, benchmarks)."""
        occupied = np.asarray(occupied, dtype=bool)
        if occupied.shape != self.grid.cells:
            raise ValueError(f"occupancy shape {occupied.shape} != grid {self.grid.cells}")
        before = self.count > 0
        after = occupied.reshape(-1)
        self.count = after.astype(np.int32)
        self.obstacles = {}
        self._cells = {}
        self._stale = set()
        self.unchecked += 1
        self.touching = {}
        self.raw_grid = True
        self.revision += 1
        return CSpaceChange(np.flatnonzero(after & ~before), np.flatnonzero(before & ~after))


def _same(a: np.ndarray | None, b: np.ndarray | None) -> bool:
    if a is None or b is None:
        return a is b
    return a.shape == b.shape and bool(np.array_equal(a, b))
