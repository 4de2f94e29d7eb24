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
activity is O(1), update linearly. Free cells update in block floating point (``_prepare``,
``_step``): one exp per cell to scale it to its block, one log to encode the result, and an
exact log-domain path for blocks whose activity spans more than FAST_RANGE. No value is ever
subnormal: every exp() or product whose result could be is skipped.

Layout. Cells are stored with a one-cell halo (index = cell + 1) so the 26-neighbour loop needs
no bounds checks. Blocks of block^K cells are computed only while they or a neighbour change
(the active set), in both layouts. The sparse layout is pointer blocks, activated when activity
reaches their face, so memory follows the wave; the dense one avoids pointer lookups.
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


def neighbour_offsets(K: int) -> list[tuple[int, ...]]:
    return [o for o in itertools.product((-1, 0, 1), repeat=K) if any(o)]


def _block_code(o) -> int:
    """Index of a block offset (each axis -1, 0, 1) among the 3^K around a block."""
    code = 0
    for v in o:
        code = code * 3 + v + 1
    return code


def _weight_table(offsets):
    """Per neighbour j: the codes of the blocks it can fall in and its first table entry. Case c
    of neighbour j: bit i set means the neighbour leaves the cell's block along j's i-th moving
    axis, so it lies in the block offset by o_j on those axes."""
    codes, base, n = [], [], 0
    for o in offsets:
        moving = [k for k, v in enumerate(o) if v]
        cases = []
        for case in range(2 ** len(moving)):
            block = [0] * len(o)
            for bit, k in enumerate(moving):
                if case >> bit & 1:
                    block[k] = o[k]
            cases.append(_block_code(block))
        codes.append(cases)
        base.append(n)
        n += len(cases)
    return codes, base


def log_floor(cells, widths_unit, a, b, E, mu_min) -> float:
    """A log-activity below anything reachable on this grid (module docstring)."""
    n = int(np.prod(cells))
    w_min = 1.0 / float(np.linalg.norm(widths_unit))
    hop = -math.log(mu_min * b * w_min) if mu_min * b * w_min < 1 else 1.0
    start = abs(math.log(min(b, mu_min * b * E))) + abs(math.log(b)) + 10.0
    return -(n + 2) * (hop + 1.0) - start


