"""Conservative configuration-space rasterization of obstacles, each on its own.

A cell is marked occupied when any configuration in the closed cell may collide: each robot
sphere is inflated by sum_j r_j * d_j / 2, with r_j its centre's distance from joint j's axis at
the cell's centre configuration (why that bounds the motion over the whole cell:
service/robot/chain.py). A first pass does the same test for blocks of B^K cells (the half
block width, the distances at the block's centre), and records per block which spheres may
touch the obstacle; the cell pass then tests only those spheres in only those blocks. That is
what makes re-rasterizing a small obstacle cheap. Several obstacles go through the levels
together (a block remembers its obstacle), so a whole world costs one launch a level, not one
an obstacle. The arm's part of every test (where a sphere lies after the first joint, how far
it moves within a block) is tabulated once per chain (kernels/sphere_rows.py); per obstacle a
test is one rigid motion, one distance and a comparison.
"""

import numpy as np
import taichi as ti

from neuroplan.kernels.primitives import ND, PRIM_FIELD, primitives_distance
from neuroplan.kernels.sphere_rows import (
    FULL,
    LIMIT,
    row_table,
    segment_step,
    segment_table_kernel,
)

# A block's state: no sphere may touch the obstacle in it; some may (its spheres' bits say
# which); every configuration in it collides.
BLOCK_FREE, BLOCK_TOUCHED, BLOCK_FULL = 0, 1, 2
BLOCK_COLUMNS = 4  # besides a block's K coordinates: obstacle, state, first cell, hint


