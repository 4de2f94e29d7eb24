"""The planner library: a robot, a grid, obstacles, a goal, and the live activity field.

This is the pure core the service wraps: no transport, no viewer. Joint values are radians.
"""

from __future__ import annotations

import logging
import math
import time
from dataclasses import dataclass, field

import numpy as np
from neuroplan.clients.motion import polyline_length
from scipy import ndimage

from .chain import DEFAULT_SPHERE_MARGIN, PlanningChain, build_chain
from .cspace import CSpace, CSpaceChange
from .grid import Grid, OutOfRangeError
from .obstacles import parse_obstacle
from .refine import shortest_in_tube
from .robot import load_robot

log = logging.getLogger(__name__)


class PlanningError(Exception):
    """A request the planner cannot serve; ``code`` is the protocol's error code."""

    code = "invalid"

    def __init__(self, detail: str):
        super().__init__(detail)
        self.detail = detail


class StartInCollision(PlanningError):
    code = "start_in_collision"


class GoalInCollision(PlanningError):
    code = "goal_in_collision"


class Unreachable(PlanningError):
    code = "unreachable"


class NoGoal(PlanningError):
    code = "no_goal"


class OutOfRange(PlanningError):
    code = "out_of_range"


@dataclass(frozen=True)
class FieldParams:
    """Model parameters (seed defaults) and how the field is held."""

    a: float = 10.0
    b: float = 1.0
    c: float = 1.0
    E: float = 100.0
    mu1: float = 0.03
    d_mu: float = 0.001
    unit: str = "deg"  # unit of the distances in the weights 1/|d_ij|: "deg" or "rad"
    layout: str = "auto"  # "sparse", "dense" or "auto" (the measured default, AUTO_LAYOUT)
    block: int = 4
    converge_tol: float = 1e-7  # largest change of log-activity per iteration at convergence
    warm_start: bool = True  # keep the field across changes, invalidating only what went stale
    active_set: bool = True  # skip blocks whose neighbourhood changed less than quiet_tol
    quiet_tol: float = 1e-5  # log-activity change under which a block counts as settled
    refine_radius: int = 2  # straighten the ascent within this many cells of it (0: off)
    warm_max_stale: float = 0.35  # restart cold when a change would invalidate more than this
    # share of the cells the field has reached: refilling most of it warm costs more than a
    # cold wave (measured, README "Warm start")
    warm_refill_check: bool = True  # also restart cold when the refill is predicted to
    # compute more blocks than the last cold start did (Planner._refill_costs_more)
    warm_goal_cells: int = 2  # goal moves up to this many cells (Chebyshev) keep the field;
    # farther ones restart cold (measured: benchmarks/bench_warm.py)

    def __post_init__(self):
        for name in ("a", "b", "c", "E", "mu1", "d_mu"):
            v = getattr(self, name)
            if not (isinstance(v, (int, float)) and math.isfinite(v) and v > 0):
                raise ValueError(f"{name} must be a finite number > 0, got {v!r}")
        if self.unit not in ("deg", "rad"):
            raise ValueError("unit must be 'deg' or 'rad'")
        if self.layout not in ("auto", "sparse", "dense"):
            raise ValueError("layout must be 'auto', 'sparse' or 'dense'")


# Measured in benchmarks/bench_field.py (2 CPU cores, interleaved rounds, two runs): both
# layouts compute the same blocks (those the wave reached, while they change), so they differ
# only in what a cell read costs. Dense is faster per full iteration at 128^3 (44-71 vs 57-83
# ms; 64^3: 9.5-11.1 vs 10.3-11.9) and while the field converges (4.5-5.4 vs 5.0-6.2 ms per
# iteration); the cold seed plan is a draw (0.086-0.115 vs 0.099-0.105 s).
AUTO_LAYOUT = "dense"

# Reached cells the warm-or-cold decision samples at most: 2.5 standard errors are then at
# most 5.5% of the reached cells, so only shares that close to warm_max_stale take that many.
DECISION_SAMPLES = 512


# The refill estimate looks this far (cells) for the start's nearest reached cell: a one-thread
# scan of (2r + 1)^3 cells, 1.5 ms at 24 and 16 ms at 64 (measured at 64^3 on 2 cores); a
# start farther than this from every reached cell counts as this far.
REFILL_SEARCH_RADIUS = 24


