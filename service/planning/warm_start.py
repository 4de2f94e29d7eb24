"""Whether a world change keeps the live field (invalidating what went stale) or restarts it.

A warm refill must not cost more than a cold start. Two rules decide, both measured in
``benchmarks/bench_warm.py``: the share of the reached cells the change would invalidate
(sampled ascent chains predict it before paying for the invalidation), and, after the
invalidation, the blocks a refill is predicted to compute against those the last cold start
needed to its first valid path.
"""

from __future__ import annotations

import time
from dataclasses import dataclass, field
from typing import TYPE_CHECKING

import numpy as np

from neuroplan.service.cspace.grid import unique_cells
from neuroplan.service.planning.settings import FieldParams

if TYPE_CHECKING:
    from neuroplan.kernels.field import ActivityField

# Reached cells the decision samples at most: 2.5 standard errors are then at most 5.5% of the
# reached cells, so only shares that close to warm_max_stale take that many.
DECISION_SAMPLES = 512

# Iterations a focused refill may run without a valid path before every pending block computes
# again (a start whose detour needs cells the focus keeps still): a safety bound, not measured.
FOCUS_ITERATIONS = 48

# How far (cells) the refill estimate looks for the start's nearest reached cell: the scan is
# (2r + 1)^K cells on one thread; a start farther than this counts as this far.
REFILL_SEARCH_RADIUS = 24


