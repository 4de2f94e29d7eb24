"""The shunting activity field (design.md section 1) in Taichi fields, dense or sparse.

Encoding. Activity decays by ~0.06 per cell, so plain floats underflow after a few dozen cells
(float32) or a few hundred (float64). Each cell therefore stores one float64 ``s``:

* ``s > 0`` encodes positive activity in log form, ``x = exp(s + floor)``;
* ``s <= 0`` is the activity itself (only obstacle cells are ever negative; 0 is "no activity",
  which is also what an inactive sparse block reads as).

The encoding is monotone in x, so greedy ascent compares ``s`` directly. ``floor`` is chosen per
grid below the smallest positive activity any cell can reach: every update gives a cell at least
``mu*b*w*x_j`` of a positive neighbour j, so along any chain of N cells activity stays above
``x_target * (mu_min*b*w_min)^N`` (see ``log_floor``). The target and obstacle cells, whose
activity is O(1), update linearly. Free cells update in block floating point (``_step``): each
cell's activity relative to its block's largest, kept by the step that writes it, so a free
cell costs one log and a multiply; an exact log-domain path serves blocks whose activity spans
more than FAST_RANGE. No value is ever subnormal: every exp() or product whose result could be
is skipped.

Layout. Cells are stored with a one-cell halo (index = cell + 1) so the 26-neighbour loop needs
no bounds checks. Blocks of block^K cells are computed only while positive activity in them or
a neighbour block still changes (the active set), and only once the wave has reached them
(activity on a face next to them), in both layouts. The sparse layout holds those blocks as
pointer blocks, so memory follows the wave; the dense one stores every block and keeps a flag
per block (``live``) where sparse activates a pointer, avoiding pointer lookups. Both compute
the same blocks, so they hold the same field.
"""

import itertools
import math

import numpy as np
import taichi as ti

from . import runtime

LOG_GUARD = -50.0  # exp() of anything below is < 2e-22: dropped instead of computed
# Log range the block-linear sums hold: products of two factors >= e^-300 stay normal floats.
# Blocks whose activity spans more are updated exactly (an exp per neighbour).
FAST_RANGE = 300.0
SERIAL_BLOCKS = 1 << 16  # up to this many blocks, a CPU schedules the active set on one thread


def neighbour_offsets(K: int) -> list[tuple[int, ...]]:
    return [o for o in itertools.product((-1, 0, 1), repeat=K) if any(o)]


def _block_code(o) -> int:
    """Index of a block offset (each axis -1, 0, 1) among the 3^K around a block."""
    code = 0
    for v in o:
        code = code * 3 + v + 1
    return code


def _rows(box) -> int:
    """How many rows along the last axis a box ((lo, hi) per axis) has."""
    return int(np.prod([h - lo for lo, h in zip(box[0][:-1], box[1][:-1], strict=True)]))


