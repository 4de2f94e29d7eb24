"""The planner library: a robot, a grid, obstacles, a goal, and the live activity field.

This is the pure core the service wraps: no transport, no viewer. Joint values are radians.
"""

from __future__ import annotations

import math
import time

import numpy as np

from neuroplan.service.cspace.grid import DEFAULT_CELLS, Grid, check_fits
from neuroplan.service.cspace.occupancy import CSpace, CSpaceChange, table_bytes
from neuroplan.service.planning import connectivity
from neuroplan.service.planning.basis import BasisChoice
from neuroplan.service.planning.carried import CarriedJoints, CarryBasis
from neuroplan.service.planning.ends import Anchor, EndAnchors
from neuroplan.service.planning.errors import PlanningError, Unreachable
from neuroplan.service.planning.extraction import Extraction
from neuroplan.service.planning.field_model import configure as configure_field
from neuroplan.service.planning.field_pool import give_back, take_field
from neuroplan.service.planning.goal import GoalEnds, GoalLoan, GoalSet, PoseSolutions, Retarget
from neuroplan.service.planning.joint_limits import resolve as joint_limits_of
from neuroplan.service.planning.paths import polyline_length
from neuroplan.service.planning.result import PlanResult
from neuroplan.service.planning.seed_rules import adapt_mu, valid_head
from neuroplan.service.planning.settings import FieldParams
from neuroplan.service.planning.settling import SETTLE_EVERY, Settling
from neuroplan.service.planning.standing import StandingPath
from neuroplan.service.planning.trajectory import Trajectory, time_parametrize
from neuroplan.service.planning.warm_start import WarmStart
from neuroplan.service.robot.attached import Attached
from neuroplan.service.robot.chain import DEFAULT_SPHERE_MARGIN, PlanningChain, build_chain
from neuroplan.service.robot.link_distance import LinkDistances
from neuroplan.service.robot.self_collision import SelfPairs, self_pairs, with_held
from neuroplan.service.robot.urdf import DEFAULT_ROBOT, load_robot

SELF_COLLISION_FROM = 3  # path joints beyond which the arm is checked against itself by default

__all__ = ["PlanResult", "Planner", "PlanningError", "Unreachable"]


