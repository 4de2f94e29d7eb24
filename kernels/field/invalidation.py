"""The warm start's invalidation: zero the activity that reached cells only through cells that
just became occupied (D* Lite's RAISE wave over the field's ascent forest).

Three methods reset the same cells (tested): "search" walks the forest down from the new
obstacle cells on one thread and computes the ascent step only of the cells it meets (what a CPU
wants); "jump" computes every cell's step and pointer-jumps in log2(chain length) parallel
rounds (what a GPU wants); "forest" reads the roots' subtrees off the forest numbered while the
field stood still (``forest.AscentForest``), where that numbering is current.
``benchmarks/bench_invalidation.py`` measures them.
"""

import numpy as np
import taichi as ti

from .forest import AscentForest
from .indexing import flat_cells
from .state import FieldState


@ti.data_oriented
class Invalidation:
    """The ascent forest's bookkeeping and the reset kernels."""

    def __init__(self, state: FieldState, method: str) -> None:
        """``method``: the default way to find the stale cells, "search" or "jump"."""
        self.state = state
        self.index = ix = state.index
        self.method = method
        padded = ix.padded
        self.parent = ti.field(ti.i32, shape=padded)  # ascent step of each cell (flat index)
        # the invalidation whose search last computed parent[I] ("search" computes only the
        # cells it meets, so an epoch per call stands in for clearing the field)
        self.parent_epoch = ti.field(ti.i32, shape=padded)
        self.epoch = 0
        self.stale = ti.field(ti.u8, shape=padded)
        self.queue = ti.field(ti.i32, shape=int(np.prod(padded)))  # stale cells, flat, in order
        self.forest = AscentForest(state, self.parent, self.queue)

    def index_forest(self) -> None:
        """Number the forest of the activity as it stands, unless it already is. Only where
        the walk is the default: the numbering runs on one thread, which a device's pointer
        jumping, parallel already, would not gain from."""
        if self.method == "search" and not self.forest.current:
            self._mark_parents(self.state.src)
            self.forest.build()

    def invalidate(
        self, roots: np.ndarray, limit: int | None = None, method: str | None = None
    ) -> int | None:
        """Zero the activity that reached cells only through ``roots`` (flat cell indices that
        just became occupied): D* Lite's RAISE wave over the field's ascent forest. Returns how
        many cells were reset, or None, with nothing reset, when more than ``limit`` would be
        (the caller restarts cold instead: refilling most of the grid costs more).

        ``method`` "search" walks the forest down from the roots, one thread, stopping at the
        limit, and computes the ascent step only of the cells it meets, so its cost follows
        the stale region; "jump" computes every cell's step, then pointer-jumps in log2(chain
        length) parallel rounds, a cost that follows the grid: what a GPU wants (benchmarks/
        bench_invalidation.py measures both, docs/performance.md). "forest" takes the roots'
        subtrees from the numbered forest (``index_forest``) while the activity has not changed
        since: the default then, else the one that follows the schedule. All reset exactly
        the same cells (tested)."""
        if roots.size == 0:
            return 0
        method = method or ("forest" if self.forest.current else self.method)
        if method not in ("search", "jump", "forest"):
            raise ValueError("method must be 'search', 'jump' or 'forest'")
        if method == "forest" and not self.forest.current:
            raise ValueError("the forest was numbered for activity that has changed since")
        limit = self.index.n_cells + 1 if limit is None else int(limit)
        src = self.state.src
        roots = flat_cells(roots)
        if method == "forest":
            numbers, outside = self.forest.stale(roots)  # as the decision may have asked
            n = numbers.size + outside.size
            if n > limit:
                return None
            if numbers.size:
                self._reset_numbered(*self.state.buffers, numbers)
            if outside.size:
                self._reset_padded(*self.state.buffers, outside)
        elif method == "search":
            self.epoch += 1
            if self.epoch == 2**31 - 1:
                self.parent_epoch.fill(0)
                self.epoch = 1
            n = int(self._search_stale(src, roots, min(limit, self.queue.shape[0] - 1), self.epoch))
            if n > limit:
                self._unmark_queued(n)
                return None
            self._reset_queued(*self.state.buffers, n)
        else:
            self._mark_parents(src)
            self.state.mark_cells(self.stale, roots, 1)
            for _ in range(64):
                if self._jump(src) == 0:
                    break
            if int(self._count_stale()) > limit:
                self.stale.fill(0)
                return None
            n = int(self._clear_stale(*self.state.buffers))
        self.state.version += 1
        if not (self.state.layout == "dense" and self.state.every_block):
            self._drop_empty_blocks(*self.state.buffers)
        return n

    @ti.kernel
    def _mark_parents(self, src: ti.template()):
        """parent = the cell's ascent step (itself at a peak); stale seeds from newly occupied."""
        for I in ti.grouped(src):
            p = I
            if self.index.interior(I) and src[I] > 0:
                p = self.state.steepest(src, I, False)
            self.parent[I] = self.index.ravel(p, self.index.padded)

    @ti.kernel
    def _jump(self, src: ti.template()) -> ti.i32:
        """One round of pointer jumping: a cell is stale if any cell up its ascent chain is.
        Rounds double the chain length covered, so a chain of L cells needs log2(L) rounds."""
        changed = 0
        for I in ti.grouped(src):
            P = self.index.unravel(self.parent[I], self.index.padded)
            if self.stale[P] != 0 and self.stale[I] == 0:
                self.stale[I] = ti.u8(1)
            pp = self.parent[P]
            if pp != self.parent[I]:
                self.parent[I] = pp
                changed += 1
        return changed

    @ti.kernel
    def _clear_stale(self, a: ti.template(), b: ti.template()) -> ti.i32:
        n = 0
        for I in ti.grouped(self.stale):
            if self.stale[I] != 0:
                self._zero_cell(a, b, I)
                n += 1
        return n

    @ti.func
    def _zero_cell(self, a: ti.template(), b: ti.template(), I):
        """x = 0 in both buffers, its block pending and in the refill's focus. The blocks' refs
        may now be higher than their largest cell: lin and ref stay consistent, only less
        tightly scaled."""
        a[I] = 0.0
        b[I] = 0.0
        self.state.lins[0][I] = 0.0
        self.state.lins[1][I] = 0.0
        self.state.pend[I // self.index.block] = ti.u8(1)
        self.state.focus[I // self.index.block] = ti.u8(1)
        self.stale[I] = ti.u8(0)

    @ti.kernel
    def _drop_empty_blocks(self, a: ti.template(), b: ti.template()):
        """Deactivate blocks left without positive activity, so the refill after an
        invalidation costs what a cold wave over the same region costs. A dense block is
        zeroed (its obstacle cells' negative activity too), as a deactivated one reads."""
        for B in ti.grouped(ti.ndrange(*self.index.nb)):
            if self.state.block_active(a, B) and self.state.block_active(b, B):
                base = B * self.index.block
                m = 0.0
                for L in ti.grouped(ti.ndrange(*([self.index.block] * self.index.K))):
                    m = ti.max(m, a[base + L], b[base + L])
                if m <= 0 and self.state.goal_block[B] == 0:
                    if ti.static(self.state.layout == "sparse"):
                        ti.deactivate(a.parent().parent(), B)
                        ti.deactivate(b.parent().parent(), B)
                    else:
                        for L in ti.grouped(ti.ndrange(*([self.index.block] * self.index.K))):
                            a[base + L] = 0.0
                            b[base + L] = 0.0
                            self.state.lins[0][base + L] = 0.0
                            self.state.lins[1][base + L] = 0.0
                        self.state.live[B] = ti.u8(0)

    @ti.kernel
    def _search_stale(
        self, src: ti.template(), roots: ti.types.ndarray(), limit: ti.i32, epoch: ti.i32
    ) -> ti.i32:
        """Breadth-first from the roots through the cells whose ascent step is a queued cell;
        marks them stale and queues them. Returns the count, limit + 1 once it passes limit.
        Only a lower neighbour with activity can step to a queued cell, and only those get
        their ascent step computed (once each), so the cost follows the stale region."""
        tail = 0
        for _ in range(1):  # one thread: the walk is sequential, the work ~26 reads per cell
            for r in range(roots.shape[0]):
                R = self.index.cell_index(roots[r])
                if self.stale[R] == 0 and tail <= limit:
                    self.stale[R] = ti.u8(1)
                    self.queue[tail] = self.index.ravel(R, self.index.padded)
                    tail += 1
            head = 0
            while head < tail and tail <= limit:
                f = self.queue[head]
                F = self.index.unravel(f, self.index.padded)
                head += 1
                top = src[F]
                for j in range(self.index.n_offsets):
                    I = self.index.neighbour(F, j)
                    # nested, not one ``and``: Taichi evaluates both sides of an ``and``, and the
                    # ascent step (26 reads) is only needed for a lower, unmarked neighbour
                    if tail <= limit and self.index.interior(I):  # noqa: SIM102 (see above)
                        if self.stale[I] == 0 and 0 < src[I] < top:  # noqa: SIM102
                            if self._ascent_step(src, I, epoch) == f:
                                self.stale[I] = ti.u8(1)
                                self.queue[tail] = self.index.ravel(I, self.index.padded)
                                tail += 1
        return tail

    @ti.func
    def _ascent_step(self, src: ti.template(), I, epoch):
        """``_mark_parents``' parent of an interior cell with activity, memoised per epoch."""
        if self.parent_epoch[I] != epoch:
            self.parent[I] = self.index.ravel(self.state.steepest(src, I, False), self.index.padded)
            self.parent_epoch[I] = epoch
        return self.parent[I]

    @ti.kernel
    def _reset_numbered(self, a: ti.template(), b: ti.template(), numbers: ti.types.ndarray()):
        for i in range(numbers.shape[0]):
            f = self.forest.order[numbers[i]]
            self._zero_cell(a, b, self.index.unravel(f, self.index.padded))

    @ti.kernel
    def _reset_padded(self, a: ti.template(), b: ti.template(), flat: ti.types.ndarray()):
        for i in range(flat.shape[0]):
            self._zero_cell(a, b, self.index.unravel(flat[i], self.index.padded))

    @ti.kernel
    def _reset_queued(self, a: ti.template(), b: ti.template(), n: ti.i32):
        for i in range(n):
            self._zero_cell(a, b, self.index.unravel(self.queue[i], self.index.padded))

    @ti.kernel
    def _unmark_queued(self, n: ti.i32):
        for i in range(ti.min(n, self.queue.shape[0])):
            self.stale[self.index.unravel(self.queue[i], self.index.padded)] = ti.u8(0)

    @ti.kernel
    def _count_stale(self) -> ti.i32:
        n = 0
        for I in ti.grouped(self.stale):
            if self.stale[I] != 0:
                n += 1
        return n

    def zero_cells(self, flat: np.ndarray) -> None:
        """Reset cells to x = 0 in both buffers (freed cells drop their obstacle activity)."""
        if flat.size:
            self.state.version += 1
            self._zero_listed(*self.state.buffers, flat_cells(flat))

    @ti.kernel
    def _zero_listed(self, a: ti.template(), b: ti.template(), flat: ti.types.ndarray()):
        for n in range(flat.shape[0]):
            self._zero_cell(a, b, self.index.cell_index(flat[n]))

    def reach_distance(self, cell, radius: int) -> int:
        """Chebyshev distance from ``cell`` to the nearest cell with positive activity
        (0: the cell itself has some), ``radius + 1`` when none is that close. After an
        invalidation, a refill wave moves one cell per iteration: the start's ascent is
        valid again after about this many iterations, minus one (measured in the random
        world's crossing). Cubes of doubling radius are scanned until one holds such a cell
        (the scan costs the cube's volume, and the start is often a few cells away)."""
        at = np.asarray(cell, dtype=np.int32)
        r = 1
        while True:
            r = min(2 * r, int(radius))
            found = int(self._reach_distance(self.state.src, at, r))
            if found <= r or r == int(radius):
                return found if found <= r else int(radius) + 1

    @ti.kernel
    def _reach_distance(self, src: ti.template(), cell: ti.types.ndarray(), r: ti.i32) -> ti.i32:
        best = r + 1
        for _ in range(1):  # one thread: one read when the cell has activity (a change that
            # left the start's ascent alone), else (2r + 1)^K
            C = ti.Vector([0] * self.index.K)
            for k in ti.static(range(self.index.K)):
                C[k] = cell[k] + 1
            if src[C] > 0:
                best = 0
            else:
                for J in ti.grouped(ti.ndrange(*([(-r, r + 1)] * self.index.K))):
                    I = C + J
                    if self.index.interior(I) and src[I] > 0:
                        d = 0
                        for k in ti.static(range(self.index.K)):
                            d = ti.max(d, ti.abs(J[k]))
                        best = ti.min(best, d)
        return best