def log_floor(cells, widths_unit, a, b, E, mu_min) -> float:
    """A log-activity below anything reachable on this grid (module docstring)."""
    n = int(np.prod(cells))
    w_min = 1.0 / float(np.linalg.norm(widths_unit))
    hop = -math.log(mu_min * b * w_min) if mu_min * b * w_min < 1 else 1.0
    start = abs(math.log(min(b, mu_min * b * E))) + abs(math.log(b)) + 10.0
    return -(n + 2) * (hop + 1.0) - start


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
        self.K = K = len(cells)
        self.cells = tuple(int(c) for c in cells)
        self.layout = layout
        self.block = block
        # The blocks that hold the cells and their halo; every array but the sparse buffers
        # has exactly this shape.
        nb = tuple(-(-(c + 2) // block) for c in self.cells)
        self.nb = nb
        padded = tuple(n * block for n in nb)
        self.padded = padded
        axes = ti.axes(*range(K))
        self.offsets = neighbour_offsets(K)
        self.block_offsets = list(itertools.product((-1, 0, 1), repeat=K))
        self.buffers = []
        self.block_snodes = []
        for _ in range(2):  # the state before and after an iteration
            f = ti.field(ti.f64)
            if layout == "sparse":
                # Taichi 1.7.4 (CPU) skips cells in struct-fors over pointer arrays of some
                # non-power-of-two sizes (3 or 5 blocks per axis, measured); powers of two are
                # safe. Blocks past nb are never activated.
                blk = ti.root.pointer(axes, tuple(1 << max(1, (n - 1).bit_length()) for n in nb))
                blk.dense(axes, block).place(f)
                self.block_snodes.append(blk)
            else:
                ti.root.dense(axes, padded).place(f)
            self.buffers.append(f)
        self.n_blocks = int(np.prod(nb))
        # Block floating point, one set per buffer, written by the step that writes the buffer:
        # lin = exp(s - ref[block]) (0 where s <= 0 or more than the fast range below ref), ref
        # the block's largest positive s (-1e300: none), narrow: its positive cells span <= the
        # fast range. Dense in both layouts: the stencil reads them.
        self.lins = [ti.field(ti.f64, shape=padded) for _ in range(2)]
        self.refs = [ti.field(ti.f64, shape=nb) for _ in range(2)]
        self.narrows = [ti.field(ti.u8, shape=nb) for _ in range(2)]
        self.n_offsets = len(self.offsets)
        self.off = ti.field(ti.i32, shape=(self.n_offsets, K))  # for loops not unrolled
        self.off.from_numpy(np.array(self.offsets, dtype=np.int32))
        self.n_blocks_around = len(self.block_offsets)
        self.boff = ti.field(ti.i32, shape=(self.n_blocks_around, K))  # index = block code
        self.boff.from_numpy(np.array(self.block_offsets, dtype=np.int32))
        assert all(_block_code(o) == c for c, o in enumerate(self.block_offsets))
        # The step's work list and its per-worker scratch: a worker scales a block's
        # (block+2)^K tile of lin into one frame, then sums the 26 neighbours axis by axis
        # (the weights depend only on which axes an offset moves along), 2^K partial sums
        # per cell instead of 26 reads. A CPU runs a few workers per core over contiguous
        # runs of the list (the scratch stays in L1); a GPU one worker per block.
        self.todo = ti.field(ti.i32, shape=self.n_blocks)
        self.n_todo = ti.field(ti.i32, shape=())
        on_cpu = schedule == "host"
        self.serial_schedule = on_cpu and self.n_blocks <= SERIAL_BLOCKS
        self.n_workers = min(self.n_blocks, 64 if on_cpu else 16384)
        # Taichi's CPU backend hands a range-for out in chunks of up to 512 iterations (loops
        # of 64 and 512 ran on one thread, 1024 on two, measured), so a worker is the first
        # iteration of a 512-long stride; the others return at once.
        self.worker_stride = 512 if on_cpu else 1
        self.tile = block + 2
        self.tile_cells = self.tile**K
        self.scr = ti.field(ti.f64, shape=self.n_workers * 2**K * self.tile_cells)
        self.facw = ti.field(ti.f64, shape=(self.n_workers, 3**K))  # exp(ref[B+o] - R)
        self.xrw = ti.field(ti.f64, shape=self.n_workers * block**K)  # x'/e^R per cell
        self.wsub = ti.field(ti.f64, shape=2**K)  # weight per set of moving axes (bit k: axis k)
        # The boxes the step loops over, (lo, hi) per axis: the tile, the region each axis'
        # pass covers (axes before k whole, k and after inner), the block's cells.
        self.box_tile = ((0,) * K, (self.tile,) * K)
        self.box_stage = [
            ((0,) * k + (1,) * (K - k), (self.tile,) * k + (block + 1,) * (K - k)) for k in range(K)
        ]
        self.box_block = ((0,) * K, (block,) * K)
        # Active set. pend: the block's positive activity changed by more than the quiet
        # tolerance when last computed, or a change touched it; its neighbourhood computes at
        # the next iteration (dirty, listed in todo).
        self.pend = ti.field(ti.u8, shape=nb)
        self.dirty = ti.field(ti.u8, shape=nb)
        self._every_block = False  # quiet < 0: the active set is off
        self.occ = ti.field(ti.u8, shape=padded)
        self.w = ti.field(ti.f64, shape=len(self.offsets))
        self.par = ti.field(ti.f64, shape=7)  # a, b, c, E, floor, quiet tolerance, fast range
        self.target = ti.Vector.field(K, ti.i32, shape=())
        self.has_target = ti.field(ti.i32, shape=())
        self.delta = ti.field(ti.f64, shape=())
        self.sampled_reached = ti.field(ti.i32, shape=())
        # Blocks computed by all steps so far: the field's work, free of the timing noise
        # (benchmarks compare it between planners)
        self.blocks_computed = ti.field(ti.i64, shape=())
        self.last_reached_share = 0.0  # of the grid, at the last predict_stale_share
        self.max_path = int(np.prod(self.cells)) + 1
        self.path = ti.Vector.field(K, ti.i32, shape=self.max_path)
        self._head = np.zeros(K + 1, dtype=np.int32)
        self.wanted = ti.field(ti.u8, shape=nb)
        # dense: the block may hold activity (sparse: its pointer is active). A block that is
        # not live holds 0 in both buffers and in lin, as an inactive sparse block reads.
        self.live = ti.field(ti.u8, shape=nb)
        self.parent = ti.field(ti.i32, shape=padded)  # ascent step of each cell (flat index)
        # the invalidation whose search last computed parent[I] ("search" computes only the
        # cells it meets, so an epoch per call stands in for clearing the field)
        self.parent_epoch = ti.field(ti.i32, shape=padded)
        self._epoch = 0
        self.stale = ti.field(ti.u8, shape=padded)
        self.queue = ti.field(ti.i32, shape=int(np.prod(padded)))  # stale cells, flat, in order
        self._rng = np.random.default_rng(0)  # reseeded by configure
        self.current = 0

    # ------------------------------------------------------------------ set-up
    def configure(
        self, widths_unit, a, b, c, E, floor, quiet: float = 1e-9, fast_range: float = FAST_RANGE
    ) -> None:
        """Weights 1/|d_ij| from the cell widths in the weight unit (degrees by default).
        ``fast_range`` <= FAST_RANGE; 0 sends every block with a spread down the exact path.
        New parameters (the floor is the encoding itself) restart the field from zero."""
        if not 0.0 <= fast_range <= FAST_RANGE:
            raise ValueError(f"fast_range must be in [0, {FAST_RANGE}]")
        w = np.asarray(widths_unit, dtype=float)
        weights = [1.0 / float(np.linalg.norm(np.array(o) * w)) for o in self.offsets]
        self.w.from_numpy(np.array(weights))
        moving = [[k for k in range(self.K) if m >> k & 1] for m in range(2**self.K)]
        self.wsub.from_numpy(
            np.array([1.0 / float(np.linalg.norm(w[ax])) if ax else 0.0 for ax in moving])
        )
        self.par.from_numpy(np.array([a, b, c, E, floor, quiet, fast_range], dtype=float))
        self._every_block = quiet < 0
        self._rng = np.random.default_rng(0)  # the stale-share draws repeat planner by planner
        self.reset()

    def set_target(self, cell) -> None:
        if cell is None:
            self.has_target[None] = 0
        else:
            self.target[None] = [int(v) + 1 for v in cell]
            self.has_target[None] = 1
            self._reach_target()
        self.touch_all()

    def set_occupancy(self, occupied: np.ndarray) -> None:
        padded = np.zeros(self.padded, dtype=np.uint8)
        padded[tuple(slice(1, c + 1) for c in self.cells)] = occupied.astype(np.uint8)
        self.occ.from_numpy(padded)
        self.touch_all()

    def set_cells(self, flat: np.ndarray, value: int) -> None:
        """Mark flat cell indices occupied (1) or free (0)."""
        if flat.size:
            flat = _flat_cells(flat)
            self._mark_cells(self.occ, flat, value)
            self._touch_cells(flat)

    def reset(self) -> None:
        """Cold start: x = 0 everywhere."""
        for i, f in enumerate(self.buffers):
            if self.layout == "sparse":
                self.block_snodes[i].deactivate_all()
            else:
                f.fill(0.0)
        # With the active set off (quiet < 0) a dense field computes every block, so every
        # cell follows the equation, obstacles' negative activity included (the NumPy test).
        self.live.fill(1 if self._every_block else 0)
        for i in range(2):  # lin is read only where its block has a ref, and written with it
            self.refs[i].fill(-1e300)
            self.narrows[i].fill(1)
        self.current = 0
        # Only the target's neighbourhood can change: cells without positive activity next to
        # them stay at 0 (obstacle cells keep 0 instead of going negative in blocks the wave
        # has not reached; [x]+ and paths are the same).
        self.pend.fill(0)
        self.wanted.fill(0)
        if self.has_target[None]:
            self._reach_target()

    # ------------------------------------------------------------------ kernels
    @ti.func
    def _interior(self, I):
        ok = True
        for k in ti.static(range(self.K)):
            if I[k] < 1 or I[k] > self.cells[k]:
                ok = False
        return ok

    @ti.func
    def _block_active(self, src: ti.template(), B):
        active = False
        if ti.static(self.layout == "sparse"):
            active = ti.is_active(src.parent().parent(), B) != 0
        else:
            active = self.live[B] != 0
        return active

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

    @ti.func
    def _ravel(self, I, dims: ti.template()):
        """The C-order flat index of I in an array of shape dims."""
        f = 0
        for k in ti.static(range(self.K)):
            f = f * dims[k] + I[k]
        return f

    @ti.func
    def _unravel(self, f, dims: ti.template()):
        I = ti.Vector([0] * self.K)
        rest = f
        for k in ti.static(range(self.K - 1, -1, -1)):
            I[k] = ti.cast(rest % dims[k], ti.i32)
            rest = rest // dims[k]
        return I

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

    @ti.func
    def _cell_index(self, f):
        """The stored index (with the halo) of flat C-order cell index f."""
        return self._unravel(ti.cast(f, ti.i64), self.cells) + 1

    @ti.func
    def _block_in_range(self, J):
        ok = True
        for k in ti.static(range(self.K)):
            if J[k] < 0 or J[k] >= self.nb[k]:
                ok = False
        return ok

    @ti.func
    def _neighbour(self, I, j):
        """I + offset j, for loops over j that are not unrolled (rare paths: less to compile)."""
        J = I
        for k in ti.static(range(self.K)):
            J[k] += self.off[j, k]
        return J

    @ti.func
    def _block_around(self, B, c):
        J = B
        for k in ti.static(range(self.K)):
            J[k] += self.boff[c, k]
        return J

    @ti.func
    def _decode(self, s, floor):
        x = 0.0
        if s > 0:
            if s + floor > LOG_GUARD:
                x = ti.exp(s + floor)
        else:
            x = s
        return x

    @ti.func
    def _linear(self, s0, S, mu, is_target, occupied):
        """The target and obstacle cells, whose activity is O(1): the update as written."""
        a, b, c, E, floor = self.par[0], self.par[1], self.par[2], self.par[3], self.par[4]
        x0 = self._decode(s0, floor)
        Ip = E if is_target else 0.0
        In = E if occupied else 0.0
        x1 = x0 + mu * (-a * x0 + (b - x0) * (Ip + S) - (c + x0) * In)
        x1 = ti.math.clamp(x1, -c, b)
        s1 = x1
        if x1 > 0:
            s1 = ti.log(x1) - floor
        return s1

    @ti.func
    def _exact(self, src: ti.template(), I, s0, mu, is_target, occupied):
        """One cell in the pure log domain, an exp per neighbour: for blocks whose activity
        spans more than the linear sums can hold (mazes, where a thin wall separates corridors
        whose activities differ by e^-700 and more)."""
        a, b, floor = self.par[0], self.par[1], self.par[4]
        mx = -1e300
        for j in range(self.n_offsets):
            v = src[self._neighbour(I, j)]
            if v > 0:
                mx = ti.max(mx, v)
        found = mx > 0
        sigma = 0.0
        if found:
            acc = 0.0
            for j in range(self.n_offsets):
                v = src[self._neighbour(I, j)]
                if v > 0 and v - mx > -700.0:
                    acc += self.w[j] * ti.exp(v - mx)
            sigma = mx + ti.log(acc)
        S = 0.0
        if found and sigma + floor > LOG_GUARD:
            S = ti.exp(sigma + floor)
        s1 = 0.0
        if not occupied and not is_target:
            # free cell: x' = x (1 - mu (a + S)) + mu b S
            if found:
                src_term = ti.log(mu * b) + sigma
                if s0 > 0:
                    p = s0 + ti.log(1.0 - mu * (a + S))
                    hi = ti.max(p, src_term)
                    lo = ti.min(p, src_term)
                    s1 = hi
                    if lo - hi > LOG_GUARD:
                        s1 = hi + ti.log(1.0 + ti.exp(lo - hi))
                else:
                    s1 = src_term
            elif s0 > 0:
                s1 = s0 + ti.log(1.0 - mu * a)
            s1 = ti.min(s1, ti.log(b) - floor)
        else:
            s1 = self._linear(s0, S, mu, is_target, occupied)
        return s1

    @ti.func
    def _tile_flat(self, t):
        return self._ravel(t, self.box_tile[1])

    @ti.func
    def _frame(self, B, w, ref: ti.template(), narrow: ti.template()):
        """R, the largest ref of the 3^K blocks around B, and each one's factor exp(ref - R)
        into the worker's facw; fast = 1 when the linear sums are exact (every block narrow
        and within the fast range of R)."""
        fast_range = self.par[6]
        R = -1e300
        for c in range(self.n_blocks_around):
            J = self._block_around(B, c)
            if self._block_in_range(J):
                R = ti.max(R, ref[J])
        fast = 1
        for c in range(self.n_blocks_around):
            J = self._block_around(B, c)
            f = 0.0
            if self._block_in_range(J) and ref[J] > -1e299:
                d = ref[J] - R
                if d >= -fast_range:
                    f = ti.exp(d)
                else:
                    fast = 0
                if narrow[J] == 0:
                    fast = 0
            self.facw[w, c] = f
        return R, fast

    @ti.func
    def _lead(self, r, z, box: ti.template()):
        """Row r of a box ((lo, hi) per axis, row-major): its first K-1 indices, the last z.
        Loops over a box are rows of plain ranges along the last axis: Taichi's ti.ndrange
        loops inside a task cost ~4x as much per element (measured)."""
        t = ti.Vector([0] * self.K)
        t[self.K - 1] = z
        rest = r
        for k in ti.static(range(self.K - 2, -1, -1)):
            n = ti.static(box[1][k] - box[0][k])
            t[k] = rest % n + ti.static(box[0][k])
            rest = rest // n
        return t

    @ti.func
    def _neighbour_sums(self, B, w, lin: ti.template()):
        """Fill the worker's scratch: slot 0 the block's tile of lin in the frame (facw), slot
        M (a set of axes) the sum over the offsets that move along exactly the axes in M."""
        K = ti.static(self.K)
        T = ti.static(self.tile)
        TK = ti.static(self.tile_cells)
        sw = w * (2**K * TK)
        base = B * self.block
        box = ti.static(self.box_tile)
        for r in range(ti.static(_rows(box))):
            t = self._lead(r, 0, box)
            code = 0
            inside = True
            for k in ti.static(range(K - 1)):
                code = code * 3 + ti.select(t[k] == 0, 0, ti.select(t[k] == T - 1, 2, 1))
                if base[k] + t[k] - 1 < 0 or base[k] + t[k] - 1 >= self.padded[k]:
                    inside = False
            row = sw + self._tile_flat(t)
            for z in range(T):
                t[K - 1] = z
                I = base + t - 1
                v = 0.0
                if inside and I[K - 1] >= 0 and I[K - 1] < ti.static(self.padded[K - 1]):
                    c = code * 3 + ti.select(z == 0, 0, ti.select(z == T - 1, 2, 1))
                    v = lin[I] * self.facw[w, c]
                self.scr[row + z] = v
        for k in ti.static(range(K - 1, -1, -1)):  # last axis first
            stride = ti.static(T ** (K - 1 - k))
            sbox = ti.static(self.box_stage[k])
            for r in range(ti.static(_rows(sbox))):
                row = sw + self._tile_flat(self._lead(r, 0, sbox))
                for z in range(1, T - 1):
                    for m in ti.static(range(2 ** (K - 1 - k))):  # sets of the axes after k
                        i = row + z + ti.static((m << (k + 1)) * TK)
                        self.scr[i + ti.static((1 << k) * TK)] = (
                            self.scr[i - stride] + self.scr[i + stride]
                        )

    @ti.kernel
    def _step(
        self,
        src: ti.template(),
        dst: ti.template(),
        lin: ti.template(),
        lin_dst: ti.template(),
        ref: ti.template(),
        ref_dst: ti.template(),
        narrow: ti.template(),
        narrow_dst: ti.template(),
        mu: ti.f64,
    ) -> ti.f64:
        """One Jacobi iteration over the listed blocks. Where a block's neighbourhood is narrow
        (``fast``) a free cell costs one log: with R the neighbourhood's reference,
        x' / e^R = own (1 - mu (a + S)) + mu b acc, own and acc from the scaled tile. The step
        also writes the block scaling of dst, so the next iteration needs no exp per cell."""
        self.delta[None] = 0.0
        a, b, floor, fast_range = self.par[0], self.par[1], self.par[4], self.par[6]
        top = ti.log(b) - floor
        blk = ti.static(self.block)
        TK = ti.static(self.tile_cells)
        BK = ti.static(self.block**self.K)
        n = self.n_todo[None]
        self.blocks_computed[None] += ti.cast(n, ti.i64)
        nw = self.n_workers
        per = n // nw
        extra = n % nw
        for g in range(nw * self.worker_stride):
            if g % self.worker_stride != 0:
                continue
            w = g // self.worker_stride
            first = w * per + ti.min(w, extra)
            last = first + per + ti.select(w < extra, 1, 0)
            sw = w * (2**self.K * TK)
            for q in range(first, last):
                B = self._unravel(self.todo[q], self.nb)
                if not self._block_active(src, B):
                    continue
                R, fast = self._frame(B, w, ref, narrow)
                eR = 0.0
                if R + floor > LOG_GUARD:
                    eR = ti.exp(R + floor)
                if fast:
                    self._neighbour_sums(B, w, lin)
                base = B * blk
                bd = 0.0
                m1 = -1e300  # the written block's largest and smallest positive s
                lo1 = 1e300
                bbox = ti.static(self.box_block)
                for r in range(ti.static(_rows(bbox))):
                    for z in range(blk):
                        L = self._lead(r, z, bbox)
                        I = base + L
                        cell = w * BK + r * blk + z
                        self.xrw[cell] = -1.0  # lin from exp(s - ref) unless set below
                        if not self._interior(I):
                            continue
                        s0 = src[I]
                        is_target = self.has_target[None] == 1 and (self.target[None] == I).all()
                        occupied = self.occ[I] != 0
                        s1 = 0.0
                        if fast:
                            f = sw + self._tile_flat(L + 1)
                            acc = 0.0
                            for m in ti.static(range(1, 2**self.K)):
                                acc += self.wsub[m] * self.scr[f + m * TK]
                            S = 0.0
                            if acc > 1e-250:
                                S = acc * eR
                            if not occupied and not is_target:
                                xr = self.scr[f] * (1.0 - mu * (a + S)) + mu * b * acc
                                if xr > 0:
                                    s1 = R + ti.log(xr)
                                    if s1 > top:
                                        s1 = top
                                    else:
                                        self.xrw[cell] = xr
                            else:
                                s1 = self._linear(s0, S, mu, is_target, occupied)
                        else:
                            s1 = self._exact(src, I, s0, mu, is_target, occupied)
                        # Change over two iterations (dst still holds the state before src): with
                        # the seed's parameters the clamped target cell settles into a 2-cycle.
                        # Only positive activity reaches neighbours ([x]+) and paths, so an
                        # obstacle cell sinking below 0 does not keep its neighbourhood busy.
                        s_prev = dst[I]
                        change = 0.0
                        if (s_prev > 0) != (s1 > 0):
                            change = 1e30
                        elif s1 > 0:
                            change = ti.abs(s1 - s_prev)
                        bd = ti.max(bd, change)
                        dst[I] = s1
                        if s1 > 0:
                            m1 = ti.max(m1, s1)
                            lo1 = ti.min(lo1, s1)
                if self._may_reach_new_blocks(B, dst):
                    self._want_from_faces(B, dst)
                gap = R - m1  # x' / e^ref1 = (x' / e^R) e^gap
                scale = 0.0
                if m1 > -1e299 and ti.abs(gap) < 700.0:
                    scale = ti.exp(gap)
                for r in range(ti.static(_rows(bbox))):
                    for z in range(blk):
                        L = self._lead(r, z, bbox)
                        I = base + L
                        cell = w * BK + r * blk + z
                        x = 0.0
                        if self._interior(I):
                            s1 = dst[I]
                            if s1 > 0 and s1 - m1 >= -fast_range:
                                xr = self.xrw[cell]
                                if xr > 0 and scale > 0:  # noqa: SIM108 (a select pays the exp)
                                    x = xr * scale
                                else:
                                    x = ti.exp(s1 - m1)
                        lin_dst[I] = x
                ref_dst[B] = m1
                narrow_dst[B] = ti.u8(1 if m1 - lo1 <= fast_range or m1 < 0 else 0)
                if bd > self.par[5]:
                    self.pend[B] = ti.u8(1)
                ti.atomic_max(self.delta[None], bd)
        return self.delta[None]

    @ti.func
    def _may_reach_new_blocks(self, B, dst: ti.template()):
        """Whether a block around B is still to be reached (in dst, the next iteration's
        source): where the wave has covered every block around, the face checks are skipped."""
        new = 0
        for c in range(self.n_blocks_around):
            J = self._block_around(B, c)
            if self._block_in_range(J) and not self._block_active(dst, J):
                new = 1
        return new

    @ti.func
    def _want_from_faces(self, B, dst: ti.template()):
        """Flag the blocks that a positive cell on a face of block B (just written) touches;
        activated by the next schedule, since a struct-for must not race with structural
        changes of its tree. A loop of its own: inside the update's loop these checks cost
        1.35x a full iteration; and runtime loops over the offsets: unrolled, they took the
        dense step 3-7x as long to compile (measured)."""
        base = B * self.block
        bbox = ti.static(self.box_block)
        last = self.block - 1
        for r in range(ti.static(_rows(bbox))):
            for z in range(self.block):
                L = self._lead(r, z, bbox)
                I = base + L
                on_face = False
                for k in ti.static(range(self.K)):
                    if L[k] == 0 or L[k] == last:
                        on_face = True
                if on_face and self._interior(I) and dst[I] > 0:
                    for j in range(self.n_offsets):
                        hit = True
                        for k in ti.static(range(self.K)):
                            o = self.off[j, k]
                            if (o < 0 and L[k] != 0) or (o > 0 and L[k] != last):
                                hit = False
                        J = self._neighbour(B, j)
                        if hit and self._block_in_range(J):
                            self.wanted[J] = ti.u8(1)

    @ti.kernel
    def _ascend(
        self,
        src: ti.template(),
        start: ti.types.ndarray(),
        max_steps: ti.i32,
        out: ti.types.ndarray(),
    ):
        cur = ti.Vector([0] * self.K)
        for k in ti.static(range(self.K)):
            cur[k] = start[k] + 1
        self.path[0] = cur
        n = 1
        while n < max_steps:
            if self.has_target[None] == 1 and (cur == self.target[None]).all():
                break
            best = src[cur]
            nxt = cur
            for j in ti.static(range(len(self.offsets))):
                J = cur + ti.Vector(self.offsets[j])
                if self._interior(J) and self.occ[J] == 0:
                    v = src[J]
                    if v > best:
                        best = v
                        nxt = J
            if (nxt == cur).all():
                break
            cur = nxt
            self.path[n] = cur
            n += 1
        out[0] = n
        for k in ti.static(range(self.K)):
            out[k + 1] = cur[k] - 1

    @ti.kernel
    def _copy_path(self, n: ti.i32, out: ti.types.ndarray()):
        for i in range(n):
            for k in ti.static(range(self.K)):
                out[i, k] = self.path[i][k] - 1

    # ------------------------------------------------------------------ warm start
    @ti.kernel
    def _mark_parents(self, src: ti.template()):
        """parent = the cell's ascent step (itself at a peak); stale seeds from newly occupied."""
        for I in ti.grouped(src):
            p = I
            if self._interior(I) and src[I] > 0:
                p = self._steepest(src, I)
            self.parent[I] = self._ravel(p, self.padded)

    @ti.func
    def _steepest(self, src: ti.template(), I):
        """The neighbour with the most activity above I's (the first in offset order on a
        tie), I itself when none: one step of every ascent chain the warm start follows."""
        p = I
        best = src[I]
        for j in ti.static(range(len(self.offsets))):
            J = I + ti.Vector(self.offsets[j])
            if self._interior(J) and src[J] > best:
                best = src[J]
                p = J
        return p

    @ti.kernel
    def _jump(self, src: ti.template()) -> ti.i32:
        """One round of pointer jumping: a cell is stale if any cell up its ascent chain is.
        Rounds double the chain length covered, so a chain of L cells needs log2(L) rounds."""
        changed = 0
        for I in ti.grouped(src):
            P = self._unravel(self.parent[I], self.padded)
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
        """x = 0 in both buffers, its block pending. The blocks' refs may now be higher than
        their largest cell: lin and ref stay consistent, only less tightly scaled."""
        a[I] = 0.0
        b[I] = 0.0
        self.lins[0][I] = 0.0
        self.lins[1][I] = 0.0
        self.pend[I // self.block] = ti.u8(1)
        self.stale[I] = ti.u8(0)

    @ti.kernel
    def _drop_empty_blocks(self, a: ti.template(), b: ti.template()):
        """Deactivate blocks left without positive activity, so the refill after an
        invalidation costs what a cold wave over the same region costs. A dense block is
        zeroed (its obstacle cells' negative activity too), as a deactivated one reads."""
        for B in ti.grouped(ti.ndrange(*self.nb)):
            if self._block_active(a, B) and self._block_active(b, B):
                base = B * self.block
                m = 0.0
                for L in ti.grouped(ti.ndrange(*([self.block] * self.K))):
                    m = ti.max(m, a[base + L], b[base + L])
                holds_target = (
                    self.has_target[None] == 1 and (self.target[None] // self.block == B).all()
                )
                if m <= 0 and not holds_target:
                    if ti.static(self.layout == "sparse"):
                        ti.deactivate(a.parent().parent(), B)
                        ti.deactivate(b.parent().parent(), B)
                    else:
                        for L in ti.grouped(ti.ndrange(*([self.block] * self.K))):
                            a[base + L] = 0.0
                            b[base + L] = 0.0
                            self.lins[0][base + L] = 0.0
                            self.lins[1][base + L] = 0.0
                        self.live[B] = ti.u8(0)

    def invalidate(
        self, roots: np.ndarray, limit: int | None = None, method: str | None = None
    ) -> int | None:
        """Zero the activity that reached cells only through ``roots`` (flat cell indices that
        just became occupied): D* Lite's RAISE wave over the field's ascent forest. Returns how
        many cells were reset, or None, with nothing reset, when more than ``limit`` would be
        (the caller restarts cold instead: refilling most of the grid costs more).

        ``method`` "search" walks the forest down from the roots, one thread, stopping at the
        limit, and computes the ascent step only of the cells it meets: on 2 CPU cores at 64^3
        0.8-1.2 ms for a change that stales 0.7% of the grid and 20-24 ms for 60%, against
        19-33 ms for either with "jump", which computes every cell's step, then pointer-jumps
        in log2(chain length) parallel rounds: what a GPU wants (benchmarks/
        bench_invalidation.py). The default follows the schedule; both reset exactly the same
        cells (tested)."""
        if roots.size == 0:
            return 0
        if method is None:
            method = "search" if self.schedule == "host" else "jump"
        if method not in ("search", "jump"):
            raise ValueError("method must be 'search' or 'jump'")
        limit = self.max_path if limit is None else int(limit)
        src = self.src
        roots = _flat_cells(roots)
        if method == "search":
            self._epoch += 1
            if self._epoch == 2**31 - 1:
                self.parent_epoch.fill(0)
                self._epoch = 1
            n = int(
                self._search_stale(src, roots, min(limit, self.queue.shape[0] - 1), self._epoch)
            )
            if n > limit:
                self._unmark_queued(n)
                return None
            self._reset_queued(self.buffers[0], self.buffers[1], n)
        else:
            self._mark_parents(src)
            self._mark_cells(self.stale, roots, 1)
            for _ in range(64):
                if self._jump(src) == 0:
                    break
            if int(self._count_stale()) > limit:
                self.stale.fill(0)
                return None
            n = int(self._clear_stale(self.buffers[0], self.buffers[1]))
        if not (self.layout == "dense" and self._every_block):
            self._drop_empty_blocks(self.buffers[0], self.buffers[1])
        return n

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
                R = self._cell_index(roots[r])
                if self.stale[R] == 0 and tail <= limit:
                    self.stale[R] = ti.u8(1)
                    self.queue[tail] = self._ravel(R, self.padded)
                    tail += 1
            head = 0
            while head < tail and tail <= limit:
                f = self.queue[head]
                F = self._unravel(f, self.padded)
                head += 1
                top = src[F]
                for j in range(self.n_offsets):
                    I = self._neighbour(F, j)
                    if (
                        tail <= limit
                        and self._interior(I)
                        and self.stale[I] == 0
                        and 0 < src[I] < top
                        and self._ascent_step(src, I, epoch) == f
                    ):
                        self.stale[I] = ti.u8(1)
                        self.queue[tail] = self._ravel(I, self.padded)
                        tail += 1
        return tail

    @ti.func
    def _ascent_step(self, src: ti.template(), I, epoch):
        """``_mark_parents``' parent of an interior cell with activity, memoised per epoch."""
        if self.parent_epoch[I] != epoch:
            self.parent[I] = self._ravel(self._steepest(src, I), self.padded)
            self.parent_epoch[I] = epoch
        return self.parent[I]

    @ti.kernel
    def _reset_queued(self, a: ti.template(), b: ti.template(), n: ti.i32):
        for i in range(n):
            self._zero_cell(a, b, self._unravel(self.queue[i], self.padded))

    @ti.kernel
    def _unmark_queued(self, n: ti.i32):
        for i in range(ti.min(n, self.queue.shape[0])):
            self.stale[self._unravel(self.queue[i], self.padded)] = ti.u8(0)

    @ti.kernel
    def _count_stale(self) -> ti.i32:
        n = 0
        for I in ti.grouped(self.stale):
            if self.stale[I] != 0:
                n += 1
        return n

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

    def reach_distance(self, cell, radius: int) -> int:
        """Chebyshev distance from ``cell`` to the nearest cell with positive activity
        (0: the cell itself has some), ``radius + 1`` when none is that close. After an
        invalidation, a refill wave moves one cell per iteration: the start's ascent is
        valid again after about this many iterations, minus one (measured in the random
        world's crossing, 5-7 iterations at distances 6-8)."""
        return int(self._reach_distance(self.src, np.asarray(cell, dtype=np.int32), int(radius)))

    @ti.kernel
    def _reach_distance(self, src: ti.template(), cell: ti.types.ndarray(), r: ti.i32) -> ti.i32:
        best = r + 1
        for _ in range(1):  # one thread: one read when the cell has activity (a change that
            # left the start's ascent alone), else (2r + 1)^K
            C = ti.Vector([0] * self.K)
            for k in ti.static(range(self.K)):
                C[k] = cell[k] + 1
            if src[C] > 0:
                best = 0
            else:
                for J in ti.grouped(ti.ndrange(*([(-r, r + 1)] * self.K))):
                    I = C + J
                    if self._interior(I) and src[I] > 0:
                        d = 0
                        for k in ti.static(range(self.K)):
                            d = ti.max(d, ti.abs(J[k]))
                        best = ti.min(best, d)
        return best

    def predict_stale_share(
        self,
        roots: np.ndarray,
        samples: int = 1024,
        decide_at: float | None = None,
        batch: int = 128,
    ) -> float:
        """The share of the cells the field has reached (positive activity) that
        ``invalidate(roots)`` would reset, estimated from the ascent chains of up to
        ``samples`` reached random cells (binomial error ~1.5% at 1024), in a fraction of the
        invalidation's cost: a change that would wipe most of the field can restart cold
        without paying for the invalidation first. Reached, not the grid: a young field that
        covers a fifth of the grid loses its lead over a cold wave at a fifth of the share
        (measured). ``last_reached_share`` keeps the share of the grid reached. With
        ``decide_at`` (the share a decision turns on) cells are drawn ``batch`` at a time
        until the estimate lies more than 2.5 standard errors from it: most changes stale
        ~0% or far more, and settle in one batch. Unreached draws cost no chain, so up to
        16 x ``samples`` are drawn to find ``samples`` reached ones, each round drawing what
        should reach another batch."""
        self.last_reached_share = 0.0
        if roots.size == 0:
            return 0.0
        roots = _flat_cells(roots)
        self._mark_cells(self.stale, roots, 1)
        hits = reached = drawn = 0
        while reached < samples and drawn < 16 * samples:
            n = batch if decide_at is not None else samples
            if drawn:  # as many draws as should reach another batch (or all samples)
                n = min(16 * samples - drawn, math.ceil(n * drawn / max(reached, drawn / 16)))
            starts = np.stack([self._rng.integers(0, c, n) for c in self.cells], axis=1).astype(
                np.int32
            )
            # the stride spreads a short list over the CPU's threads (see worker_stride)
            stride = self.worker_stride if n < 1024 else 1
            hits += int(self._sample_stale(self.src, starts, self.max_path, stride))
            reached += int(self.sampled_reached[None])
            drawn += n
            if reached == 0:
                continue
            share = hits / reached
            error = math.sqrt(max(share * (1.0 - share), 1.0 / reached) / reached)
            if decide_at is not None and abs(share - decide_at) > 2.5 * error:
                break
        self._mark_cells(self.stale, roots, 0)
        self.last_reached_share = reached / drawn
        return hits / reached if reached else 0.0

    @ti.kernel
    def _sample_stale(
        self, src: ti.template(), starts: ti.types.ndarray(), max_steps: ti.i32, stride: ti.i32
    ) -> ti.i32:
        """How many of the start cells have a stale cell on their ascent chain, the chain
        ``_mark_parents`` and ``_jump`` follow (argmax of positive activity); how many have
        positive activity into ``sampled_reached``."""
        hits = 0
        self.sampled_reached[None] = 0
        for g in range(starts.shape[0] * stride):  # a chain per CPU task
            if g % stride != 0:
                continue
            s = g // stride
            cur = ti.Vector([0] * self.K)
            for k in ti.static(range(self.K)):
                cur[k] = starts[s, k] + 1
            stale = 0
            steps = 0
            if src[cur] > 0:
                self.sampled_reached[None] += 1
            else:
                steps = max_steps  # unreached: no chain, not counted
            while steps < max_steps:
                if self.stale[cur] != 0:
                    stale = 1
                    break
                nxt = self._steepest(src, cur)
                if (nxt == cur).all():
                    break
                cur = nxt
                steps += 1
            hits += stale
        return hits

    def zero_cells(self, flat: np.ndarray) -> None:
        """Reset cells to x = 0 in both buffers (freed cells drop their obstacle activity)."""
        if flat.size:
            self._zero_listed(self.buffers[0], self.buffers[1], _flat_cells(flat))

    @ti.kernel
    def _zero_listed(self, a: ti.template(), b: ti.template(), flat: ti.types.ndarray()):
        for n in range(flat.shape[0]):
            self._zero_cell(a, b, self._cell_index(flat[n]))

    # ------------------------------------------------------------------ API
    @property
    def src(self):
        return self.buffers[self.current]

    def step(self, mu: float) -> float:
        """One Jacobi iteration; returns the largest change of any cell over the last two
        iterations (log units; 1e30 where a cell changed sign)."""
        c, d = self.current, 1 - self.current
        if self._every_block:
            self.touch_all()
        self._schedule(self.buffers[c])
        delta = self._step(
            self.buffers[c],
            self.buffers[d],
            self.lins[c],
            self.lins[d],
            self.refs[c],
            self.refs[d],
            self.narrows[c],
            self.narrows[d],
            mu,
        )
        self.current = 1 - self.current
        return float(delta)

    def ascend_head(self, start_cell) -> tuple[int, np.ndarray]:
        """Greedy ascent (seed equation (2)) from a cell: its length and last cell."""
        self._ascend(self.src, np.asarray(start_cell, dtype=np.int32), self.max_path, self._head)
        return int(self._head[0]), self._head[1:].copy()

    def ascend(self, start_cell) -> np.ndarray:
        """The whole ascent path: (n, K) cell indices, starting at start_cell."""
        n, _ = self.ascend_head(start_cell)
        out = np.zeros((n, self.K), dtype=np.int32)
        self._copy_path(n, out)
        return out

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


def _flat_cells(flat: np.ndarray) -> np.ndarray:
    """Flat cell indices as the kernels take them (one dtype: one compiled instance)."""
    return np.ascontiguousarray(flat, dtype=np.int64)