@ti.data_oriented
class ActivityField:
    def __init__(self, cells, layout: str = "sparse", block: int = 4):
        if layout not in ("sparse", "dense"):
            raise ValueError("layout must be 'sparse' or 'dense'")
        self.K = K = len(cells)
        self.cells = tuple(int(c) for c in cells)
        self.layout = layout
        self.block = block
        blocks = [-(-(c + 2) // block) for c in self.cells]
        if layout == "sparse":
            # Taichi 1.7.4 (CPU) skips cells in struct-fors over pointer arrays of some
            # non-power-of-two sizes (3 or 5 blocks per axis, measured); powers of two are safe.
            blocks = [1 << max(1, (n - 1).bit_length()) for n in blocks]
        padded = tuple(n * block for n in blocks)
        self.padded = padded
        axes = ti.axes(*range(K))
        self.offsets = neighbour_offsets(K)
        self.block_offsets = list(itertools.product((-1, 0, 1), repeat=K))
        self.buffers = []
        self.block_snodes = []
        for _ in range(2):  # the state before and after an iteration
            f = ti.field(ti.f64)
            if layout == "sparse":
                blk = ti.root.pointer(axes, tuple(p // block for p in padded))
                blk.dense(axes, block).place(f)
                self.block_snodes.append(blk)
            else:
                ti.root.dense(axes, padded).place(f)
            self.buffers.append(f)
        # Scratch, dense in both layouts: the 26 neighbour reads per cell are the update's
        # inner loop, and a pointer lookup for each costs more than the memory saved.
        self.lin = ti.field(ti.f64, shape=padded)  # exp(s - ref[block]), 0 when not positive
        nb = tuple(p // block for p in padded)
        self.nb = nb
        self.ref = ti.field(ti.f64, shape=nb)  # per block: max s of its positive cells
        self.narrow = ti.field(ti.u8, shape=nb)  # its positive cells span <= fast range
        self.ref_around = ti.field(ti.f64, shape=nb)  # max of ref over the 3^K blocks around
        # Per block, w_j exp(ref[J] - ref_around[B]) for every neighbour j and every block J it
        # can fall in (an entry per (j, case)); the cell's own factor is fac[B, centre].
        self.wf_codes, self.wf_base = _weight_table(self.offsets)
        self.n_entries = self.wf_base[-1] + len(self.wf_codes[-1])
        self.wf = ti.field(ti.f64, shape=(*nb, self.n_entries))
        self.fac = ti.field(ti.f64, shape=(*nb, 3**K))  # exp(ref[B+o] - ref_around[B])
        # The table's entries as data, so that filling it is a loop, not 124 unrolled stores
        # (which cost seconds of compile time per field and buffer order).
        self.wf_neighbour = ti.field(ti.i32, shape=self.n_entries)
        self.wf_block = ti.field(ti.i32, shape=self.n_entries)
        self.wf_neighbour.from_numpy(np.array(
            [j for j, codes in enumerate(self.wf_codes) for _ in codes], dtype=np.int32))
        self.wf_block.from_numpy(np.array(
            [c for codes in self.wf_codes for c in codes], dtype=np.int32))
        self.n_blocks_around = len(self.block_offsets)
        self.boff = ti.field(ti.i32, shape=(self.n_blocks_around, K))  # index = block code
        self.boff.from_numpy(np.array(self.block_offsets, dtype=np.int32))
        assert all(_block_code(o) == c for c, o in enumerate(self.block_offsets))
        self.n_offsets = len(self.offsets)
        self.off = ti.field(ti.i32, shape=(self.n_offsets, K))  # for loops not unrolled
        self.off.from_numpy(np.array(self.offsets, dtype=np.int32))
        self.fast = ti.field(ti.u8, shape=nb)  # the linear sums are exact around this block
        # Active set: a block is computed only while it or a neighbour block still changes.
        self.block_delta = ti.field(ti.f64, shape=nb)  # largest 2-step change in the block
        self.dirty = ti.field(ti.u8, shape=nb)  # computed this iteration
        self.needed = ti.field(ti.u8, shape=nb)  # read this iteration (dirty or next to one)
        self.occ = ti.field(ti.u8, shape=padded)
        self.w = ti.field(ti.f64, shape=len(self.offsets))
        self.par = ti.field(ti.f64, shape=7)  # a, b, c, E, floor, quiet tolerance, fast range
        self.target = ti.Vector.field(K, ti.i32, shape=())
        self.has_target = ti.field(ti.i32, shape=())
        self.delta = ti.field(ti.f64, shape=())
        self.max_path = int(np.prod(self.cells)) + 1
        self.path = ti.Vector.field(K, ti.i32, shape=self.max_path)
        self._head = np.zeros(K + 1, dtype=np.int32)
        self.wanted = ti.field(ti.u8, shape=nb)
        self.parent = ti.field(ti.i32, shape=padded)  # ascent step of each cell (flat index)
        self.stale = ti.field(ti.u8, shape=padded)
        self.queue = ti.field(ti.i32, shape=int(np.prod(padded)))  # stale cells, flat, in order
        self._rng = np.random.default_rng(0)
        self.current = 0

    # ------------------------------------------------------------------ set-up
    def configure(self, widths_unit, a, b, c, E, floor, quiet: float = 1e-9,
                  fast_range: float = FAST_RANGE) -> None:
        """Weights 1/|d_ij| from the cell widths in the weight unit (degrees by default).
        ``fast_range`` <= FAST_RANGE; 0 sends every block with a spread down the exact path."""
        if not 0.0 <= fast_range <= FAST_RANGE:
            raise ValueError(f"fast_range must be in [0, {FAST_RANGE}]")
        w = np.asarray(widths_unit, dtype=float)
        weights = [1.0 / float(np.linalg.norm(np.array(o) * w)) for o in self.offsets]
        self.w.from_numpy(np.array(weights))
        self.par.from_numpy(np.array([a, b, c, E, floor, quiet, fast_range], dtype=float))
        self.touch_all()

    def set_target(self, cell) -> None:
        if cell is None:
            self.has_target[None] = 0
        else:
            self.target[None] = [int(v) + 1 for v in cell]
            self.has_target[None] = 1
        self.touch_all()

    def set_occupancy(self, occupied: np.ndarray) -> None:
        padded = np.zeros(self.padded, dtype=np.uint8)
        padded[tuple(slice(1, c + 1) for c in self.cells)] = occupied.astype(np.uint8)
        self.occ.from_numpy(padded)
        self.touch_all()

    def set_cells(self, flat: np.ndarray, value: int) -> None:
        """Mark flat cell indices occupied (1) or free (0)."""
        if flat.size:
            idx = np.stack(np.unravel_index(flat, self.cells), axis=1).astype(np.int32) + 1
            _set_occ(self.occ, idx, value, self.K)
            self.touch_all()

    def reset(self) -> None:
        """Cold start: x = 0 everywhere."""
        for i, f in enumerate(self.buffers):
            if self.layout == "sparse":
                self.block_snodes[i].deactivate_all()
            else:
                f.fill(0.0)
        self.current = 0
        self.touch_all()
        if self.has_target[None]:
            _seed_target(self.buffers[0], self.target)

    # ------------------------------------------------------------------ kernels
    @ti.func
    def _interior(self, I):
        ok = True
        for k in ti.static(range(self.K)):
            if I[k] < 1 or I[k] > self.cells[k]:
                ok = False
        return ok

    @ti.kernel
    def _prepare(self, src: ti.template()):
        """Block floating point: lin = exp(s - ref[block]) with ref the block's largest s, so the
        update's neighbour sum needs no exp per neighbour. A block whose positive cells span
        more than FAST_RANGE, or that sits next to one, is updated exactly instead (see _step)."""
        fast_range = self.par[6]
        for B in ti.grouped(self.ref):
            if self.needed[B] == 0:
                continue
            m = -1e300
            lo = 1e300
            base = B * self.block
            active = self._block_active(src, B)
            if active:
                for L in ti.grouped(ti.ndrange(*([self.block] * self.K))):
                    v = src[base + L]
                    if v > 0:
                        m = ti.max(m, v)
                        lo = ti.min(lo, v)
            for L in ti.grouped(ti.ndrange(*([self.block] * self.K))):
                x = 0.0
                if active:
                    v = src[base + L]
                    if v > 0 and v - m >= -fast_range:
                        x = ti.exp(v - m)
                self.lin[base + L] = x
            self.ref[B] = m
            self.narrow[B] = ti.u8(1 if m - lo <= fast_range or m < 0 else 0)
        for B in ti.grouped(self.ref):
            if self.dirty[B] == 0:
                continue
            m = -1e300
            for c in range(self.n_blocks_around):
                J = self._block_around(B, c)
                if self._block_in_range(J):
                    m = ti.max(m, self.ref[J])
            self.ref_around[B] = m
            fast = 1
            for c in range(self.n_blocks_around):  # c is the block code of the offset
                J = self._block_around(B, c)
                f = 0.0
                if self._block_in_range(J) and self.ref[J] > -1e299:
                    d = self.ref[J] - m
                    if d >= -fast_range:
                        f = ti.exp(d)
                    else:
                        fast = 0
                    if self.narrow[J] == 0:
                        fast = 0
                self.fac[B, c] = f
            for t in range(self.n_entries):
                self.wf[B, t] = self.w[self.wf_neighbour[t]] * self.fac[B, self.wf_block[t]]
            self.fast[B] = ti.u8(fast)

    @ti.func
    def _block_active(self, src: ti.template(), B):
        active = True
        if ti.static(self.layout == "sparse"):
            active = ti.is_active(src.parent().parent(), B) != 0
        return active

    @ti.kernel
    def _schedule(self):
        """dirty = blocks next to one that changed by more than the quiet tolerance in the last
        iteration (information moves one cell per iteration, so no farther); needed = dirty
        and their neighbours, whose scaled activity the dirty ones read."""
        quiet = self.par[5]
        for B in ti.grouped(self.dirty):
            d = 0
            for o in ti.static(self.block_offsets):
                J = B + ti.Vector(o)
                if self._block_in_range(J) and self.block_delta[J] > quiet:
                    d = 1
            self.dirty[B] = ti.u8(d)
        for B in ti.grouped(self.dirty):
            self.block_delta[B] = 0.0
            n = 0
            for o in ti.static(self.block_offsets):
                J = B + ti.Vector(o)
                if self._block_in_range(J) and self.dirty[J] != 0:
                    n = 1
            self.needed[B] = ti.u8(n)

    def touch_all(self) -> None:
        """Make every block compute at the next iteration (after any change)."""
        self.block_delta.fill(1e30)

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

    @ti.kernel
    def _step(self, src: ti.template(), dst: ti.template(), mu: ti.f64) -> ti.f64:
        """One Jacobi iteration over the dirty blocks, one block per task. Where the block's
        neighbourhood is narrow (``fast``) a free cell costs one log: with R the neighbourhood's
        reference, x' / e^R = own (1 - mu (a + S)) + mu b acc, own and acc read from ``lin``."""
        self.delta[None] = 0.0
        a, b, floor = self.par[0], self.par[1], self.par[4]
        top = ti.log(b) - floor
        blk = self.block
        for B in ti.grouped(self.ref):
            if self.dirty[B] == 0 or not self._block_active(src, B):
                continue
            R = self.ref_around[B]
            eR = 0.0
            if R + floor > LOG_GUARD:
                eR = ti.exp(R + floor)
            fast = self.fast[B] != 0
            base = B * blk
            bd = 0.0
            for L in ti.grouped(ti.ndrange(*([blk] * self.K))):
                I = base + L
                if not self._interior(I):
                    continue
                s0 = src[I]
                is_target = self.has_target[None] == 1 and (self.target[None] == I).all()
                occupied = self.occ[I] != 0
                lo = ti.Vector([0] * self.K)  # 1 on the block's low face, per axis
                hi = ti.Vector([0] * self.K)  # 1 on its high face
                for k in ti.static(range(self.K)):
                    lo[k] = ti.select(L[k] == 0, 1, 0)
                    hi[k] = ti.select(L[k] == blk - 1, 1, 0)
                s1 = 0.0
                if fast:
                    acc = 0.0
                    for j in ti.static(range(len(self.offsets))):
                        o = ti.static(self.offsets[j])
                        case = 0  # which block the neighbour falls in (bit per moving axis)
                        for bit, k in ti.static(enumerate([k for k in range(self.K) if o[k]])):
                            if ti.static(o[k] == -1):
                                case += lo[k] << bit
                            else:
                                case += hi[k] << bit
                        acc += self.lin[I + ti.Vector(o)] * \
                            self.wf[B, ti.static(self.wf_base[j]) + case]
                    S = 0.0
                    if acc > 1e-250:
                        S = acc * eR
                    if not occupied and not is_target:
                        own = self.lin[I] * self.fac[B, ti.static((3**self.K - 1) // 2)]
                        xr = own * (1.0 - mu * (a + S)) + mu * b * acc
                        if xr > 0:
                            s1 = ti.min(R + ti.log(xr), top)
                    else:
                        s1 = self._linear(s0, S, mu, is_target, occupied)
                else:
                    s1 = self._exact(src, I, s0, mu, is_target, occupied)
                # Change over two iterations (dst still holds the state before src): with the
                # seed's parameters the clamped target cell settles into a 2-cycle.
                s_prev = dst[I]
                change = ti.abs(s1 - s_prev)
                if (s_prev > 0) != (s1 > 0):
                    change = 1e30
                bd = ti.max(bd, change)
                dst[I] = s1
                if ti.static(self.layout == "sparse"):
                    self._want_around(B, lo, hi, s1)
            self.block_delta[B] = bd
            ti.atomic_max(self.delta[None], bd)
        return self.delta[None]

    @ti.func
    def _want_around(self, B, lo, hi, s1):
        """Flag the blocks a positive cell on a face of block B (lo/hi: its faces) touches;
        activated after the step, since a struct-for must not race with structural changes of
        its tree."""
        if s1 > 0 and lo.sum() + hi.sum() > 0:
            for j in ti.static(range(len(self.offsets))):
                o = ti.static(self.offsets[j])
                hit = 1
                for k in ti.static(range(self.K)):
                    if ti.static(o[k] < 0):
                        hit *= lo[k]
                    if ti.static(o[k] > 0):
                        hit *= hi[k]
                J = B + ti.Vector(o)
                if hit != 0 and self._block_in_range(J):
                    self.wanted[J] = ti.u8(1)

    @ti.kernel
    def _activate_wanted(self, dst: ti.template()):
        for B in ti.grouped(self.wanted):
            if self.wanted[B] != 0:
                ti.activate(dst.parent().parent(), B)
                self.wanted[B] = ti.u8(0)

    @ti.kernel
    def _ascend(self, src: ti.template(), start: ti.types.ndarray(), max_steps: ti.i32,
                out: ti.types.ndarray()):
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
    @ti.func
    def _flat(self, I):
        f = 0
        for k in ti.static(range(self.K)):
            f = f * self.padded[k] + I[k]
        return f

    @ti.func
    def _unflat(self, f):
        I = ti.Vector([0] * self.K)
        rest = f
        for k in ti.static(range(self.K)):
            I[self.K - 1 - k] = rest % self.padded[self.K - 1 - k]
            rest = rest // self.padded[self.K - 1 - k]
        return I

    @ti.kernel
    def _mark_parents(self, src: ti.template()):
        """parent = the cell's ascent step (itself at a peak); stale seeds from newly occupied."""
        for I in ti.grouped(src):
            p = I
            if self._interior(I) and src[I] > 0:
                best = src[I]
                for j in ti.static(range(len(self.offsets))):
                    J = I + ti.Vector(self.offsets[j])
                    if self._interior(J) and src[J] > best:
                        best = src[J]
                        p = J
            self.parent[I] = self._flat(p)

    @ti.kernel
    def _jump(self, src: ti.template()) -> ti.i32:
        """One round of pointer jumping: a cell is stale if any cell up its ascent chain is.
        Rounds double the chain length covered, so a chain of L cells needs log2(L) rounds."""
        changed = 0
        for I in ti.grouped(src):
            P = self._unflat(self.parent[I])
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
                a[I] = 0.0
                b[I] = 0.0
                self.stale[I] = ti.u8(0)
                n += 1
        return n

    @ti.kernel
    def _drop_empty_blocks(self, a: ti.template(), b: ti.template()):
        """Deactivate blocks left without positive activity, so the refill after an
        invalidation costs what a cold wave over the same region costs."""
        for B in ti.grouped(self.ref):
            if self._block_active(a, B) and self._block_active(b, B):
                base = B * self.block
                m = 0.0
                for L in ti.grouped(ti.ndrange(*([self.block] * self.K))):
                    m = ti.max(m, a[base + L], b[base + L])
                holds_target = self.has_target[None] == 1 and \
                    (self.target[None] // self.block == B).all()
                if m <= 0 and not holds_target:
                    ti.deactivate(a.parent().parent(), B)
                    ti.deactivate(b.parent().parent(), B)

    def invalidate(self, roots: np.ndarray, limit: int | None = None,
                   method: str | None = None) -> int | None:
        """Zero the activity that reached cells only through ``roots`` (flat cell indices that
        just became occupied): D* Lite's RAISE wave over the field's ascent forest. Returns how
        many cells were reset, or None, with nothing reset, when more than ``limit`` would be
        (the caller restarts cold instead: refilling most of the grid costs more).

        ``method`` "search" walks the forest down from the roots, one thread, stopping at the
        limit: on 2 CPU cores 6-10 ms at 64^3 against 25-35 ms for "jump", pointer jumping over
        every cell in log2(chain length) parallel rounds, which is what a GPU wants. The default
        follows the arch; both reset exactly the same cells (tested)."""
        if roots.size == 0:
            return 0
        if method is None:
            method = "search" if runtime.started() in (None, "cpu", "x64", "arm64") else "jump"
        if method not in ("search", "jump"):
            raise ValueError("method must be 'search' or 'jump'")
        limit = self.max_path if limit is None else int(limit)
        src = self.src
        self._mark_parents(src)
        idx = np.stack(np.unravel_index(np.unique(roots), self.cells), axis=1).astype(np.int32)
        if method == "search":
            n = int(self._search_stale(idx + 1, min(limit, self.queue.shape[0] - 1)))
            if n > limit:
                self._unmark_queued(n)
                return None
            self.touch_all()
            self._reset_queued(self.buffers[0], self.buffers[1], n)
        else:
            _set_occ(self.stale, idx + 1, 1, self.K)
            for _ in range(64):
                if self._jump(src) == 0:
                    break
            if int(self._count_stale()) > limit:
                self.stale.fill(0)
                return None
            self.touch_all()
            n = int(self._clear_stale(self.buffers[0], self.buffers[1]))
        if self.layout == "sparse":
            self._drop_empty_blocks(self.buffers[0], self.buffers[1])
        return n

    @ti.kernel
    def _search_stale(self, roots: ti.types.ndarray(), limit: ti.i32) -> ti.i32:
        """Breadth-first from the roots through the cells whose ascent step is a queued cell;
        marks them stale and queues them. Returns the count, limit + 1 once it passes limit."""
        tail = 0
        for _ in range(1):  # one thread: the walk is sequential, the work ~26 reads per cell
            for r in range(roots.shape[0]):
                R = ti.Vector([0] * self.K)
                for k in ti.static(range(self.K)):
                    R[k] = roots[r, k]
                if self.stale[R] == 0 and tail <= limit:
                    self.stale[R] = ti.u8(1)
                    self.queue[tail] = self._flat(R)
                    tail += 1
            head = 0
            while head < tail and tail <= limit:
                f = self.queue[head]
                F = self._unflat(f)
                head += 1
                for j in range(self.n_offsets):
                    I = self._neighbour(F, j)
                    if tail <= limit and self._interior(I) and self.stale[I] == 0 and \
                            self.parent[I] == f:
                        self.stale[I] = ti.u8(1)
                        self.queue[tail] = self._flat(I)
                        tail += 1
        return tail

    @ti.kernel
    def _reset_queued(self, a: ti.template(), b: ti.template(), n: ti.i32):
        for i in range(n):
            I = self._unflat(self.queue[i])
            a[I] = 0.0
            b[I] = 0.0
            self.stale[I] = ti.u8(0)

    @ti.kernel
    def _unmark_queued(self, n: ti.i32):
        for i in range(ti.min(n, self.queue.shape[0])):
            self.stale[self._unflat(self.queue[i])] = ti.u8(0)

    @ti.kernel
    def _count_stale(self) -> ti.i32:
        n = 0
        for I in ti.grouped(self.stale):
            if self.stale[I] != 0:
                n += 1
        return n

    def predict_stale_share(self, roots: np.ndarray, samples: int = 1024) -> float:
        """The share of the grid ``invalidate(roots)`` would reset, estimated from the ascent
        chains of ``samples`` random cells (binomial error ~1.5% at 1024), in a fraction of
        the invalidation's cost: a change that would wipe most of the field can restart cold
        without paying for the invalidation first."""
        if roots.size == 0:
            return 0.0
        idx = np.stack(np.unravel_index(roots, self.cells), axis=1).astype(np.int32) + 1
        _set_occ(self.stale, idx, 1, self.K)
        starts = np.stack([self._rng.integers(0, c, samples) for c in self.cells],
                          axis=1).astype(np.int32)
        hits = int(self._sample_stale(self.src, starts, self.max_path))
        _set_occ(self.stale, idx, 0, self.K)
        return hits / samples

    @ti.kernel
    def _sample_stale(self, src: ti.template(), starts: ti.types.ndarray(),
                      max_steps: ti.i32) -> ti.i32:
        """How many of the start cells have a stale cell on their ascent chain, the chain
        ``_mark_parents`` and ``_jump`` follow (argmax of positive activity)."""
        hits = 0
        for s in range(starts.shape[0]):
            cur = ti.Vector([0] * self.K)
            for k in ti.static(range(self.K)):
                cur[k] = starts[s, k] + 1
            stale = 0
            steps = 0
            while steps < max_steps:
                if self.stale[cur] != 0:
                    stale = 1
                    break
                best = src[cur]
                if best <= 0:
                    break
                nxt = cur
                for j in range(self.n_offsets):
                    J = self._neighbour(cur, j)
                    if self._interior(J) and src[J] > best:
                        best = src[J]
                        nxt = J
                if (nxt == cur).all():
                    break
                cur = nxt
                steps += 1
            hits += stale
        return hits

    def zero_cells(self, flat: np.ndarray) -> None:
        """Reset cells to x = 0 in both buffers (freed cells drop their obstacle activity)."""
        if flat.size:
            idx = np.stack(np.unravel_index(flat, self.cells), axis=1).astype(np.int32) + 1
            _set_occ(self.stale, idx, 1, self.K)
            self._clear_stale(self.buffers[0], self.buffers[1])
            self.touch_all()

    # ------------------------------------------------------------------ API
    @property
    def src(self):
        return self.buffers[self.current]

    def step(self, mu: float) -> float:
        """One Jacobi iteration; returns the largest change of any cell over the last two
        iterations (log units; 1e30 where a cell changed sign)."""
        dst = self.buffers[1 - self.current]
        self._schedule()
        self._prepare(self.buffers[self.current])
        delta = self._step(self.buffers[self.current], dst, mu)
        if self.layout == "sparse":
            self._activate_wanted(dst)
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
        if self.layout == "dense":
            return int(np.prod([p // self.block for p in self.padded]))
        return int(_count_cells(self.src)) // self.block**self.K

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


@ti.kernel
def _set_occ(occ: ti.template(), idx: ti.types.ndarray(), value: ti.u8, K: ti.template()):
    for n in range(idx.shape[0]):
        cell = ti.Vector([0] * K)
        for k in ti.static(range(K)):
            cell[k] = idx[n, k]
        occ[cell] = value


@ti.kernel
def _seed_target(f: ti.template(), target: ti.template()):
    f[target[None]] = 0.0  # touching the cell activates its block


@ti.kernel
def _count_cells(f: ti.template()) -> ti.i32:
    n = 0
    for _ in ti.grouped(f):
        n += 1
    return n