@dataclass
class WarmStart:
    """The decision's inputs and what it decided last, for tests, benchmarks and metrics."""

    last_invalidated: int = 0  # cells reset by the last warm world change
    last_decide_s: float = 0.0  # warm or cold, at the last world change (a restart excluded)
    last_predicted_stale: float = 0.0  # of the reached cells, at the last world change
    last_restarted_cold: bool = False  # the last world change restarted the field
    last_refill_estimate: int | None = None  # blocks, at the last warm world change
    last_reach: int | None = None  # cells from the start to the reached ones, after it
    cold_blocks_to_valid: int | None = None  # what the last cold start cost
    last_start_cell: tuple[int, ...] | None = None  # of the last plan
    cold_unrecorded: bool = True  # a cold start whose cost to a valid path is not known yet
    blocks_at_restart: int = 0
    had_path: bool = False  # a valid path since the last restart: a change's refill focuses
    focused_iterations: int = 0  # of the refill under way
    # cells occupied and freed by world changes whose invalidation waits for the field's
    # next iteration (``defer``)
    deferred_occupied: list[np.ndarray] = field(default_factory=list)
    deferred_freed: list[np.ndarray] = field(default_factory=list)

    def restarted(self, field: ActivityField) -> None:
        self.deferred_occupied.clear()
        self.deferred_freed.clear()
        self.cold_unrecorded = True
        self.had_path = False
        self.blocks_at_restart = int(field.blocks_computed[None])

    def changing(self, params: FieldParams, field: ActivityField) -> None:
        """Before a world change's cells are set: a field that had its path refills focused
        on the change (``ActiveSet.focus``) until the start's path is valid again."""
        if self.had_path and params.warm_focus:
            field.focus(True)
            self.focused_iterations = 0

    def planning_from(self, field: ActivityField, start_cell: tuple[int, ...]) -> None:
        """A plan from ``start_cell``: a refill focused for a start elsewhere ends (its cells
        may lie where the focus keeps the field still). A start anchored into a cell next to
        the last one (an exact start joined anew after the change) keeps it."""
        last = self.last_start_cell
        moved = last is None or int(np.abs(np.subtract(start_cell, last)).max()) > 1
        if field.focusing and moved:
            field.focus(False)
        self.last_start_cell = start_cell

    def iterated(self, field: ActivityField, valid: bool, stepped: bool = True) -> None:
        """After an iteration (``stepped``) or before the first: once the path is valid,
        nothing in the focus changed, or the safety bound passed, every pending block
        computes again."""
        self.had_path |= valid
        if not field.focusing:
            return
        self.focused_iterations += int(stepped)
        settled = stepped and field.last_step_blocks == 0
        if valid or settled or self.focused_iterations > FOCUS_ITERATIONS:
            field.focus(False)

    def standing_still(self, params: FieldParams, field: ActivityField, converged: bool) -> None:
        """A converged field stands still until the next change: its ascent forest is
        numbered now (``ActivityField.index_forest``), so that change's stale share is exact
        and its invalidation reads the stale cells off the numbering instead of walking."""
        if params.warm_start and converged:
            field.index_forest()

    def defer(self, occupied: np.ndarray, freed: np.ndarray) -> None:
        """A world change's invalidation put off until the field must evolve: a start whose
        ascent the change left clear (``ActivityField.chain_is_clear``) has the very path
        the invalidated field would give, so its plan answers first. An ascent that merely
        reaches the goal would not do: one through what went stale hugs the obstacle that
        moved (a moving one then walks into the arm following it: ``test_warm_start``)."""
        self.deferred_occupied.append(occupied)
        self.deferred_freed.append(freed)

    @property
    def deferred(self) -> bool:
        return bool(self.deferred_occupied)

    def finish(self, params: FieldParams, field: ActivityField, grid_size: int) -> bool:
        """The deferred changes as one (``keep_after_change``): every cell any of them
        occupied is a root, one freed again since too (it still holds the activity that
        reached past it). False: restart cold instead."""
        occupied = unique_cells(np.concatenate(self.deferred_occupied))
        freed = unique_cells(np.concatenate(self.deferred_freed))
        self.deferred_occupied.clear()
        self.deferred_freed.clear()
        return self.keep_after_change(params, field, occupied, freed, grid_size)

    def kept(self) -> None:
        """The field was kept across a change: its next valid path is no cold start's."""
        self.cold_unrecorded = False

    def found_valid(self, field: ActivityField) -> None:
        if self.cold_unrecorded:
            self.cold_unrecorded = False
            self.cold_blocks_to_valid = int(field.blocks_computed[None]) - self.blocks_at_restart

    def keep_after_change(
        self,
        params: FieldParams,
        field: ActivityField,
        occupied: np.ndarray,
        freed: np.ndarray,
        grid_size: int,
    ) -> bool:
        """Invalidate what ``occupied`` (flat cells just occupied) made stale and zero the
        ``freed`` cells, or decide to restart cold (False; the caller restarts)."""
        t0 = time.perf_counter()
        p = params
        self.last_predicted_stale = field.predict_stale_share(
            occupied, samples=DECISION_SAMPLES, decide_at=p.warm_max_stale
        )
        # The invalidation stops, if the sample erred far, at 1.5x the share decided on: a
        # safety margin, not a measured optimum.
        reached = field.last_reached_share * grid_size
        limit = int(1.5 * p.warm_max_stale * reached) + occupied.size
        reset = None
        self.last_refill_estimate = self.last_reach = None
        if self.last_predicted_stale <= p.warm_max_stale:
            reset = field.invalidate(occupied, limit=limit)
        self.last_invalidated = reset or 0
        if reset is not None:
            field.zero_cells(freed)
            if self.refill_costs_more(params, field):
                reset = None
            else:
                self.bound_refill(params, field)
        self.last_restarted_cold = reset is None
        self.last_decide_s = time.perf_counter() - t0
        return reset is not None

    def refill_costs_more(self, params: FieldParams, field: ActivityField) -> bool:
        """After an invalidation: would refilling reach the last start's path with more blocks
        than the last cold start needed? A share under warm_max_stale can still cost more when
        the stale cells lie scattered over most blocks of a field that has not settled. A
        refill takes about the start's distance to the nearest reached cell, less one,
        iterations, and each computes about the blocks now scheduled that its bound lets in
        meanwhile: those within that distance plus ``warm_refill_slack`` of the start."""
        start = self.last_start_cell
        if not params.warm_refill_check or start is None or self.cold_blocks_to_valid is None:
            return False
        distance = field.reach_distance(start, REFILL_SEARCH_RADIUS)
        self.last_reach = distance
        slack = params.warm_refill_slack
        within = 1 << 30 if slack is None else distance + slack
        per_iteration = field.scheduled_blocks(start, within)
        self.last_refill_estimate = max(distance - 1, 0) * per_iteration
        return self.last_refill_estimate > self.cold_blocks_to_valid

    def bound_refill(self, params: FieldParams, field: ActivityField) -> None:
        """A focused refill computes near the last start first (``ActivityField.bound_refill``):
        after a change on a long path most stale cells lie far from it, and every iteration
        would compute them though only the start's neighbourhood can make its path valid."""
        slack, start = params.warm_refill_slack, self.last_start_cell
        if slack is None or start is None or not field.focusing:
            return
        if self.last_reach is None:
            self.last_reach = field.reach_distance(start, REFILL_SEARCH_RADIUS)
        field.bound_refill(start, self.last_reach, slack)