@dataclass
class PlanResult:
    waypoints: np.ndarray  # (n, K) radians: exact start, cell centres, exact goal
    cells: np.ndarray  # (m, K) the cells of the ascent
    reached: bool
    length: float  # joint-space length of the waypoint polyline, radians
    iterations: int  # field iterations since the field last started from zero
    iterations_to_valid: int | None  # since the last change, when this plan() found it
    converged: bool
    mu: float
    world_version: int
    goal: np.ndarray
    timings: dict[str, float] = field(default_factory=dict)  # seconds


_POOL: dict[tuple, list] = {}


def _take_field(cells, layout, block):
    """Reuse a released field of the same shape: each new Taichi field compiles its kernels."""
    from neuroplan.kernels.field import ActivityField

    key = (tuple(cells), layout, block)
    free = _POOL.get(key)
    if free:
        return free.pop()
    return ActivityField(cells, layout=layout, block=block)


class Planner:
    def __init__(self, robot: str = "puma560", cells: int | tuple[int, ...] = 64,
                 params: FieldParams | None = None, arch: str | None = None,
                 chain: PlanningChain | None = None, grid: Grid | None = None,
                 sphere_margin: float = DEFAULT_SPHERE_MARGIN):
        from neuroplan.kernels import runtime
        from neuroplan.kernels.field import log_floor

        runtime.init(arch)  # None: the arch Taichi already runs on in this process, else cpu
        self.params = params or FieldParams()
        self.chain = chain or build_chain(load_robot(robot), sphere_margin=sphere_margin)
        self.grid = grid or Grid.for_chain(self.chain, cells)
        self.cspace = CSpace(self.chain, self.grid)
        p = self.params
        layout = p.layout
        if layout == "auto":
            layout = AUTO_LAYOUT
        self.layout = layout
        self.field = _take_field(self.grid.cells, layout, p.block)
        self.widths_unit = (np.degrees(self.grid.widths) if p.unit == "deg"
                            else self.grid.widths.copy())
        weight_sum = sum(1.0 / np.linalg.norm(np.array(o) * self.widths_unit)
                         for o in _offsets(self.grid.dof))
        # Explicit Euler keeps free cells positive and contracting while mu (a + b sum w) <= 1.
        self.mu_max = 1.0 / (p.a + p.b * weight_sum)
        if p.mu1 > self.mu_max:
            raise ValueError(f"mu1 = {p.mu1} exceeds the stability bound {self.mu_max:.4f}")
        self.floor = log_floor(self.grid.cells, self.widths_unit, p.a, p.b, p.E, p.d_mu)
        self.field.configure(self.widths_unit, p.a, p.b, p.c, p.E, self.floor,
                             quiet=p.quiet_tol if p.active_set else -1.0)
        self.field.set_occupancy(self.cspace.occupied)
        self.world_version = 0
        self.goal: np.ndarray | None = None
        self.goal_cell: tuple[int, ...] | None = None
        self.mu = p.mu1
        self.iterations = 0
        self.last_delta = math.inf
        self.changed_at = 0  # iteration of the last change (world or goal)
        self.last_invalidated = 0
        self.last_decide_s = 0.0  # warm or cold, at the last world change (a restart's own
        # reset excluded: a cold planner pays it too)
        self.last_predicted_stale = 0.0  # of the reached cells, at the last world change
        self.last_restarted_cold = False  # the last world change restarted the field
        self.last_refill_estimate: int | None = None  # blocks, at the last warm world change
        self.cold_blocks_to_valid: int | None = None  # what the last cold start cost
        self.last_start_cell: tuple[int, ...] | None = None  # of the last plan
        self._cold_unrecorded = True  # a cold start whose cost to a valid path is not known
        self._blocks_at_restart = 0
        self._labels: np.ndarray | None = None
        self.field.set_target(None)
        self.field.reset()

    def warm_up(self) -> float:
        """Compile every field kernel, for both buffer orders, before the first real request
        (a fresh machine compiles for tens of seconds; the offline cache makes later starts
        fast). Leaves the planner as it was: no goal, a zero field."""
        t0 = time.perf_counter()
        goal, goal_cell = self.goal, self.goal_cell
        probe = {"shape": "sphere", "center": self.chain.sphere_centers(self.grid.centre(
            tuple(g // 2 for g in self.grid.cells)))[-1].tolist(), "radius": 0.05}
        touched = self.cspace.raster.rasterize(parse_obstacle(probe).primitives)
        free = touched[~self.cspace.occupied.reshape(-1)[touched]][:1]
        self.field.set_cells(free, 1)
        self.field.set_cells(free, 0)
        cell = tuple(g // 2 for g in self.grid.cells)
        if not self.cspace.occupied[cell]:
            self.field.set_target(cell)
            self.field.reset()
            for _ in range(3):
                self.field.step(self.mu)
                self.field.ascend(cell)
                self.field.predict_stale_share(np.array([self.grid.flat(cell)]))
                self.field.invalidate(np.array([self.grid.flat(cell)]))
                self.field.scheduled_blocks()
                self.field.reach_distance(cell, 1)
                self.field.zero_cells(np.array([self.grid.flat(cell)]))
                self.field.encoded_slice(cell[0])
        self.goal, self.goal_cell = goal, goal_cell
        self.field.set_target(goal_cell)
        self._restart()
        return time.perf_counter() - t0

    def close(self) -> None:
        """Give the field back for reuse by a later planner of the same grid."""
        if self.field is not None:
            key = (self.grid.cells, self.layout, self.params.block)
            _POOL.setdefault(key, []).append(self.field)
            self.field = None

    def __enter__(self):
        return self

    def __exit__(self, *exc):
        self.close()

    # ------------------------------------------------------------------ world
    def _world_changed(self, change: CSpaceChange) -> CSpaceChange:
        self.field.set_cells(change.occupied, 1)
        self.field.set_cells(change.freed, 0)
        self.world_version += 1
        self._labels = None
        if not change.empty:
            if self.params.warm_start:
                t0 = time.perf_counter()
                # Measured: a change that stales more than warm_max_stale of the reached cells
                # refills slower than a cold start. Sampled ascent chains predict that in
                # 0.6-4 ms; the invalidation (1-25 ms at 64^3, bench_invalidation) then stops,
                # if the sample erred far, at 1.5x the share decided on (a safety margin, not a
                # measured optimum).
                self.last_predicted_stale = self.field.predict_stale_share(
                    change.occupied, samples=DECISION_SAMPLES,
                    decide_at=self.params.warm_max_stale)
                reached = self.last_reached_share * self.grid.size
                limit = int(1.5 * self.params.warm_max_stale * reached) + change.occupied.size
                reset = None
                self.last_refill_estimate = None
                if self.last_predicted_stale <= self.params.warm_max_stale:
                    reset = self.field.invalidate(change.occupied, limit=limit)
                self.last_invalidated = reset or 0
                if reset is not None:
                    self.field.zero_cells(change.freed)
                    reset = None if self._refill_costs_more() else reset
                self.last_restarted_cold = reset is None
                self.last_decide_s = time.perf_counter() - t0
                if reset is None:
                    self._restart()
                else:
                    self._cold_unrecorded = False
                    self.last_delta = math.inf
                    self.changed_at = self.iterations
            else:
                self._restart()
        return change

    @property
    def last_reached_share(self) -> float:
        """The share of the grid the field had reached, sampled at the last world change."""
        return self.field.last_reached_share

    def _refill_costs_more(self) -> bool:
        """After an invalidation: would refilling reach the last start's path with more
        blocks than the last cold start needed? A share of stale cells under warm_max_stale
        can still cost more when the stale cells lie scattered over most blocks of a field
        that has not settled (measured: the random world's crossing refilled at 1.4-1.8x the
        cold blocks): each refill iteration computes about the blocks now scheduled (0.84-1.04
        of them, measured there), and it takes about the start's distance to the nearest
        reached cell, less one, iterations."""
        if not self.params.warm_refill_check or self.last_start_cell is None or \
                self.cold_blocks_to_valid is None:
            return False
        per_iteration = max(self.field.scheduled_blocks(), 1)
        most = self.cold_blocks_to_valid // per_iteration + 1  # iterations cold can afford
        distance = self.field.reach_distance(self.last_start_cell,
                                             min(most + 1, REFILL_SEARCH_RADIUS))
        self.last_refill_estimate = max(distance - 1, 0) * per_iteration
        return self.last_refill_estimate > self.cold_blocks_to_valid

    def put_obstacle(self, obstacle_id: str, obstacle) -> CSpaceChange:
        return self._world_changed(self.cspace.put(obstacle_id, obstacle))

    def remove_obstacle(self, obstacle_id: str) -> CSpaceChange:
        return self._world_changed(self.cspace.remove(obstacle_id))

    def set_world(self, obstacles: dict) -> CSpaceChange:
        return self._world_changed(self.cspace.replace_all(obstacles))

    def load_occupancy(self, occupied: np.ndarray) -> CSpaceChange:
        """Plan on a raw occupancy grid instead of obstacles (mazes, benchmarks, tests)."""
        return self._world_changed(self.cspace.load_grid(occupied))

    @property
    def occupied(self) -> np.ndarray:
        return self.cspace.occupied

    # ------------------------------------------------------------------ goal
    def _cell(self, q, what: str, error: type[PlanningError]) -> tuple[int, ...]:
        try:
            cell = self.grid.cell_of(q)
        except OutOfRangeError as exc:
            raise OutOfRange(f"{what}: {exc}") from None
        if self.cspace.occupied[cell]:
            raise error(f"{what} {np.round(np.asarray(q, float), 4).tolist()} rad lies in an "
                        f"occupied cell {list(cell)}")
        return cell

    def start_cell(self, q) -> tuple[int, ...]:
        """The cell of a start configuration; OutOfRange or StartInCollision if unusable."""
        return self._cell(np.asarray(q, dtype=float), "start", StartInCollision)

    def set_goal(self, q) -> None:
        q = np.asarray(q, dtype=float)
        cell = self._cell(q, "goal", GoalInCollision)
        previous = self.goal_cell
        self.goal = q
        self.goal_cell = cell
        self.field.set_target(cell)
        near = previous is not None and \
            max(abs(a - b) for a, b in zip(previous, cell, strict=True)) <= \
            self.params.warm_goal_cells
        if self.params.warm_start and near:
            # The old target now decays like any free cell; nothing else changed.
            self._cold_unrecorded = False
            self.last_delta = math.inf
            self.changed_at = self.iterations
        else:
            self._restart()

    def clear_goal(self) -> None:
        self.goal = None
        self.goal_cell = None
        self.field.set_target(None)
        self._restart()

    def _restart(self) -> None:
        self._cold_unrecorded = True
        self._blocks_at_restart = int(self.field.blocks_computed[None])
        self.field.reset()
        self.iterations = 0
        self.changed_at = 0
        self.mu = self.params.mu1
        self.last_delta = math.inf

    # ------------------------------------------------------------------ evolution
    @property
    def converged(self) -> bool:
        return self.last_delta < self.params.converge_tol

    def step(self, n: int = 1) -> float:
        """Run n field iterations at the current mu."""
        for _ in range(n):
            self.last_delta = self.field.step(self.mu)
            self.iterations += 1
        return self.last_delta

    def component_labels(self) -> np.ndarray:
        if self._labels is None:
            structure = np.ones((3,) * self.grid.dof, dtype=bool)
            self._labels, _ = ndimage.label(~self.cspace.occupied, structure=structure)
        return self._labels

    def reachable(self, start_cell) -> bool:
        labels = self.component_labels()
        return bool(labels[tuple(start_cell)] == labels[self.goal_cell]
                    and labels[self.goal_cell] != 0)

    def _error(self, head: np.ndarray) -> float:
        """The seed's e: mean squared joint error of the path head to the target (weight unit)."""
        scale = np.degrees(1.0) if self.params.unit == "deg" else 1.0
        return float(np.mean(((self.grid.centre(head) - self.goal) * scale) ** 2))

    def _adapt_mu(self, de: float) -> None:
        """Seed equation (3). sgn(0) is taken as +1: a head that did not move is the seed's
        stuck case, and a larger mu spreads activity faster. mu stays in [d_mu, mu_max]."""
        sign = 1.0 if de >= 0 else -1.0
        self.mu = float(np.clip(self.mu + sign * self.params.d_mu / (abs(de) + 1.0),
                                self.params.d_mu, self.mu_max))

    def _valid_head(self, head: np.ndarray, e: float) -> bool:
        """Seed stopping rule: head on the target, or e < max(d_i) with the head touching it."""
        if tuple(head) == self.goal_cell:
            return True
        touching = np.max(np.abs(head - np.array(self.goal_cell))) <= 1
        return bool(touching and e < float(np.max(self.widths_unit)))

    def plan(self, start, until: str = "valid", max_iterations: int | None = None) -> PlanResult:
        """Evolve the field until the ascent from ``start`` is a valid path (``until="valid"``)
        or the field has converged too (``until="converged"``)."""
        if self.goal is None:
            raise NoGoal("no goal is set")
        if until not in ("valid", "converged"):
            raise ValueError("until must be 'valid' or 'converged'")
        start = np.asarray(start, dtype=float)
        start_cell = self._cell(start, "start", StartInCollision)
        t0 = time.perf_counter()
        if not self.reachable(start_cell):
            raise Unreachable(f"the goal cell {list(self.goal_cell)} is not connected to the "
                              f"start cell {list(start_cell)} through free cells")
        self.last_start_cell = start_cell
        limit = max_iterations or 4 * self.grid.size + 100
        _, head = self.field.ascend_head(start_cell)
        e_prev = self._error(head)
        valid = self._valid_head(head, e_prev)
        first_valid = self.iterations - self.changed_at if valid else None
        evolve = 0
        while evolve < limit:
            if valid and (until == "valid" or self.converged):
                break
            self.step()
            evolve += 1
            _, head = self.field.ascend_head(start_cell)
            e = self._error(head)
            self._adapt_mu(e - e_prev)
            e_prev = e
            valid = self._valid_head(head, e)
            if valid and first_valid is None:
                first_valid = self.iterations - self.changed_at
                if self._cold_unrecorded:
                    self._cold_unrecorded = False
                    self.cold_blocks_to_valid = (int(self.field.blocks_computed[None])
                                                 - self._blocks_at_restart)
        t1 = time.perf_counter()
        result = self.path_from(start, start_cell)
        result.iterations_to_valid = first_valid
        result.timings["evolve"] = t1 - t0
        return result

    def _shortcut(self, cells: np.ndarray, reach: int = 3) -> int:
        """How many leading cell centres the exact endpoint can skip.

        A point of cell c0 and the centre of c_j span a box of cells; when every cell of that
        box is free the straight segment between them is collision-free (the box is convex and
        conservative). Skipping the own cell's centre keeps an arm that replans every step from
        stepping back to it each time."""
        occupied = self.cspace.occupied
        skip = 0
        for j in range(1, min(reach, len(cells) - 1) + 1):
            if _box_free(occupied, cells[0], cells[j]):
                skip = j
            else:
                break
        return skip

    def path_from(self, start, start_cell=None) -> PlanResult:
        """The current field's ascent from ``start``, without evolving."""
        t0 = time.perf_counter()
        start = np.asarray(start, dtype=float)
        if start_cell is None:
            start_cell = self._cell(start, "start", StartInCollision)
        cells = self.field.ascend(start_cell)
        head = cells[-1]
        if tuple(start_cell) == self.goal_cell:  # one convex cell: the straight segment
            waypoints = np.vstack([start, self.goal])
            return PlanResult(waypoints, cells, True, polyline_length(waypoints),
                              self.iterations, None, self.converged, self.mu, self.world_version,
                              self.goal.copy(), {"extract": time.perf_counter() - t0})
        reached = self._valid_head(head, self._error(head))
        if reached and tuple(head) != self.goal_cell:
            # Through the goal cell's centre: a segment between centres of touching cells stays
            # inside those two cells, one from the head to an arbitrary goal point may not.
            cells = np.vstack([cells, np.array(self.goal_cell, dtype=cells.dtype)])
        if reached and self.params.refine_radius > 0:
            cells = shortest_in_tube(self.cspace.occupied, cells, self.grid.widths,
                                     self.params.refine_radius).astype(cells.dtype)
        centres = self.grid.centre(cells)
        first = self._shortcut(cells)
        centres = centres[first:]
        if reached:
            last = self._shortcut(cells[::-1])
            centres = centres[: len(centres) - last] if last else centres
            waypoints = np.vstack([start, centres, self.goal])
        else:
            waypoints = np.vstack([start, centres])
        return PlanResult(waypoints, cells, reached, polyline_length(waypoints), self.iterations,
                          None, self.converged, self.mu, self.world_version, self.goal.copy(),
                          {"extract": time.perf_counter() - t0})


def _box_free(occupied: np.ndarray, a, b) -> bool:
    lo = np.minimum(a, b)
    hi = np.maximum(a, b) + 1
    return not occupied[tuple(slice(int(x), int(y)) for x, y in zip(lo, hi, strict=True))].any()


def _offsets(K: int):
    from neuroplan.kernels.field import neighbour_offsets

    return neighbour_offsets(K)
