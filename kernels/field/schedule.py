"""The active set: which blocks the next iteration computes, and which the wave has reached.

A block is computed only while positive activity next to it still changes (an obstacle cell
sinking below 0 does not count: only [x]+ reaches neighbours and paths), and only once the
wave has reached it (a positive cell on a face next to it). The sparse layout activates the
block's pointer; the dense one sets a flag per block (``live``), so both compute the same
blocks and hold the same field.
"""

import numpy as np
import taichi as ti

from .indexing import flat_cells
from .state import FieldState
from .wave_bound import cheb_to_blocks

# Up to this many blocks, a CPU runs the flag passes on one thread: a parallel loop costs more
# to dispatch than a serial pass over that many flags.
SERIAL_BLOCKS = 1 << 16


@ti.data_oriented
class ActiveSet:
    """The schedule: the work list of the next iteration from the pending blocks, and the
    blocks the wave has reached."""

    def __init__(self, state: FieldState, on_host: bool) -> None:
        self.state = state
        self.index = ix = state.index
        self.todo = ti.field(ti.i32, shape=ix.n_blocks)  # the step's work list
        self.n_todo = ti.field(ti.i32, shape=())
        self.serial_schedule = on_host and ix.n_blocks <= SERIAL_BLOCKS
        self.dirty = ti.field(ti.u8, shape=ix.nb)  # next to a pending block: listed in todo

    def set_bound(self, bound: np.ndarray | None, age: int | None = None) -> None:
        """The wave's per-block bound (``wave_bound``), or None: none; ``age``: the wave's age
        from now (a refill's bound counts from its start)."""
        if bound is None:
            self.state.bound.fill(0)
        else:
            self.state.bound.from_numpy(bound)
        if age is not None:
            self.state.wave_age[None] = age

    def touch_all(self) -> None:
        """Make every block compute at the next iteration (after any change)."""
        self.state.pend.fill(1)

    @ti.kernel
    def reach_target(self):
        """The targets' blocks are reached and compute at the next iteration, whatever the
        wave has reached so far: the cold start's seed, and a goal moved within a warm field
        into a block no activity had reached, which would otherwise never be computed."""
        for B in ti.grouped(ti.ndrange(*self.index.nb)):
            if self.state.goal_block[B] == 1:
                if ti.static(self.state.layout == "sparse"):
                    for i in ti.static(range(2)):
                        ti.activate(self.state.buffers[i].parent().parent(), B)
                self.state.live[B] = ti.u8(1)
                self.state.pend[B] = ti.u8(1)

    def touch_cells(self, flat) -> None:
        """Make these cells' blocks pending: their neighbourhoods compute at the next iteration
        (a change touches only the blocks around the cells it changed)."""
        if flat.size:
            self._touch_cells(flat_cells(flat))

    @ti.kernel
    def _touch_cells(self, flat: ti.types.ndarray()):
        for n in range(flat.shape[0]):
            B = self.index.cell_index(flat[n]) // self.index.block
            self.state.pend[B] = ti.u8(1)
            self.state.focus[B] = ti.u8(1)

    def focus(self, on: bool) -> None:
        """Start focusing the refill on what the coming change touches (blocks marked before
        are forgotten unless a focus is already on), or stop: every pending block computes
        again. While a field that already had its path refills after a change, most of it is
        still converging: without a focus every iteration would compute all of it, though
        only the blocks around the change can make the start's path valid sooner."""
        if not (on and self.state.host_focusing):
            self._set_focus(int(on))
            self.state.host_focusing = on

    @ti.kernel
    def _set_focus(self, on: ti.i32):
        """No block in the focus, focusing or not: one serial pass (a field's fill costs a
        few times as much to launch)."""
        ti.loop_config(serialize=ti.static(self.serial_schedule))
        for B in ti.grouped(ti.ndrange(*self.index.nb)):
            self.state.focus[B] = ti.u8(0)
        self.state.focusing[None] = on

    @property
    def focusing(self) -> bool:
        return self.state.host_focusing

    @ti.func
    def _outside_focus(self, B) -> bool:
        """While focusing: B is not in the focus, or the refill's bound holds it still. The
        blocks around the focus need not compute: they keep the activity the refill grows
        from, and read it as they are."""
        s = self.state
        return s.focusing[None] != 0 and (s.focus[B] == 0 or s.bound[B] > s.wave_age[None])

    @ti.func
    def schedule(self, src: ti.template()):
        """todo = the blocks next to a pending one (information moves one cell per iteration,
        so no farther), after activating the blocks the last step's wave reached. Flag
        passes over the blocks, and 27 writes for each pending one only; on a CPU they run on
        one thread below SERIAL_BLOCKS blocks, where dispatching a parallel loop costs more
        than a serial pass over the flags (docs/design.md, Taichi facts). The passes are
        ndrange loops: struct-fors over the flag fields were slower. The step's kernel runs
        these passes first (``Stencil._step``): one launch an iteration, not two."""
        self.state.wave_age[None] += 1
        ti.loop_config(serialize=ti.static(self.serial_schedule))
        for B in ti.grouped(ti.ndrange(*self.index.nb)):
            if self.state.wanted[B] != 0 and self.state.bound[B] > self.state.wave_age[None]:
                self.state.held[B] = ti.u8(1)  # wanted still: let in once the wave is older
            elif self.state.wanted[B] != 0:
                if self.state.held[B] != 0:  # its neighbours may be quiet by now
                    self.state.held[B] = ti.u8(0)
                    self.state.pend[B] = ti.u8(1)
                # the refill's wave reaching a new block spreads the focus
                if self.state.focusing[None] != 0 and not self.state.block_active(src, B):
                    self.state.focus[B] = ti.u8(1)
                if ti.static(self.state.layout == "sparse"):
                    ti.activate(src.parent().parent(), B)
                else:
                    self.state.live[B] = ti.u8(1)
                self.state.wanted[B] = ti.u8(0)
        self._dirty_around_pending(True)
        self.n_todo[None] = 0
        ti.loop_config(serialize=ti.static(self.serial_schedule))
        for B in ti.grouped(ti.ndrange(*self.index.nb)):
            if self.dirty[B] != 0:
                self.dirty[B] = ti.u8(0)
                if self._outside_focus(B):  # later: pending makes it and its neighbours compute
                    self.state.pend[B] = ti.u8(1)
                else:
                    self.todo[ti.atomic_add(self.n_todo[None], 1)] = self.index.ravel(
                        B, self.index.nb
                    )

    @ti.func
    def _dirty_around_pending(self, clear: ti.template()):
        """dirty = the blocks next to a pending one; ``clear`` consumes pend. A pending block
        outside the focus waits, pending, until the focus ends."""
        ti.loop_config(serialize=ti.static(self.serial_schedule))
        for B in ti.grouped(ti.ndrange(*self.index.nb)):
            if self.state.pend[B] != 0 and not self._outside_focus(B):
                if ti.static(clear):
                    self.state.pend[B] = ti.u8(0)
                for c in range(self.index.n_blocks_around):
                    J = self.index.block_around(B, c)
                    if self.index.block_in_range(J):
                        self.dirty[J] = ti.u8(1)

    def scheduled_blocks(self, near=None, within: int = 0) -> int:
        """The blocks the next iteration computes: what each refill iteration costs while the
        change's stale cells are still pending; with ``near`` (a padded cell), only those
        within ``within`` cells (Chebyshev) of it."""
        if near is None:
            near, within = [0] * self.index.K, 1 << 30
        near = np.asarray(near, dtype=np.int32)
        if self.state.every_block:
            ix = self.index
            return int((cheb_to_blocks(near[None], ix.nb, ix.block) <= within).sum())
        return int(self._count_scheduled(near, int(within)))

    @ti.kernel
    def _count_scheduled(self, near: ti.types.ndarray(), within: ti.i32) -> ti.i32:
        """``schedule``'s todo count, leaving pend as it was (dirty is all zero between
        iterations and is left so); only blocks within ``within`` cells of ``near``."""
        self._dirty_around_pending(False)
        n = 0
        ti.loop_config(serialize=ti.static(self.serial_schedule))
        for B in ti.grouped(ti.ndrange(*self.index.nb)):
            if self.dirty[B] != 0:
                self.dirty[B] = ti.u8(0)
                away = 0
                for k in ti.static(range(self.index.K)):
                    lo = B[k] * self.index.block
                    gap = ti.max(lo - near[k], near[k] - (lo + self.index.block - 1), 0)
                    away = ti.max(away, gap)
                if not self._outside_focus(B) and away <= within:
                    n += 1
        return n

    def active_blocks(self) -> int:
        """The blocks the wave has reached, those the step may compute (a sparse block is
        activated in one buffer by the schedule, in the other by the step that writes it)."""
        return int(self._count_reached(self.state.buffers[0], self.state.buffers[1]))

    @ti.kernel
    def _count_reached(self, a: ti.template(), b: ti.template()) -> ti.i32:
        n = 0
        for B in ti.grouped(ti.ndrange(*self.index.nb)):
            if self.state.block_active(a, B) or self.state.block_active(b, B):
                n += 1
        return n
