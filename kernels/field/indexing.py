"""Where cells and blocks live: the halo, the block grid, and index arithmetic in kernels.

Cells are stored with a one-cell halo (index = cell + 1), so the 26-neighbour loops need no
bounds checks. The grid is cut into blocks of ``block``^K cells; the active set, the sparse
layout and the block floating point all work per block.
"""

import itertools

import numpy as np
import taichi as ti


def neighbour_offsets(K: int) -> list[tuple[int, ...]]:
    """The 3^K - 1 offsets to the cells that touch a cell."""
    return [o for o in itertools.product((-1, 0, 1), repeat=K) if any(o)]


def block_code(o) -> int:
    """Index of a block offset (each axis -1, 0, 1) among the 3^K around a block."""
    code = 0
    for v in o:
        code = code * 3 + v + 1
    return code


def box_rows(box) -> int:
    """How many rows along the last axis a box ((lo, hi) per axis) has."""
    return int(np.prod([h - lo for lo, h in zip(box[0][:-1], box[1][:-1], strict=True)]))


def flat_cells(flat: np.ndarray) -> np.ndarray:
    """Flat cell indices as the kernels take them (one dtype: one compiled instance)."""
    return np.ascontiguousarray(flat, dtype=np.int64)


@ti.data_oriented
class GridIndex:
    """The grid's shape and the index arithmetic every kernel of the field shares."""

    def __init__(self, cells, block: int) -> None:
        self.K = K = len(cells)
        self.cells = tuple(int(c) for c in cells)
        self.n_cells = int(np.prod(self.cells))
        self.block = block
        # The blocks that hold the cells and their halo; every array but the sparse buffers
        # has exactly this shape.
        self.nb = tuple(-(-(c + 2) // block) for c in self.cells)
        self.padded = tuple(n * block for n in self.nb)
        self.n_blocks = int(np.prod(self.nb))
        self.offsets = neighbour_offsets(K)
        self.n_offsets = len(self.offsets)
        self.block_offsets = list(itertools.product((-1, 0, 1), repeat=K))
        self.n_blocks_around = len(self.block_offsets)
        # Up to 3 joints the neighbour loops of the ascent unroll (26 offsets: fastest); past
        # that they loop over the offset table, since 80 unrolled offsets take minutes to
        # compile (docs/performance.md).
        self.unroll_offsets = K <= 3
        assert all(block_code(o) == c for c, o in enumerate(self.block_offsets))
        # The offsets as fields, for loops that are not unrolled (less to compile).
        self.offset_table = ti.field(ti.i32, shape=(self.n_offsets, K))
        self.block_offset_table = ti.field(ti.i32, shape=(self.n_blocks_around, K))  # by code

    def fill(self) -> None:
        """Write the offset tables (after the SNode tree that holds them is finalised)."""
        self.offset_table.from_numpy(np.array(self.offsets, dtype=np.int32))
        self.block_offset_table.from_numpy(np.array(self.block_offsets, dtype=np.int32))

    @ti.func
    def interior(self, I):
        ok = True
        for k in ti.static(range(self.K)):
            if I[k] < 1 or I[k] > self.cells[k]:
                ok = False
        return ok

    @ti.func
    def ravel(self, I, dims: ti.template()):
        """The C-order flat index of I in an array of shape dims."""
        f = 0
        for k in ti.static(range(self.K)):
            f = f * dims[k] + I[k]
        return f

    @ti.func
    def unravel(self, f, dims: ti.template()):
        I = ti.Vector([0] * self.K)
        rest = f
        for k in ti.static(range(self.K - 1, -1, -1)):
            I[k] = ti.cast(rest % dims[k], ti.i32)
            rest = rest // dims[k]
        return I

    @ti.func
    def cell_index(self, f):
        """The stored index (with the halo) of flat C-order cell index f."""
        return self.unravel(ti.cast(f, ti.i64), self.cells) + 1

    @ti.func
    def block_in_range(self, J):
        ok = True
        for k in ti.static(range(self.K)):
            if J[k] < 0 or J[k] >= self.nb[k]:
                ok = False
        return ok

    @ti.func
    def neighbour(self, I, j):
        """I + offset j, for loops over j that are not unrolled (rare paths: less to compile)."""
        J = I
        for k in ti.static(range(self.K)):
            J[k] += self.offset_table[j, k]
        return J

    @ti.func
    def block_around(self, B, c):
        J = B
        for k in ti.static(range(self.K)):
            J[k] += self.block_offset_table[c, k]
        return J

    @ti.func
    def lead(self, r, z, box: ti.template()):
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
