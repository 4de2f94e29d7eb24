"""One Jacobi iteration over the scheduled blocks, in block floating point.

Each cell also keeps its activity relative to its block's largest (``lin``), written by the step
that writes the cell, so no exp per cell. A worker scales a block's (block+2)^K tile of ``lin``
into one frame R (the largest reference among the 3^K blocks around, an exp per block) and sums
the 26 neighbours axis by axis: a weight depends only on which axes an offset moves along, so
2^K - 1 partial sums per cell replace 26 reads. A free cell then costs one log.
"""

import numpy as np
import taichi as ti

from .encoding import LOG_GUARD, CellUpdate
from .indexing import box_rows
from .schedule import ActiveSet
from .state import PAR_A, PAR_B, PAR_FAST_RANGE, PAR_FLOOR, PAR_QUIET, FieldState


@ti.data_oriented
class Stencil:
    """The step kernel and its scratch: the workers' tiles, the block factors and the step's
    counters."""

    def __init__(
        self, state: FieldState, cell_update: CellUpdate, active_set: ActiveSet, on_host: bool
    ) -> None:
        self.state = state
        self.index = ix = state.index
        self.cell_update = cell_update
        self.active_set = active_set
        K, block = ix.K, ix.block
        # Workers: a CPU runs a few per core over contiguous runs of the work list (the scratch
        # stays in L1); a GPU one per block. Taichi's CPU backend hands a range-for out in
        # chunks of up to 512 iterations, so a CPU worker is the first iteration of a 512-long
        # stride and the others return at once.
        self.n_workers = min(ix.n_blocks, 64 if on_host else 16384)
        self.worker_stride = 512 if on_host else 1
        self.tile = block + 2
        self.tile_cells = self.tile**K
        # Per worker: slot 0 the block's tile of lin in the frame, slot M (a set of axes) the
        # sum over the offsets that move along exactly the axes in M.
        self.tile_sums = ti.field(ti.f64, shape=self.n_workers * 2**K * self.tile_cells)
        self.block_factors = ti.field(ti.f64, shape=(self.n_workers, 3**K))  # e^(ref[B+o] - R)
        self.scaled_next = ti.field(ti.f64, shape=self.n_workers * block**K)  # x'/e^R per cell
        self.axis_set_weights = ti.field(ti.f64, shape=2**K)  # per set of axes (bit k: axis k)
        # The boxes the step loops over, (lo, hi) per axis: the tile, the region each axis'
        # pass covers (axes before k whole, k and after inner), the block's cells.
        self.box_tile = ((0,) * K, (self.tile,) * K)
        self.box_stage = [
            ((0,) * k + (1,) * (K - k), (self.tile,) * k + (block + 1,) * (K - k)) for k in range(K)
        ]
        self.box_block = ((0,) * K, (block,) * K)
        self.delta = ti.field(ti.f64, shape=())
        # Blocks computed by all steps so far: the field's work, free of the timing noise
        # (benchmarks compare it between planners).
        self.blocks_computed = ti.field(ti.i64, shape=())

    def set_weights(self, widths_unit: np.ndarray) -> None:
        """The weight of each set of axes an offset moves along, 1/|d| for that offset."""
        K = self.index.K
        moving = [[k for k in range(K) if m >> k & 1] for m in range(2**K)]
        self.axis_set_weights.from_numpy(
            np.array([1.0 / float(np.linalg.norm(widths_unit[ax])) if ax else 0.0 for ax in moving])
        )

    def step(self, mu: float) -> float:
        """One Jacobi iteration from the current buffer into the other, over the blocks the
        schedule lists; the largest change of any cell over the last two iterations."""
        s = self.state
        c, d = s.current, 1 - s.current
        delta = self._step(
            s.buffers[c],
            s.buffers[d],
            s.lins[c],
            s.lins[d],
            s.refs[c],
            s.refs[d],
            s.narrows[c],
            s.narrows[d],
            mu,
        )
        s.current = d
        return float(delta)

    @ti.func
    def _tile_flat(self, t):
        return self.index.ravel(t, self.box_tile[1])

    @ti.func
    def _frame(self, B, w, ref: ti.template(), narrow: ti.template()):
        """R, the largest ref of the 3^K blocks around B, and each one's factor exp(ref - R)
        into the worker's block_factors; fast = 1 when the linear sums are exact (every block narrow
        and within the fast range of R)."""
        fast_range = self.state.model[PAR_FAST_RANGE]
        R = -1e300
        for c in range(self.index.n_blocks_around):
            J = self.index.block_around(B, c)
            if self.index.block_in_range(J):
                R = ti.max(R, ref[J])
        fast = 1
        for c in range(self.index.n_blocks_around):
            J = self.index.block_around(B, c)
            f = 0.0
            r = -1e300  # Taichi's `and` evaluates both sides: index ref only in range
            if self.index.block_in_range(J):
                r = ref[J]
            if r > -1e299:
                d = r - R
                if d >= -fast_range:
                    f = ti.exp(d)
                else:
                    fast = 0
                if narrow[J] == 0:
                    fast = 0
            self.block_factors[w, c] = f
        return R, fast

    @ti.func
    def _neighbour_sums(self, B, w, lin: ti.template()):
        """Fill the worker's tile sums: slot 0 the block's tile of lin in the frame
        (block_factors), slot M (a set of axes) the sum over the offsets that move along
        exactly the axes in M."""
        K = ti.static(self.index.K)
        T = ti.static(self.tile)
        TK = ti.static(self.tile_cells)
        sw = w * (2**K * TK)
        base = B * self.index.block
        box = ti.static(self.box_tile)
        for r in range(ti.static(box_rows(box))):
            t = self.index.lead(r, 0, box)
            code = 0
            inside = True
            for k in ti.static(range(K - 1)):
                code = code * 3 + ti.select(t[k] == 0, 0, ti.select(t[k] == T - 1, 2, 1))
                if base[k] + t[k] - 1 < 0 or base[k] + t[k] - 1 >= self.index.padded[k]:
                    inside = False
            row = sw + self._tile_flat(t)
            for z in range(T):
                t[K - 1] = z
                I = base + t - 1
                v = 0.0
                if inside and I[K - 1] >= 0 and I[K - 1] < ti.static(self.index.padded[K - 1]):
                    c = code * 3 + ti.select(z == 0, 0, ti.select(z == T - 1, 2, 1))
                    v = lin[I] * self.block_factors[w, c]
                self.tile_sums[row + z] = v
        for k in ti.static(range(K - 1, -1, -1)):  # last axis first
            stride = ti.static(T ** (K - 1 - k))
            sbox = ti.static(self.box_stage[k])
            for r in range(ti.static(box_rows(sbox))):
                row = sw + self._tile_flat(self.index.lead(r, 0, sbox))
                for z in range(1, T - 1):
                    for m in ti.static(range(2 ** (K - 1 - k))):  # sets of the axes after k
                        i = row + z + ti.static((m << (k + 1)) * TK)
                        self.tile_sums[i + ti.static((1 << k) * TK)] = (
                            self.tile_sums[i - stride] + self.tile_sums[i + stride]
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
        also writes the block scaling of dst, so the next iteration needs no exp per cell.
        The schedule's passes come first, in the same launch."""
        self.active_set.schedule(src)
        self.delta[None] = 0.0
        floor, fast_range = self.state.model[PAR_FLOOR], self.state.model[PAR_FAST_RANGE]
        blk = ti.static(self.index.block)
        TK = ti.static(self.tile_cells)
        BK = ti.static(self.index.block**self.index.K)
        n = self.active_set.n_todo[None]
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
            sw = w * (2**self.index.K * TK)
            for q in range(first, last):
                B = self.index.unravel(self.active_set.todo[q], self.index.nb)
                if not self.state.block_active(src, B):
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
                for r in range(ti.static(box_rows(bbox))):
                    for z in range(blk):
                        L = self.index.lead(r, z, bbox)
                        I = base + L
                        cell = w * BK + r * blk + z
                        self.scaled_next[cell] = -1.0  # lin from exp(s - ref) unless set below
                        if not self.index.interior(I):
                            continue
                        s0 = src[I]
                        is_target = self.state.is_target(I)
                        occupied = self.state.occ[I] != 0
                        s1 = 0.0
                        if fast:
                            f = sw + self._tile_flat(L + 1)
                            s1 = self._from_tile(f, cell, s0, R, eR, mu, is_target, occupied)
                        else:
                            s1 = self.cell_update.exact(src, I, s0, mu, is_target, occupied)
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
                self._write_lin(B, w, dst, lin_dst, R, m1)
                ref_dst[B] = m1
                narrow_dst[B] = ti.u8(1 if m1 - lo1 <= fast_range or m1 < 0 else 0)
                if bd > self.state.model[PAR_QUIET]:
                    self.state.pend[B] = ti.u8(1)
                ti.atomic_max(self.delta[None], bd)
        return self.delta[None]

    @ti.func
    def _from_tile(self, f, cell, s0, R, eR, mu, is_target, occupied):
        """A cell's update from its worker's scaled tile (slot sums at flat tile index f): a
        free cell costs one log, and keeps x'/e^R in scaled_next for the block's lin."""
        a, b = self.state.model[PAR_A], self.state.model[PAR_B]
        top = ti.log(b) - self.state.model[PAR_FLOOR]
        TK = ti.static(self.tile_cells)
        acc = 0.0
        for m in ti.static(range(1, 2**self.index.K)):
            acc += self.axis_set_weights[m] * self.tile_sums[f + m * TK]
        S = 0.0
        if acc > 1e-250:
            S = acc * eR
        s1 = 0.0
        if not occupied and not is_target:
            xr = self.tile_sums[f] * (1.0 - mu * (a + S)) + mu * b * acc
            if xr > 0:
                s1 = R + ti.log(xr)
                if s1 > top:
                    s1 = top
                else:
                    self.scaled_next[cell] = xr
        else:
            s1 = self.cell_update.linear(s0, S, mu, is_target, occupied)
        return s1

    @ti.func
    def _write_lin(self, B, w, dst: ti.template(), lin_dst: ti.template(), R, m1):
        """lin of the block just written, relative to its largest positive s m1: from the
        scaled values where the step kept them (no exp), else exp(s - m1)."""
        fast_range = self.state.model[PAR_FAST_RANGE]
        blk = ti.static(self.index.block)
        BK = ti.static(self.index.block**self.index.K)
        base = B * blk
        gap = R - m1  # x' / e^ref1 = (x' / e^R) e^gap
        scale = 0.0
        if m1 > -1e299 and ti.abs(gap) < 700.0:
            scale = ti.exp(gap)
        bbox = ti.static(self.box_block)
        for r in range(ti.static(box_rows(bbox))):
            for z in range(blk):
                L = self.index.lead(r, z, bbox)
                I = base + L
                cell = w * BK + r * blk + z
                x = 0.0
                if self.index.interior(I):
                    s1 = dst[I]
                    if s1 > 0 and s1 - m1 >= -fast_range:
                        xr = self.scaled_next[cell]
                        if xr > 0 and scale > 0:  # noqa: SIM108 (a select pays the exp)
                            x = xr * scale
                        else:
                            x = ti.exp(s1 - m1)
                lin_dst[I] = x

    @ti.func
    def _may_reach_new_blocks(self, B, dst: ti.template()):
        """Whether a block around B is still to be reached (in dst, the next iteration's
        source): where the wave has covered every block around, the face checks are skipped."""
        new = 0
        for c in range(self.index.n_blocks_around):
            J = self.index.block_around(B, c)
            # not `and`: Taichi evaluates both sides, and J may lie outside the block grid
            if self.index.block_in_range(J):  # noqa: SIM102
                if not self.state.block_active(dst, J):
                    new = 1
        return new

    @ti.func
    def _want_from_faces(self, B, dst: ti.template()):
        """Flag the blocks that a positive cell on a face of block B (just written) touches;
        activated by the next schedule, since a struct-for must not race with structural
        changes of its tree. A loop of its own: inside the update's loop these checks cost
        1.35x a full iteration; and runtime loops over the offsets: unrolled, they took the
        dense step 3-7x as long to compile (measured)."""
        base = B * self.index.block
        bbox = ti.static(self.box_block)
        last = self.index.block - 1
        for r in range(ti.static(box_rows(bbox))):
            for z in range(self.index.block):
                L = self.index.lead(r, z, bbox)
                I = base + L
                on_face = False
                for k in ti.static(range(self.index.K)):
                    if L[k] == 0 or L[k] == last:
                        on_face = True
                if on_face and self.index.interior(I) and dst[I] > 0:
                    for j in range(self.index.n_offsets):
                        hit = True
                        for k in ti.static(range(self.index.K)):
                            o = self.index.offset_table[j, k]
                            if (o < 0 and L[k] != 0) or (o > 0 and L[k] != last):
                                hit = False
                        J = self.index.neighbour(B, j)
                        if hit and self.index.block_in_range(J):
                            self.state.wanted[J] = ti.u8(1)
