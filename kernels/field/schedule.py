"""The active set: which blocks the next iteration computes, and which the wave has reached.

A block is computed only while positive activity next to it still changes (an obstacle cell
sinking below 0 does not count: only [x]+ reaches neighbours and paths), and only once the
wave has reached it (a positive cell on a face next to it). The sparse layout activates the
block's pointer; the dense one sets a flag per block (``live``), so both compute the same
blocks and hold the same field.
"""

import taichi as ti

# Up to this many blocks, a CPU runs the flag passes on one thread: a parallel loop costs more
# to dispatch than a serial pass over that many flags.
SERIAL_BLOCKS = 1 << 16


class ActiveSet:
    """The schedule's flags and passes (a mixin of ``ActivityField``)."""

    def _allocate_schedule(self, on_host: bool) -> None:
        nb = self.nb
        self.todo = ti.field(ti.i32, shape=self.n_blocks)  # the step's work list
        self.n_todo = ti.field(ti.i32, shape=())
        self.serial_schedule = on_host and self.n_blocks <= SERIAL_BLOCKS
        # pend: the block's positive activity changed by more than the quiet tolerance when
        # last computed, or a change touched it; its neighbourhood computes at the next
        # iteration (dirty, listed in todo).
        self.pend = ti.field(ti.u8, shape=nb)
        self.dirty = ti.field(ti.u8, shape=nb)
        self.wanted = ti.field(ti.u8, shape=nb)  # reached by the last step, activated next
        # dense: the block may hold activity (sparse: its pointer is active). A block that is
        # not live holds 0 in both buffers and in lin, as an inactive sparse block reads.
        self.live = ti.field(ti.u8, shape=nb)
        self._every_block = False  # quiet < 0: the active set is off

    def touch_all(self) -> None:
        """Make every block compute at the next iteration (after any change)."""
        self.pend.fill(1)

    @ti.kernel
    def _reach_target(self):
        """The target's block is reached and computes at the next iteration, whatever the
        wave has reached so far: the cold start's seed, and a goal moved within a warm field
        into a block no activity had reached, which would otherwise never be computed."""
        B = self.target[None] // self.block
        if ti.static(self.layout == "sparse"):
            for i in ti.static(range(2)):
                ti.activate(self.buffers[i].parent().parent(), B)
        self.live[B] = ti.u8(1)
        self.pend[B] = ti.u8(1)

    @ti.kernel
    def _touch_cells(self, flat: ti.types.ndarray()):
        """Make these cells' blocks pending: their neighbourhoods compute at the next iteration
        (a change touches only the blocks around the cells it changed)."""
        for n in range(flat.shape[0]):
            self.pend[self._cell_index(flat[n]) // self.block] = ti.u8(1)

    @ti.kernel
    def _mark_cells(self, target: ti.template(), flat: ti.types.ndarray(), value: ti.u8):
        for n in range(flat.shape[0]):
            target[self._cell_index(flat[n])] = value

    @ti.kernel
    def _schedule(self, src: ti.template()):
        """todo = the blocks next to a pending one (information moves one cell per iteration,
        so no farther), after activating the blocks the last step's wave reached. Flag
        passes over the blocks, and 27 writes for each pending one only; on a CPU they run on
        one thread below SERIAL_BLOCKS blocks: a parallel loop costs ~60 us to dispatch here,
        a serial pass over 17^3 flags ~10 us (measured; the passes are ndrange loops because
        struct-fors over the flag fields took 3x as long)."""
        ti.loop_config(serialize=ti.static(self.serial_schedule))
        for B in ti.grouped(ti.ndrange(*self.nb)):
            if self.wanted[B] != 0:
                if ti.static(self.layout == "sparse"):
                    ti.activate(src.parent().parent(), B)
                else:
                    self.live[B] = ti.u8(1)
                self.wanted[B] = ti.u8(0)
        self._dirty_around_pending(True)
        self.n_todo[None] = 0
        ti.loop_config(serialize=ti.static(self.serial_schedule))
        for B in ti.grouped(ti.ndrange(*self.nb)):
            if self.dirty[B] != 0:
                self.dirty[B] = ti.u8(0)
                self.todo[ti.atomic_add(self.n_todo[None], 1)] = self._ravel(B, self.nb)

    @ti.func
    def _dirty_around_pending(self, clear: ti.template()):
        """dirty = the blocks next to a pending one; ``clear`` consumes pend."""
        ti.loop_config(serialize=ti.static(self.serial_schedule))
        for B in ti.grouped(ti.ndrange(*self.nb)):
            if self.pend[B] != 0:
                if ti.static(clear):
                    self.pend[B] = ti.u8(0)
                for c in range(self.n_blocks_around):
                    J = self._block_around(B, c)
                    if self._block_in_range(J):
                        self.dirty[J] = ti.u8(1)

    def scheduled_blocks(self) -> int:
        """The blocks the next iteration computes: what each refill iteration costs while the
        change's stale cells are still pending."""
        if self._every_block:
            return self.n_blocks
        return int(self._count_scheduled())

    @ti.kernel
    def _count_scheduled(self) -> ti.i32:
        """``_schedule``'s todo count, leaving pend as it was (dirty is all zero between
        iterations and is left so)."""
        self._dirty_around_pending(False)
        n = 0
        ti.loop_config(serialize=ti.static(self.serial_schedule))
        for B in ti.grouped(ti.ndrange(*self.nb)):
            if self.dirty[B] != 0:
                self.dirty[B] = ti.u8(0)
                n += 1
        return n

    def active_blocks(self) -> int:
        """The blocks the wave has reached, those the step may compute (a sparse block is
        activated in one buffer by the schedule, in the other by the step that writes it)."""
        return int(self._count_reached(self.buffers[0], self.buffers[1]))

    @ti.kernel
    def _count_reached(self, a: ti.template(), b: ti.template()) -> ti.i32:
        n = 0
        for B in ti.grouped(ti.ndrange(*self.nb)):
            if self._block_active(a, B) or self._block_active(b, B):
                n += 1
        return n
