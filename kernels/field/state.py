"""The field's shared state, declared and allocated in one place.

Every component of the field (the cell update, the stencil, the schedule, the invalidation,
the sampling and the ascent) reads and writes these arrays; each keeps its own scratch in its
own module. Cells are stored with a one-cell halo (``indexing``).
"""

import taichi as ti

from .indexing import GridIndex, flat_cells

# Slots of the ``model`` field: the seed's parameters, the encoding's floor, the active set's
# quiet tolerance and the fast range.
PAR_A, PAR_B, PAR_C, PAR_E, PAR_FLOOR, PAR_QUIET, PAR_FAST_RANGE = range(7)
MODEL_SLOTS = 7


@ti.data_oriented
class FieldState:
    """The activity in two buffers (the state before and after an iteration), their block
    floating point, the occupancy, the targets, the model's parameters and the block flags."""

    def __init__(self, index: GridIndex, layout: str) -> None:
        self.index = index
        self.layout = layout
        padded, nb = index.padded, index.nb
        self.buffers: list = []
        self.block_snodes: list = []
        self._allocate_buffers()
        # Block floating point, one set per buffer, written by the step that writes the buffer:
        # lin = exp(s - ref[block]) (0 where s <= 0 or more than the fast range below ref), ref
        # the block's largest positive s (-1e300: none), narrow: its positive cells span <= the
        # fast range. Dense in both layouts: the stencil reads them.
        self.lins = [ti.field(ti.f64, shape=padded) for _ in range(2)]
        self.refs = [ti.field(ti.f64, shape=nb) for _ in range(2)]
        self.narrows = [ti.field(ti.u8, shape=nb) for _ in range(2)]
        self.occ = ti.field(ti.u8, shape=padded)  # 1: occupied cell
        # the targets (several: every solution of a pose goal): 1 at a target cell, and at a
        # block holding one; has_target: any
        self.goal = ti.field(ti.u8, shape=padded)
        self.goal_block = ti.field(ti.u8, shape=nb)
        self.has_target = ti.field(ti.i32, shape=())
        self.model = ti.field(ti.f64, shape=MODEL_SLOTS)  # PAR_* slots
        self.weights = ti.field(ti.f64, shape=index.n_offsets)  # 1/|d_ij| per offset
        # pend: the block's positive activity changed by more than the quiet tolerance when
        # last computed, or a change touched it; its neighbourhood computes at the next
        # iteration. wanted: reached by the last step, activated by the next schedule.
        self.pend = ti.field(ti.u8, shape=nb)
        self.wanted = ti.field(ti.u8, shape=nb)
        # dense: the block may hold activity (sparse: its pointer is active). A block that is
        # not live holds 0 in both buffers and in lin, as an inactive sparse block reads.
        self.live = ti.field(ti.u8, shape=nb)
        # The refill's focus (``schedule``): while ``focusing``, only blocks in the focus
        # compute; the others keep their pending flag for later. Focus: blocks a change zeroed
        # or touched, and blocks the wave reaches meanwhile.
        self.focus = ti.field(ti.u8, shape=nb)
        self.focusing = ti.field(ti.i32, shape=())
        # ``focusing`` as the host last set it (only the host does): the plan loop asks every
        # iteration, and reading a Taichi field from Python costs a kernel launch
        self.host_focusing = False
        # The cold wave's bound (``wave_bound``): a block the wave reaches is activated once
        # wave_age (iterations since the cold start) reaches its bound; until then it is held
        # (still wanted), and pending once let in. While a refill is focused, its bound
        # (age: iterations since the refill began) also keeps a block out of the focus.
        self.bound = ti.field(ti.i32, shape=nb)
        self.held = ti.field(ti.u8, shape=nb)
        self.wave_age = ti.field(ti.i32, shape=())
        self.current = 0  # which buffer holds the state
        # bumped by every change of the activity: what was computed from it (the ascent
        # forest's numbering, ``forest``) holds while it is unchanged
        self.version = 0
        self.every_block = False  # quiet < 0: the active set is off, every block computes

    def _allocate_buffers(self) -> None:
        ix = self.index
        axes = ti.axes(*range(ix.K))
        for _ in range(2):
            f = ti.field(ti.f64)
            if self.layout == "sparse":
                # Taichi 1.7.4 (CPU) skips cells in struct-fors over pointer arrays of some
                # non-power-of-two sizes (3 or 5 blocks per axis); powers of two are safe.
                # Blocks past nb are never activated.
                shape = tuple(1 << max(1, (n - 1).bit_length()) for n in ix.nb)
                blk = ti.root.pointer(axes, shape)
                blk.dense(axes, ix.block).place(f)
                self.block_snodes.append(blk)
            else:
                ti.root.dense(axes, ix.padded).place(f)
            self.buffers.append(f)

    @property
    def src(self):
        """The buffer that holds the current state."""
        return self.buffers[self.current]

    def clear_activity(self) -> None:
        """x = 0 everywhere, every block unreached (sparse: deactivated), no block pending."""
        for i, f in enumerate(self.buffers):
            if self.layout == "sparse":
                self.block_snodes[i].deactivate_all()
            else:
                f.fill(0.0)
        # With the active set off a dense field computes every block, so every cell follows
        # the equation, obstacles' negative activity included (the NumPy test).
        self.live.fill(1 if self.every_block else 0)
        for i in range(2):  # lin is read only where its block has a ref, and written with it
            self.refs[i].fill(-1e300)
            self.narrows[i].fill(1)
        self.current = 0
        self.version += 1
        self.pend.fill(0)
        self.wanted.fill(0)
        self.focus.fill(0)
        self.focusing[None] = 0
        self.host_focusing = False
        self.held.fill(0)
        self.wave_age[None] = 0

    def mark_cells(self, target, flat, value: int) -> None:
        """Set ``target`` (a padded u8 field) at flat cell indices."""
        if flat.size:
            self._mark_cells(target, flat_cells(flat), value)

    @ti.kernel
    def _mark_cells(self, target: ti.template(), flat: ti.types.ndarray(), value: ti.u8):
        for n in range(flat.shape[0]):
            target[self.index.cell_index(flat[n])] = value

    @ti.func
    def block_active(self, src: ti.template(), B):
        """Whether block B of buffer ``src`` may hold activity."""
        active = False
        if ti.static(self.layout == "sparse"):
            active = ti.is_active(src.parent().parent(), B) != 0
        else:
            active = self.live[B] != 0
        return active

    @ti.func
    def steepest(self, src: ti.template(), I, free_only: ti.template()):
        """The neighbour with the most activity above I's (the first in offset order on a
        tie), I itself when none: the greedy ascent's step (``free_only``: into free cells,
        seed equation (2)) and the chain the warm start's invalidation follows (through any
        cell: a newly occupied one still holds the activity that reached past it)."""
        p = I
        best = src[I]
        if ti.static(self.index.unroll_offsets):
            for j in ti.static(range(len(self.index.offsets))):
                J = I + ti.Vector(self.index.offsets[j])
                if self._above(src, J, best, free_only):
                    best, p = src[J], J
        else:
            for j in range(self.index.n_offsets):
                J = self.index.neighbour(I, j)
                if self._above(src, J, best, free_only):
                    best, p = src[J], J
        return p

    @ti.func
    def _above(self, src: ti.template(), J, best, free_only: ti.template()):
        up = False
        if self.index.interior(J):  # Taichi's `and` evaluates both sides: J may be outside
            if ti.static(free_only):  # noqa: SIM108 (a compile-time branch)
                up = self.occ[J] == 0 and src[J] > best
            else:
                up = src[J] > best
        return up

    @ti.func
    def is_target(self, I):
        return self.goal[I] == 1

    def mark_target(self, flat, value: int) -> None:
        """Make the cells at flat indices targets (1) or not (0), with their blocks."""
        if flat.size:
            self._mark_target(flat_cells(flat), value)

    @ti.kernel
    def _mark_target(self, flat: ti.types.ndarray(), value: ti.u8):
        for n in range(flat.shape[0]):
            I = self.index.cell_index(flat[n])
            self.goal[I] = value
            self.goal_block[I // self.index.block] = value
