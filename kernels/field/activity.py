"""The shunting activity field (docs/design.md, the model) in Taichi fields, dense or sparse.

``ActivityField`` composes the field's parts around one ``FieldState``: the cell update
(``encoding``), the stencil step (``stencil``), the active-set schedule (``schedule``), the
warm start's invalidation (``invalidation``) and stale-share sampling (``sampling``), and the
ascent (``ascent``). It is the field's public API; each part keeps its own scratch.
"""

import numpy as np
import taichi as ti

from .. import runtime
from .ascent import Ascent
from .encoding import FAST_RANGE, CellUpdate
from .indexing import GridIndex, flat_cells
from .invalidation import Invalidation
from .sampling import StaleSampling
from .schedule import ActiveSet
from .state import FieldState
from .stencil import Stencil
from .wave_bound import focal_bounds, refill_bounds

# Iterations by which a cold wave may be thought further than a cell an iteration: a margin,
# not a measured one (the spread is exactly one ring an iteration: test_field)
UNREACHED_MARGIN = 3


@ti.data_oriented
class ActivityField:
    def __init__(self, cells, layout: str = "sparse", block: int = 4, schedule: str | None = None):
        """``schedule`` is how the step spreads its blocks: "host" (a few workers per core over
        runs of the work list, the flag passes on one thread) or "device" (a worker per block,
        every pass parallel: what a GPU needs). None: by the arch Taichi started on. Both
        compute the same field (tested on the CPU, where "device" also runs in parallel)."""
        if layout not in ("sparse", "dense"):
            raise ValueError("layout must be 'sparse' or 'dense'")
        if layout == "sparse" and runtime.started() not in (None, *runtime.SPARSE_ARCHS):
            raise ValueError(
                f"the sparse layout needs pointer SNodes, which Taichi has on "
                f"{', '.join(runtime.SPARSE_ARCHS)} but not {runtime.started()}; "
                f"use the dense layout"
            )
        if schedule is None:
            schedule = "host" if runtime.on_host() else "device"
        if schedule not in ("host", "device"):
            raise ValueError("schedule must be 'host' or 'device'")
        self.schedule = schedule
        self.layout = layout
        on_host = schedule == "host"
        with runtime.OwnTree() as self.tree:  # freed by destroy(), see runtime.OwnTree
            self.index = GridIndex(cells, block)
            self.state = FieldState(self.index, layout)
            self.active_set = ActiveSet(self.state, on_host)
            self.stencil = Stencil(self.state, CellUpdate(self.state), self.active_set, on_host)
            self.invalidation = Invalidation(self.state, "search" if on_host else "jump")
            self.sampling = StaleSampling(self.state, self.invalidation, self.stencil.worker_stride)
            self.ascent = Ascent(self.state)
        self.index.fill()
        self.cells = self.index.cells
        self.K = self.index.K
        self._targets = np.empty(0, dtype=np.int64)  # flat indices of the target cells
        self._target_cells = np.empty((0, self.K), dtype=np.int64)  # and their coordinates
        # the wave started from these targets at the last reset (so ``aim`` may bound it), and
        # the start cell it is bounded for
        self._cold = False
        self._aimed: tuple[int, ...] | None = None
        self._age = 0  # iterations since the last reset (the cold wave's age, on the host)
        self._reached_share: float | None = None  # exact, from the forest (predict_stale_share)

    def destroy(self) -> None:
        """Free the field's memory and its SNode tree; the field is unusable afterwards."""
        self.tree.destroy()

    def configure(
        self, widths_unit, a, b, c, E, floor, quiet: float = 1e-9, fast_range: float = FAST_RANGE
    ) -> None:
        """Weights 1/|d_ij| from the cell widths in the weight unit (degrees by default).
        ``fast_range`` <= FAST_RANGE; 0 sends every block with a spread down the exact path.
        New parameters (the floor is the encoding itself) restart the field from zero."""
        if not 0.0 <= fast_range <= FAST_RANGE:
            raise ValueError(f"fast_range must be in [0, {FAST_RANGE}]")
        w = np.asarray(widths_unit, dtype=float)
        weights = [1.0 / float(np.linalg.norm(np.array(o) * w)) for o in self.index.offsets]
        self.state.weights.from_numpy(np.array(weights))
        self.stencil.set_weights(w)
        self.state.model.from_numpy(np.array([a, b, c, E, floor, quiet, fast_range], dtype=float))
        self.state.every_block = quiet < 0
        self.sampling.reseed()
        self.reset()

    def set_target(self, cells) -> None:
        """The field's targets: a cell, a list of cells (each gets the external input E, and
        the ascent stops at the first it meets), or None. On a field reset and not stepped
        since, the new targets seed the cold wave (still bounded by ``aim``), and only their
        blocks compute: every other cell holds 0 and has no activity next to it."""
        fresh = self._cold and self._age == 0
        s = self.state
        s.mark_target(self._targets, 0)  # every old one first: two may share a block
        if cells is None:
            cells = []
        elif len(cells) and np.ndim(cells[0]) == 0:
            cells = [cells]
        self._targets = np.array(
            [np.ravel_multi_index(tuple(int(v) for v in c), self.cells) for c in cells],
            dtype=np.int64,
        )
        s.mark_target(self._targets, 1)
        self._target_cells = np.array(np.unravel_index(self._targets, self.cells)).T
        self._unaim(cold=fresh)
        s.has_target[None] = int(self._targets.size > 0)
        if self._targets.size:
            self.active_set.reach_target()
        self.active_set.focus(False)  # a new target: every block computes what it must
        if not fresh:
            self.active_set.touch_all()

    def set_occupancy(self, occupied: np.ndarray) -> None:
        padded = np.zeros(self.index.padded, dtype=np.uint8)
        padded[tuple(slice(1, c + 1) for c in self.cells)] = occupied.astype(np.uint8)
        self.state.occ.from_numpy(padded)
        self.active_set.focus(False)
        self.active_set.touch_all()

    def set_cells(self, flat: np.ndarray, value: int) -> None:
        """Mark flat cell indices occupied (1) or free (0)."""
        if flat.size:
            flat = flat_cells(flat)
            self.state.mark_cells(self.state.occ, flat, value)
            self.active_set.touch_cells(flat)

    def reset(self) -> None:
        """Cold start: x = 0 everywhere. Only the target's neighbourhood can change: cells
        without positive activity next to them stay at 0 (obstacle cells keep 0 instead of
        going negative in blocks the wave has not reached; [x]+ and paths are the same)."""
        self.state.clear_activity()
        self._unaim(cold=True)
        self._age = 0
        if self.state.has_target[None]:
            self.active_set.reach_target()

    def _unaim(self, cold: bool) -> None:
        self._cold, self._aimed = cold, None
        self.active_set.set_bound(None)

    def release(self) -> None:
        """Let every held block in: the start has its path, the rest of the field converges as
        it would without the bound (and holds what a warm replan after a change refills from)."""
        if self._cold:
            self._unaim(cold=False)

    def aim(self, start_cell, slack: int | None) -> None:
        """Bound a cold wave to the blocks that can pass it on to ``start_cell`` by now
        (``wave_bound``); nothing once the targets moved within a warm field (the wave's age
        no longer says where it can be) or without a ``slack``."""
        key = tuple(int(v) for v in start_cell)
        if slack is None or not self._cold or key == self._aimed or self._targets.size == 0:
            return
        self._aimed = key
        targets = self._target_cells + 1
        start = np.array(key) + 1
        ix = self.index
        self.active_set.set_bound(focal_bounds(targets, start, ix.nb, ix.block, slack))

    @property
    def src(self):
        return self.state.src

    def step(self, mu: float) -> float:
        """One Jacobi iteration; returns the largest change of any cell over the last two
        iterations (log units; 1e30 where a cell changed sign)."""
        if self.state.every_block:
            self.active_set.touch_all()
        self._age += 1
        self.state.version += 1
        return self.stencil.step(mu)

    def focus(self, on: bool) -> None:
        """``ActiveSet.focus``: refill only around what the coming change touches, or stop
        (every block the refill's bound held is let in)."""
        if not on and self.active_set.focusing and not self._cold:
            self.active_set.set_bound(None)
        self.active_set.focus(on)

    def bound_refill(self, start_cell, reach: int, slack: int) -> None:
        """While the focused refill runs, a block farther than ``reach + slack`` cells from
        ``start_cell`` is computed only once the refill's age reaches its distance from it
        (``wave_bound.refill_bounds``; ``reach``: the start's distance to the nearest reached
        cell). Activity moves one cell an iteration, so such a block cannot have changed the
        start's path sooner; the focus's end lets every block in."""
        if self.active_set.focusing and not self._cold:
            start = np.array([int(v) for v in start_cell]) + 1
            ix = self.index
            self.active_set.set_bound(refill_bounds(start, ix.nb, ix.block, reach, slack), age=0)

    @property
    def focusing(self) -> bool:
        return self.active_set.focusing

    @property
    def last_step_blocks(self) -> int:
        """The blocks the last step computed."""
        return int(self.active_set.n_todo[None])

    @property
    def blocks_computed(self):
        """Blocks computed by all steps so far (a 0-d Taichi field)."""
        return self.stencil.blocks_computed

    def scheduled_blocks(self, near_cell=None, within: int = 0) -> int:
        """``ActiveSet.scheduled_blocks``; ``near_cell`` in cell coordinates."""
        near = None if near_cell is None else np.array([int(v) for v in near_cell]) + 1
        return self.active_set.scheduled_blocks(near, within)

    def active_blocks(self) -> int:
        return self.active_set.active_blocks()

    def invalidate(
        self, roots: np.ndarray, limit: int | None = None, method: str | None = None
    ) -> int | None:
        """``Invalidation.invalidate``: zero what reached cells only through ``roots``."""
        return self.invalidation.invalidate(roots, limit, method)

    def zero_cells(self, flat: np.ndarray) -> None:
        self.invalidation.zero_cells(flat)

    def reach_distance(self, cell, radius: int) -> int:
        return self.invalidation.reach_distance(cell, radius)

    def index_forest(self) -> None:
        """Number the ascent forest of the activity as it stands (``forest.AscentForest``):
        until the activity changes, a change's stale cells are counted and reset without a
        walk. For a field that has converged and waits for the next change."""
        self.invalidation.index_forest()

    @property
    def forest_current(self) -> bool:
        return self.invalidation.forest.current

    def predict_stale_share(
        self, roots: np.ndarray, samples: int = 1024, decide_at: float | None = None
    ) -> float:
        """The share of the reached cells ``invalidate(roots)`` would reset: exact from the
        numbered forest where it is current, else ``StaleSampling.predict_stale_share``."""
        forest = self.invalidation.forest
        if not forest.current:
            self._reached_share = None
            return self.sampling.predict_stale_share(roots, samples, decide_at)
        self._reached_share = forest.cells / self.index.n_cells
        if roots.size == 0:
            return 0.0
        return forest.stale(roots)[0].size / max(forest.cells, 1)

    @property
    def last_reached_share(self) -> float:
        """Of the grid, at the last ``predict_stale_share``."""
        if self._reached_share is not None:
            return self._reached_share
        return self.sampling.last_reached_share

    def ascend_head(self, start_cell) -> tuple[int, np.ndarray]:
        """The ascent's length and last cell; without a kernel while a cold wave cannot have
        reached the start's neighbours (activity spreads a cell an iteration): the ascent
        then stays at the start. A cold plan asks every iteration from the first."""
        start = np.asarray(start_cell, dtype=np.int32)
        if self._cold and self._targets.size:
            reach = int(np.abs(self._target_cells - start).max(axis=1).min())  # the nearest's
            if self._age + UNREACHED_MARGIN < reach:
                return 1, start.copy()
        return self.ascent.ascend_head(start_cell)

    def ascend(self, start_cell) -> np.ndarray:
        return self.ascent.ascend(start_cell)

    def chain_is_clear(self, start_cell) -> bool:
        return self.ascent.chain_is_clear(start_cell)

    def encoded_slice(self, first_index: int) -> np.ndarray:
        """The encoded state on the plane first joint = cell ``first_index``: a view without
        copying the whole field out of Taichi (which takes tens of ms at 64^3)."""
        out = np.zeros(self.cells[1:], dtype=np.float64)
        self._copy_slice(self.src, int(first_index), out)
        return out

    @ti.kernel
    def _copy_slice(self, src: ti.template(), i: ti.i32, out: ti.types.ndarray()):
        for J in ti.grouped(ti.ndrange(*self.cells[1:])):
            I = ti.Vector([i + 1] + [0] * (self.K - 1))
            for k in ti.static(range(self.K - 1)):
                I[k + 1] = J[k] + 1
            out[J] = src[I]

    def encoded(self) -> np.ndarray:
        """The encoded state s of every cell (shape cells), for tests and views."""
        full = self.src.to_numpy()
        return full[tuple(slice(1, c + 1) for c in self.cells)]