class Planner:
    """One robot's configuration space and live activity field; one loop owns it."""

    def __init__(
        self,
        robot: str = DEFAULT_ROBOT,
        cells: int | tuple[int, ...] = DEFAULT_CELLS,
        params: FieldParams | None = None,
        arch: str | None = None,
        chain: PlanningChain | None = None,
        grid: Grid | None = None,
        sphere_margin: float = DEFAULT_SPHERE_MARGIN,
        joint_limits: dict[str, dict[str, float]] | None = None,
        allowed_contacts: dict[str, list[str]] | None = None,
        grid_joints: tuple[str, ...] | None = None,
        self_collision: bool | None = None,
        min_clearance: float | None = None,
    ):
        """``chain``: every joint a path moves; ``grid_joints``: the 2-4 of them on the field's
        grid (None: chosen, planning.carried); ``min_clearance``: as ``EndAnchors`` takes it."""
        from neuroplan.kernels import runtime

        runtime.init(arch)  # None: the arch Taichi already runs on in this process, else cpu
        self.params = params or FieldParams()
        c = chain or build_chain(load_robot(robot), sphere_margin=sphere_margin)
        self.carried = CarriedJoints(c, grid_joints)
        basis = self.carried.middle_basis()
        field_chain = self.carried.field_chain(basis)
        self.grid = grid or Grid.for_chain(field_chain, cells)
        # before anything is allocated: a clear refusal, no crash
        check_fits(self.grid.cells, fixed=table_bytes(self.grid.cells, field_chain))
        # each path joint's range: the grid's for grid joints, the URDF's for carried ones
        self.lower = self.carried.compose(self.grid.lower, self.carried.carried_part(c.lower))
        self.upper = self.carried.compose(self.grid.upper, self.carried.carried_part(c.upper))
        # the arm's own pairs that can meet, checked everywhere (on meshes where one pose decides)
        self_collision = c.dof > SELF_COLLISION_FROM if self_collision is None else self_collision
        self._own_arm = self_pairs(c) if self_collision else None
        meshes = LinkDistances(c.robot) if self_collision else None
        own = with_held(self._own_arm, c)
        self.cspace = CSpace(field_chain, self.grid, allowed_contacts, own, meshes)
        self.bases = BasisChoice(
            self.carried, self.cspace, basis, lambda c: self._world_changed(c, bump=0)
        )
        self.ends = EndAnchors(
            self.grid, self.cspace, self.carried, lambda: self.basis, min_clearance
        )
        self.joint_limits = joint_limits_of(c, joint_limits)
        p = self.params
        self.layout = layout = p.resolved_layout
        self.field = take_field(self.grid.cells, layout, p.block)
        model = configure_field(self.field, self.grid, p)
        self.widths_unit, self.mu_max, self.floor = model.widths_unit, model.mu_max, model.floor
        self.field.set_occupancy(self.cspace.occupied)
        self.world_version = 0
        self.standing = StandingPath(self.grid, self.cspace, self.carried, self.bases, p.warm_start)
        self.cspace.on_settled = lambda change: self._world_changed(change, bump=0)
        self.goals = GoalEnds(self.ends, self.cspace, self.cspace.component_labels, self.params)
        self.extraction = Extraction(
            self.grid, self.cspace, self.carried, self.ends, self.widths_unit, p.refine_radius
        )
        self.mu = p.mu1
        self.iterations = 0
        self.last_delta = math.inf
        self.changed_at = 0  # iteration of the last change (world or goal)
        self.settling = Settling(self.params.settle_iterations)
        self.warm = WarmStart()
        self.field.set_target(None)
        self.field.reset()

    @property
    def chain(self) -> PlanningChain:
        """Every joint a path moves, and what the arm holds (kept by ``CarriedJoints``)."""
        return self.carried.chain

    @property
    def own(self) -> SelfPairs | None:
        """The link pairs checked against each other (kept by the configuration space)."""
        return self.cspace.own

    @property
    def dof(self) -> int:
        """How many joints a path moves (every ``q`` has this many values)."""
        return self.chain.dof

    def contains(self, q) -> bool:
        q = np.asarray(q, dtype=float)
        return bool(q.shape == (self.dof,) and np.all(q >= self.lower) and np.all(q <= self.upper))

    def close(self) -> None:
        """Give the field back for reuse by a later planner of the same grid."""
        if self.field is not None:
            give_back(self.field, self.grid.cells, self.layout, self.params.block)
            self.field = None
        self.cspace.close()

    def __enter__(self):
        return self

    def __exit__(self, *exc):
        self.close()

    # ------------------------------------------------------------------ goal and starts
    @property
    def goal(self) -> np.ndarray | None:
        return self.goals.goal

    @property
    def goal_cell(self) -> tuple[int, ...] | None:
        return self.goals.goal_cell

    @property
    def goal_cells(self) -> list[tuple[int, ...]]:
        """The field's targets: the goal's cell, or one per solution of a pose goal."""
        return [] if self.goals.anchor is None else self.goals.anchor.cells

    def start_cell(self, q) -> tuple[int, ...]:
        """The cell ``q`` plans from, its own or a joined one; a PlanningError if unusable."""
        return self.goals.start(q).cell

    def set_goal(self, goal) -> None:
        """``goal``: joint values, or a pose's solutions (``PoseSolutions``), every one that
        meets the field a target."""
        self._retarget(self.goals.retarget(self._anchored(goal)))

    def _anchored(self, goal) -> GoalSet:
        """The goal's anchors, the cells holding the carried joints at its (first) values."""
        first = goal.solutions[0] if isinstance(goal, PoseSolutions) else np.asarray(goal, float)
        self.ends.cell_of(first, "goal")  # in range before the cells move
        return self.bases.for_goal(first, lambda _: self.goals.goal_anchor(goal))

    @property
    def basis(self) -> CarryBasis | None:
        """The carried joints' interval the cells hold for (None: nothing is carried)."""
        return self.bases.current

    def clear_goal(self) -> None:
        self._retarget(self.goals.retarget(None))

    def anchor_goal(self, goal) -> GoalSet:
        """Where a goal would meet the field, changing nothing: GoalInCollision, OutOfRange or
        Unreachable if it is unusable."""
        return self.goals.goal_anchor(goal)

    def lend_goal(self, goal) -> GoalLoan:
        """Target the field at another goal for a while (a plan query to its own goal); the
        loan keeps the live goal, which ``end_loan`` gives the field back (even one that a
        world change has since put in an occupied cell). Nothing changes if ``goal`` is
        unusable."""
        loan = GoalLoan(self.goals.anchor)
        self.set_goal(goal)
        return loan

    def end_loan(self, loan: GoalLoan) -> None:
        self._retarget(self.goals.retarget(loan.live))

    def _live_goal(self, start_label: int | None = None) -> GoalSet:
        anchor, retarget = self.goals.live(start_label)
        if retarget is not None:
            self._retarget(retarget)
        return anchor

    def _retarget(self, r: Retarget) -> None:
        self.settling.changed()
        self.standing.drop()
        if r.keep_warm:  # a restart would drop what the deferred changes made stale
            self.finish_change()
        self.field.set_target(r.cells)
        if r.keep_warm:
            self._keep_warm()
        else:
            self.restart()

    # ------------------------------------------------------------------ world
    def _world_changed(self, change: CSpaceChange, bump: int = 1) -> CSpaceChange:
        """``bump``: how many world changes ``change`` counts as (its ``world_version`` steps)."""
        self.settling.changed()
        self.warm.changing(self.params, self.field)
        self.field.set_cells(change.occupied, 1)
        self.field.set_cells(change.freed, 0)
        self.world_version += bump
        if change.deferred:  # not converged in the changed world, whose cells wait
            self.last_delta = math.inf
        if change.empty:
            return change
        if self.params.warm_start:
            self.warm.defer(change.occupied, change.freed)  # ``finish_change`` decides
            self._keep_warm()
        else:
            self.restart()
        return change

    def finish_change(self) -> None:
        """What the world changes put off: their cells (``CSpace.settle``), then what they made
        stale invalidated, or a cold restart where that costs less (``WarmStart.defer``). Every
        field iteration, a kept goal's move and a plan without a valid path at once call it."""
        self.cspace.settle()
        if self.warm.deferred and not self.warm.finish(self.params, self.field, self.grid.size):
            self.restart()

    def _keep_warm(self) -> None:
        """The field keeps its activity through a change: only the change's cells refill."""
        self.warm.kept()
        self.last_delta = math.inf
        self.changed_at = self.iterations

    def put_obstacle(self, obstacle_id: str, obstacle) -> CSpaceChange:
        return self.put_obstacles({obstacle_id: obstacle})

    def put_obstacles(self, obstacles: dict) -> CSpaceChange:
        """Several obstacle PUTs as one change of cells and of the field (one rasterization,
        one invalidation), each counted in ``world_version``; nothing changes if one is bad."""
        change = self.cspace.put_many(obstacles, defer=self.standing.admits)
        return self._world_changed(change, bump=len(obstacles))

    def remove_obstacle(self, obstacle_id: str) -> CSpaceChange:
        return self._world_changed(self.cspace.remove(obstacle_id))

    def set_world(self, obstacles: dict) -> CSpaceChange:
        return self._world_changed(self.cspace.replace_all(obstacles, defer=self.standing.admits))

    def load_occupancy(self, occupied: np.ndarray) -> CSpaceChange:
        """Plan on a raw occupancy grid instead of obstacles (mazes, benchmarks, tests)."""
        return self._world_changed(self.cspace.load_grid(occupied))

    @property
    def occupied(self) -> np.ndarray:
        return self.cspace.occupied

    @property
    def attached(self) -> dict[str, Attached]:
        """What the arm holds, by id."""
        return {a.id: a for a in self.chain.attached}

    def hold(self, attached: tuple[Attached, ...], world: dict | None = None) -> CSpaceChange:
        """The arm holds ``attached`` from now on (and the world is ``world`` where given: an
        object picked from it or put back), in one change of cells. RobotModelError, and
        nothing changed, when a link cannot hold what it is given."""
        self.carried.chain = self.chain.holding(tuple(attached))
        self.cspace.own = with_held(self._own_arm, self.chain)
        return self._world_changed(self.cspace.rechain(self.carried.field_chain(self.basis), world))

    def fixed_contacts(self) -> dict[str, list[str]]:
        """Obstacle id -> the links no planned joint moves that it touches (ignored)."""
        return dict(self.cspace.touching)

    def restart(self) -> None:
        """Cold start: the field from zero, world and goal kept."""
        self.settling.changed()
        self.warm.restarted(self.field)
        self.field.reset()
        self.iterations = 0
        self.changed_at = 0
        self.mu = self.params.mu1
        self.last_delta = math.inf

    # ------------------------------------------------------------------ evolution
    @property
    def converged(self) -> bool:
        """Converged to ``converge_tol``, or the path from the start has settled."""
        return self.last_delta < self.params.converge_tol or self.settling.settled

    def step(self, n: int = 1) -> float:
        """Run n field iterations at the current mu."""
        self.finish_change()
        for _ in range(n):
            self.last_delta = self.field.step(self.mu)
            self.iterations += 1
        self.warm.standing_still(self.params, self.field, self.converged)
        return self.last_delta

    def reachable(self, start_cell) -> bool:  # ``connectivity.reachable`` to the targets
        return connectivity.reachable(self.field, self.cspace, start_cell, self.goal_cells)

    def plan(self, start, until="valid", max_iterations=None, max_seconds=None) -> PlanResult:
        """Evolve the field until the ascent from ``start`` is a valid path (``until="valid"``)
        or the field has converged too (``until="converged"``), or for at most
        ``max_iterations`` iterations or (after the first) ``max_seconds``."""
        if until not in ("valid", "converged"):
            raise ValueError("until must be 'valid' or 'converged'")
        t0 = time.perf_counter()
        start = np.asarray(start, dtype=float)
        if (kept := self.standing.answer(start, until, self.world_version)) is not None:
            return kept  # a change away from the path: its cells wait (planning/standing.py)
        self.cspace.settle()
        start_anchor, goal = self.bases.connect(
            start, self.goals.goal, lambda: self._ends_in_basis(start)
        )
        start_cell, deferred = start_anchor.cell, connectivity.deferred(self.carried, goal)
        label_after = connectivity.label_after(start_cell, goal.cells)
        self.warm.planning_from(self.field, start_cell)
        if self.warm.deferred and not self.field.chain_is_clear(start_cell):
            self.finish_change()  # the ascent crosses what the changes made stale
        limit = max_iterations or 4 * self.grid.size + 100
        deadline = math.inf if max_seconds is None else t0 + max_seconds
        first_valid, e_prev, evolve = None, None, 0
        while True:  # the path from the field as it is, then after each iteration
            _, head = self.field.ascend_head(start_cell)
            e = self.goals.error(head)
            if e_prev is not None:
                self.mu = adapt_mu(self.mu, e - e_prev, self.params.d_mu, self.mu_max)
            e_prev = e
            valid = valid_head(head, goal.nearest(head).cell, e, self.widths_unit)
            if not valid and deferred and self.iterations - self.changed_at >= label_after:
                goal, deferred = self._connected(goal, start_cell), False  # asked at last
            self.warm.iterated(self.field, valid, stepped=evolve > 0)
            if valid and first_valid is None:
                first_valid = self.iterations - self.changed_at
                if evolve:
                    self.warm.found_valid(self.field)
                self.field.release()  # the cold wave's bound ends with the path
            if valid and until == "converged" and evolve and evolve % SETTLE_EVERY == 0:
                self.settling.note(self.iterations, start_cell, self.field.ascend(start_cell))
            if valid and (until == "valid" or self.converged):
                break
            if evolve >= limit or (evolve > 0 and time.perf_counter() >= deadline):
                break
            self.field.aim(start_cell, self.params.cold_wave_slack)  # a cold wave's bound
            self.step()
            evolve += 1
        t1 = time.perf_counter()
        result = self.path_from(start, start_anchor)
        result.iterations_to_valid = first_valid
        result.timings["evolve"] = t1 - t0
        return result

    def _ends_in_basis(self, start: np.ndarray) -> tuple[Anchor, GoalSet]:
        goal = self._live_goal()
        start_anchor = self.goals.start(start)
        start_cell = start_anchor.cell
        if connectivity.deferred(self.carried, goal):  # asked after ``label_after``
            return start_anchor, goal
        return start_anchor, self._connected(goal, start_cell)

    def _connected(self, goal: GoalSet, start_cell: tuple[int, ...]) -> GoalSet:
        """The goal, anchored into the start's component when it lies outside it (joined to
        another free cell, or over a crossing); Unreachable if it cannot be."""
        if self.reachable(start_cell):
            return goal
        goal = self._live_goal(start_label=int(self.cspace.component_labels()[start_cell]))
        if not self.reachable(start_cell):
            self.field.release()
            raise connectivity.unreachable(goal, start_cell)
        return goal

    def trajectory(self, waypoints: np.ndarray, start_velocity=None) -> Trajectory:
        """A path's timing within the joint limits, never leaving its free cells (nor the
        carried joints' interval)."""
        qd = None if start_velocity is None else np.asarray(start_velocity, dtype=float)
        half = self.carried.half_widths(self.grid.widths / 2, self.basis)
        return time_parametrize(waypoints, half, self.joint_limits, qd)

    def path_from(self, start, start_anchor: Anchor | None = None) -> PlanResult:
        """The current field's ascent from ``start``, without evolving."""
        t0 = time.perf_counter()
        self.cspace.settle()
        self.warm.standing_still(self.params, self.field, self.converged)
        goals = self._live_goal()
        s = start_anchor or self.goals.start(start)
        x = self.extraction.path(self.field, s, goals, self.goals.error)
        result = PlanResult(
            x.waypoints,
            x.cells,
            x.reached,
            polyline_length(x.waypoints),
            self.iterations,
            None,
            self.converged,
            self.mu,
            self.world_version,
            x.goal.q.copy(),
            x.clearance,
            {"extract": time.perf_counter() - t0},
            self.iterations - self.changed_at,
            goals.pose,
        )
        return self.standing.kept(start, result)