@ti.kernel
def refine(
    K: ti.template(),
    child: ti.i32,
    shape: ND(),
    first_turn: ND(),
    rows: ND(),
    prims: ND(),
    prim_start: ND(),
    field: ND(),
    parents: ND(),
    parent_mask: ND(),
    candidates: ND(),
    children: ND(),
    out_mask: ND(),
):
    """Split each candidate parent block into ratio^K children of child^K cells and test them.

    A child gets a bit per sphere for which some cell in it may pass the cell test (tested only
    for the spheres its parent flagged; a cell's distance from an axis differs from the child
    centre's by at most the later joints' motion), so the levels cull exactly; and is BLOCK_FULL
    when every cell in it surely collides: the SDF is 1-Lipschitz and no configuration of the
    child moves the centre further than the child's inflation, so d + that <= r settles them.
    With child = 1 the bit test is exactly the conservative cell test.

    ``shape``: per joint the grid's cells, the ratio, the stride of a child block's coordinate
    in its level's table row, and the grid's C-order stride; ``first_turn``: the first joint's
    step per block coordinate; ``rows``: this level's table (kernels/sphere_rows.py). A block
    is a row of ``parents`` or ``children``: its obstacle, its K coordinates, its state
    (BLOCK_FREE, BLOCK_TOUCHED, BLOCK_FULL) and the flat index of its first cell. One thread
    takes a parent and steps through its children: no child's coordinates are divided out of a
    slot number.
    """
    per_parent = 1
    for k in ti.static(range(K)):
        per_parent *= shape[1, k]
    for c in range(candidates.shape[0]):
        p = candidates[c]
        o = parents[p, 0]
        inherited = parents[p, K + 1]
        hint = parents[p, K + 3]
        any_parent = ti.u32(0)
        for w in range(out_mask.shape[1]):
            any_parent |= parent_mask[p, w]
        local = ti.Vector([0] * K)
        for n in range(per_parent):
            slot = c * per_parent + n
            coords = ti.Vector([0] * K)
            inside = True
            row = 0
            flat = 0
            for k in ti.static(range(K)):
                coords[k] = parents[p, 1 + k] * shape[1, k] + local[k]
                if coords[k] * child >= shape[0, k]:
                    inside = False
                row += coords[k] * shape[2, k]
                flat += coords[k] * child * shape[3, k]
            state = BLOCK_FREE
            first = hint
            for w in range(out_mask.shape[1]):
                out_mask[slot, w] = ti.u32(0)
            if inside:
                state = inherited
            if inside and state != BLOCK_FULL and any_parent != 0:
                state = BLOCK_FREE
                i0 = coords[0]
                R = ti.Matrix(
                    [[first_turn[i0, r, j] for j in range(3)] for r in range(3)], dt=ti.f64
                )
                t = ti.Vector([first_turn[i0, r, 3] for r in range(3)], dt=ti.f64)
                deepest = 1e30
                for i in range(rows.shape[1] + 1):  # the parent's deepest sphere first
                    s = hint if i == 0 else i - 1
                    if state == BLOCK_FULL:
                        break
                    if (i > 0 and s == hint) or (
                        (parent_mask[p, s // 32] >> ti.u32(s % 32)) & ti.u32(1) == 0
                    ):
                        continue
                    centre = R @ ti.Vector([rows[row, s, 0], rows[row, s, 1], rows[row, s, 2]]) + t
                    d = primitives_distance(centre, prims, prim_start[o], prim_start[o + 1], field)
                    if d <= rows[row, s, LIMIT]:
                        out_mask[slot, s // 32] |= ti.u32(1) << ti.u32(s % 32)
                        state = BLOCK_TOUCHED
                        if d - rows[row, s, LIMIT] < deepest:
                            deepest = d - rows[row, s, LIMIT]
                            first = s
                        # Every configuration of the child collides: each of its cells too; a
                        # single cell is occupied by its first hit (no finer level reads the bits).
                        if d <= rows[row, s, FULL] or child == 1:
                            state = BLOCK_FULL
            children[slot, 0] = o
            for k in ti.static(range(K)):
                children[slot, 1 + k] = coords[k]
            children[slot, K + 1] = state
            children[slot, K + 2] = flat
            children[slot, K + 3] = first
            carry = True  # the next child's local coordinates, the last joint's fastest
            for k in ti.static(range(K)):
                kk = K - 1 - k
                if carry:
                    local[kk] += 1
                    if local[kk] == shape[1, kk]:
                        local[kk] = 0
                    else:
                        carry = False


@ti.kernel
def sphere_centres_kernel(
    K: ti.template(), origins: ND(), axes: ND(), seg_start: ND(), sph: ND(), q: ND(), out: ND()
):
    for n in range(q.shape[0]):
        F = ti.Matrix.identity(ti.f64, 4)
        for j in ti.static(range(K + 1)):
            if ti.static(j > 0):
                F = segment_step(F, origins, axes, j - 1, q[n, j - 1])
            for s in range(seg_start[j], seg_start[j + 1]):
                c = F @ ti.Vector([sph[s, 0], sph[s, 1], sph[s, 2], 1.0])
                for d in ti.static(range(3)):
                    out[n, s, d] = c[d]


class OccupancyRaster:
    """Rasterizes obstacles for one planning chain on one grid.

    Blocks of 16^K, 8^K, 4^K, 2^K cells, then single cells: each level tests only the children
    of the blocks the previous level flagged, and only the spheres flagged there, so the work
    follows the obstacle's C-space surface, not the grid. All data travel as ndarrays, so the
    kernels compile once per joint count K, not once per grid or robot.
    """

    # Cells per block edge at each level, chosen by paired runs of the alternatives on the same
    # obstacles (docs/performance.md, the rasterizer); every choice gives the same cells.
    LEVELS = (16, 8, 4, 2, 1)

    def __init__(
        self,
        lower,
        widths,
        cells,
        origins,
        axes,
        sphere_segment,
        sphere_center,
        sphere_radius,
    ):
        self.K = K = len(cells)
        self.cells = np.asarray(cells, dtype=np.int32)
        self.S = S = len(sphere_radius)
        self.lower = np.asarray(lower, dtype=np.float64)
        self.widths = np.asarray(widths, dtype=np.float64)
        self.origins = np.ascontiguousarray(origins, dtype=np.float64)
        self.axes = np.ascontiguousarray(axes, dtype=np.float64)
        seg = np.asarray(sphere_segment)
        if np.any(seg == 0):  # what the first joint turns is all the tables hold
            raise ValueError("spheres of segment 0 (no grid joint moves them) are set apart")
        self.seg_start = np.searchsorted(seg, np.arange(K + 2)).astype(np.int32)
        self.sph = np.zeros((max(S, 1), 4))
        if S:
            self.sph[:S, :3] = sphere_center
            self.sph[:S, 3] = sphere_radius
        self.words = max(1, -(-S // 32))
        # Per level, per joint and per block coordinate: origin_j @ Rot(axis_j, q) at the
        # block's centre value; and per level and row the spheres' centres and growths
        # (kernels/sphere_rows.py), so a test moves a tabulated centre by the first joint's
        # entry instead of chaining every joint's frame for every block of every obstacle.
        steps = {size: self._segment_table(size) for size in self.LEVELS}
        self._first_turn = {size: np.ascontiguousarray(t[0]) for size, t in steps.items()}
        self._rows = {
            size: row_table(self.widths, self.cells, size, t, self.axes, self.seg_start, self.sph)
            for size, t in steps.items()
        }
        self._shapes = {
            size: self._level_shape(size, parent)
            for size, parent in zip(self.LEVELS, (None, *self.LEVELS[:-1]), strict=True)
        }
        self._cell_shape = self._level_shape(1, 1)  # a cell's own test (``cells_hit``)

    def _level_shape(self, size: int, parent: int | None) -> np.ndarray:
        """``refine``'s shape for children of ``size`` cells (from the whole grid when
        ``parent`` is None): per joint the grid's cells, the children per parent, a child's
        stride in its table's row (the first joint has none) and the grid's C-order stride."""
        blocks = -(-self.cells // size)
        ratio = blocks if parent is None else np.full(self.K, parent // size)
        row_stride = [int(np.prod(blocks[k + 1 :])) if k else 0 for k in range(self.K)]
        cell_stride = [int(np.prod(self.cells[k + 1 :])) for k in range(self.K)]
        return np.stack([self.cells, ratio, row_stride, cell_stride]).astype(np.int32)

    def _segment_table(self, size: int) -> np.ndarray:
        table = np.zeros((self.K, int(-(-self.cells.max() // size)), 4, 4))
        segment_table_kernel(self.K, self.lower, self.widths, size, self.origins, self.axes, table)
        return table

    def rasterize(
        self,
        primitives: np.ndarray,
        exclude: np.ndarray | None = None,
        field: np.ndarray | None = None,
    ) -> np.ndarray:
        """Sorted flat C-order indices of the cells this obstacle makes occupied; spheres
        flagged in ``exclude`` (S,) are not tested against it (contacts allowed); ``field``:
        the values distance-field primitives index into."""
        return self.rasterize_many([(primitives, exclude, field)])[0]

    def rasterize_many(
        self, obstacles: list[tuple[np.ndarray, np.ndarray | None, np.ndarray | None]]
    ) -> list[np.ndarray]:
        """``rasterize`` of each (primitives, exclude, field), all in one launch a level."""
        prims, prim_start, field = _stacked(obstacles)
        K, n_obstacles = self.K, len(obstacles)
        # obstacle, coordinates, state, first cell, the sphere its children test first
        blocks = np.zeros((n_obstacles, K + BLOCK_COLUMNS), dtype=np.int32)
        blocks[:, 0] = np.arange(n_obstacles)
        mask = self._sphere_masks(obstacles)
        candidates = np.flatnonzero(np.diff(prim_start) > 0).astype(np.int32)
        for size, shape in self._shapes.items():
            blocks, mask = self._refine(
                size, shape, prims, prim_start, field, blocks, mask, candidates
            )
            candidates = np.flatnonzero(blocks[:, K + 1]).astype(np.int32)
        # Children follow their parents in order, so each obstacle's cells are one run.
        flat = blocks[candidates, K + 2].astype(np.int64)
        bounds = np.searchsorted(blocks[candidates, 0], np.arange(n_obstacles + 1))
        return [np.sort(flat[bounds[o] : bounds[o + 1]]) for o in range(n_obstacles)]

    def cells_hit(
        self,
        coords: np.ndarray,
        obstacles: list[tuple[np.ndarray, np.ndarray | None, np.ndarray | None]],
    ) -> np.ndarray:
        """Which of the cells ``coords`` (n, K) any of ``obstacles`` (as for ``rasterize_many``)
        makes occupied: the cell test alone, for a few cells, with the same result as
        rasterizing (every sphere tested where the levels test those they flagged)."""
        prims, prim_start, field = _stacked(obstacles)
        coords = np.asarray(coords, dtype=np.int32).reshape(-1, self.K)
        n, K = coords.shape[0], self.K
        blocks = np.zeros((n * len(obstacles), K + BLOCK_COLUMNS), dtype=np.int32)
        blocks[:, 0] = np.repeat(np.arange(len(obstacles)), n)
        blocks[:, 1 : K + 1] = np.tile(coords, (len(obstacles), 1))
        mask = self._sphere_masks(obstacles)[blocks[:, 0]]
        candidates = np.flatnonzero(np.diff(prim_start)[blocks[:, 0]] > 0).astype(np.int32)
        children, _ = self._refine(
            1, self._cell_shape, prims, prim_start, field, blocks, mask, candidates
        )
        hit = np.zeros(blocks.shape[0], dtype=bool)
        hit[candidates] = children[:, K + 1] == BLOCK_FULL
        return hit.reshape(len(obstacles), n).any(axis=0)

    def _sphere_masks(self, obstacles) -> np.ndarray:
        """Per obstacle, the bits of the spheres it is tested against (not those it may touch)."""
        tested = np.ones((len(obstacles), self.words * 32), dtype=bool)
        tested[:, self.S :] = False
        for o, (_, exclude, _) in enumerate(obstacles):
            if exclude is not None:
                tested[o, : self.S] &= ~np.asarray(exclude, dtype=bool)
        return np.packbits(tested, axis=1, bitorder="little").view(np.uint32)

    def _refine(self, size, shape, prims, prim_start, field, blocks, mask, candidates):
        """``refine``'s children (blocks, sphere bits) of the ``candidates`` of ``blocks``."""
        n = candidates.size * int(np.prod(shape[1]))
        children = np.empty((n, self.K + BLOCK_COLUMNS), dtype=np.int32)
        out_mask = np.empty((n, self.words), dtype=np.uint32)
        if n:
            refine(
                self.K,
                size,
                shape,
                self._first_turn[size],
                self._rows[size],
                prims,
                prim_start,
                field,
                blocks,
                mask,
                candidates,
                children,
                out_mask,
            )
        return children, out_mask

    def sphere_centres(self, q: np.ndarray) -> np.ndarray:
        """Forward kinematics in Taichi: (N, S, 3) sphere centres for N configurations."""
        q = np.ascontiguousarray(np.atleast_2d(q), dtype=np.float64)
        out = np.zeros((q.shape[0], self.S, 3))
        sphere_centres_kernel(self.K, self.origins, self.axes, self.seg_start, self.sph, q, out)
        return out


def _stacked(obstacles) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """The obstacles' primitives in one array, where obstacle o's are rows prim_start[o] to
    prim_start[o + 1] - 1, and their distance fields' values in one, indices shifted to match."""
    rows, values, starts, offset = [], [np.zeros(1)], [0], 1
    for primitives, _, field in obstacles:
        p = np.array(primitives, dtype=np.float64, ndmin=2)
        if p.ndim != 2 or p.size == 0:
            p = np.zeros((0, 1))
        if field is not None and p.shape[0]:
            p[p[:, 0] == PRIM_FIELD, 9] += offset
            values.append(np.asarray(field, dtype=np.float64).ravel())
            offset += values[-1].size
        rows.append(p)
        starts.append(starts[-1] + p.shape[0])
    width = max((p.shape[1] for p in rows), default=1)
    prims = np.zeros((max(starts[-1], 1), width))
    for o, p in enumerate(rows):
        prims[starts[o] : starts[o + 1], : p.shape[1]] = p
    return prims, np.array(starts, dtype=np.int32), np.concatenate(values)
