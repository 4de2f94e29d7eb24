"""Conservative configuration-space rasterization of obstacles, each on its own.

A cell is marked occupied when any configuration in the closed cell may collide: each robot
sphere is inflated by sum_j r_j * d_j / 2, with r_j its centre's distance from joint j's axis at
the cell's centre configuration (why that bounds the motion over the whole cell:
service/robot/chain.py). A first pass does the same test for blocks of B^K cells (the half
block width, the distances at the block's centre), and records
per block which spheres may touch the obstacle; the cell pass then tests only those spheres in
only those blocks. That is what makes re-rasterizing a small obstacle cheap. Several obstacles
go through the levels together (a block row remembers its obstacle), so a whole world costs one
launch a level, not one an obstacle.
"""

import numpy as np
import taichi as ti

from neuroplan.kernels.primitives import ND, PRIM_FIELD, primitives_distance

EPS = 1e-9  # metres; absorbs rounding, keeps the test conservative


@ti.func
def rotation4(axis, angle):
    c, s = ti.cos(angle), ti.sin(angle)
    C = 1.0 - c
    x, y, z = axis[0], axis[1], axis[2]
    return ti.Matrix(
        [
            [c + x * x * C, x * y * C - z * s, x * z * C + y * s, 0.0],
            [y * x * C + z * s, c + y * y * C, y * z * C - x * s, 0.0],
            [z * x * C - y * s, z * y * C + x * s, c + z * z * C, 0.0],
            [0.0, 0.0, 0.0, 1.0],
        ],
        dt=ti.f64,
    )


@ti.func
def segment_step(F, origins: ND(), axes: ND(), j, angle):
    """F @ origin_j @ Rot(axis_j, angle): the frame of segment j+1 from that of segment j."""
    origin = ti.Matrix.identity(ti.f64, 4)
    for r, c in ti.static(ti.ndrange(4, 4)):
        origin[r, c] = origins[j, r, c]
    return F @ origin @ rotation4(ti.Vector([axes[j, 0], axes[j, 1], axes[j, 2]]), angle)


@ti.func
def axis_lever(c, point, direction):
    """Distance of point c from the axis through ``point`` along unit ``direction``."""
    rel = c - point
    return (rel - rel.dot(direction) * direction).norm()


@ti.func
def centre_frames(K: ti.template(), steps: ND(), coords):
    """Each segment's frame at the configuration of block ``coords``' centre: rotation
    (row-major) then translation, a row per segment. Rigid frames as rotation and
    translation: the table's bottom row is 0 0 0 1."""
    frame = ti.Matrix.zero(ti.f64, K + 1, 12)
    FR = ti.Matrix.identity(ti.f64, 3)
    Ft = ti.Vector([0.0, 0.0, 0.0])
    for j in ti.static(range(K + 1)):
        if ti.static(j > 0):  # the joint at the child's centre value, from the table
            i = coords[j - 1]
            MR = ti.Matrix([[steps[j - 1, i, r, c] for c in range(3)] for r in range(3)], dt=ti.f64)
            Mt = ti.Vector([steps[j - 1, i, r, 3] for r in range(3)], dt=ti.f64)
            if ti.static(j == 1):
                FR, Ft = MR, Mt
            else:
                Ft = FR @ Mt + Ft
                FR = FR @ MR
        for r in ti.static(range(3)):
            for c in ti.static(range(3)):
                frame[j, 3 * r + c] = FR[r, c]
            frame[j, 9 + r] = Ft[r]
    return frame


@ti.func
def axis_lines(K: ti.template(), axes: ND(), frame):
    """Each joint's axis, a point on it and its direction, once a block and not once a
    sphere: joint i turns segment i about its axis, through that frame's origin."""
    axis_line = ti.Matrix.zero(ti.f64, K, 6)
    for i in ti.static(range(K)):
        Ri = ti.Matrix([[frame[i + 1, 3 * r + c] for c in range(3)] for r in range(3)])
        direction = Ri @ ti.Vector([axes[i, 0], axes[i, 1], axes[i, 2]])
        for r in ti.static(range(3)):
            axis_line[i, r] = frame[i + 1, 9 + r]
            axis_line[i, 3 + r] = direction[r]
    return axis_line


@ti.kernel
def refine(
    K: ti.template(),
    widths: ND(),
    cells: ND(),
    child: ti.i32,
    ratio: ND(),
    steps: ND(),
    reach_bound: ND(),
    axes: ND(),
    seg_start: ND(),
    sph: ND(),
    prims: ND(),
    prim_start: ND(),
    field: ND(),
    parent_obstacle: ND(),
    parent_coords: ND(),
    parent_mask: ND(),
    parent_full: ND(),
    candidates: ND(),
    out_obstacle: ND(),
    out_coords: ND(),
    out_mask: ND(),
    out_full: ND(),
):
    """Split each candidate parent block into ratio^K children of child^K cells and test them.

    A child gets a bit per sphere for which some cell in it may pass the cell test (tested only
    for the spheres its parent flagged; a cell's distance from an axis differs from the child
    centre's by at most the later joints' motion), so the levels cull exactly; and ``full``
    when every cell in it surely collides: the SDF is 1-Lipschitz and no configuration of the
    child moves the centre further than the child's inflation, so d + that <= r settles them.
    With child = 1 the bit test is exactly the conservative cell test.
    """
    per_parent = 1
    for k in ti.static(range(K)):
        per_parent *= ratio[k]
    for slot in range(candidates.shape[0] * per_parent):
        p = candidates[slot // per_parent]
        o = parent_obstacle[p]
        out_obstacle[slot] = o
        rest = slot % per_parent
        local = ti.Vector([0] * K)
        for k in ti.static(range(K)):
            kk = K - 1 - k
            local[kk] = rest % ratio[kk]
            rest = rest // ratio[kk]
        coords = ti.Vector([0] * K)
        inside = True
        for k in ti.static(range(K)):
            coords[k] = parent_coords[p, k] * ratio[k] + local[k]
            out_coords[slot, k] = coords[k]
            if coords[k] * child >= cells[k]:
                inside = False
        any_parent = ti.u32(0)
        for w in range(out_mask.shape[1]):
            out_mask[slot, w] = ti.u32(0)
            any_parent |= parent_mask[p, w]
        full = 0
        if inside:
            full = ti.cast(parent_full[p], ti.i32)
        if inside and full == 0 and any_parent != 0:
            half = ti.Vector([0.0] * K)
            cell_half = ti.Vector([0.0] * K)
            for k in ti.static(range(K)):
                half[k] = widths[k] * child * 0.5
                cell_half[k] = widths[k] * 0.5
            # Every segment's frame at the child's centre configuration, all computed before
            # any sphere is tested: Taichi 1.7's CFG optimisation mis-forwards stores to local
            # matrices across the sphere loop when the two are interleaved (a toy kernel
            # reproduced it), and the rasterizer-equals-brute-force tests catch it.
            frame = centre_frames(K, steps, coords)
            axis_line = axis_lines(K, axes, frame)
            for j in ti.static(range(K + 1)):
                R = ti.Matrix([[frame[j, 3 * r + c] for c in range(3)] for r in range(3)])
                t = ti.Vector([frame[j, 9 + r] for r in range(3)])
                for s in range(seg_start[j], seg_start[j + 1]):
                    if full == 1:
                        break
                    if (parent_mask[p, s // 32] >> ti.u32(s % 32)) & ti.u32(1) == 0:
                        continue
                    centre = R @ ti.Vector([sph[s, 0], sph[s, 1], sph[s, 2]]) + t
                    d = primitives_distance(centre, prims, prim_start[o], prim_start[o + 1], field)
                    if d > sph[s, 3] + EPS + reach_bound[s]:
                        continue  # beyond the largest reach any child could have
                    lever = ti.Vector([0.0] * K)
                    grow = 0.0  # how far the centre can move within the child
                    for i in ti.static(range(j)):
                        point = ti.Vector([axis_line[i, r] for r in range(3)])
                        direction = ti.Vector([axis_line[i, 3 + r] for r in range(3)])
                        lever[i] = axis_lever(centre, point, direction)
                        grow += lever[i] * half[i]
                    reach = grow
                    if child > 1:
                        # What a cell of the child's own test could add: its inflation, with
                        # each distance from an axis grown by the later joints' motion.
                        for i in ti.static(range(j)):
                            later = lever[i]
                            for k in ti.static(range(i + 1, j)):
                                later += lever[k] * half[k]
                            reach += later * cell_half[i]
                    if d <= sph[s, 3] + EPS + reach:
                        out_mask[slot, s // 32] |= ti.u32(1) << ti.u32(s % 32)
                        # Every configuration of the child collides: each of its cells too; a
                        # single cell is occupied by its first hit (no finer level reads the
                        # bits).
                        if d + grow <= sph[s, 3] or child == 1:
                            full = 1
        out_full[slot] = ti.u8(full)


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


@ti.kernel
def segment_table_kernel(
    K: ti.template(), lower: ND(), widths: ND(), size: ti.i32, origins: ND(), axes: ND(), out: ND()
):
    """out[j, i] = origin_j @ Rot(axis_j, q) at the centre value q of block i (size cells) on
    joint j: what ``refine`` multiplies by instead of building each block's rotation."""
    for j, i in ti.ndrange(out.shape[0], out.shape[1]):
        q = lower[j] + (i * size + size * 0.5) * widths[j]
        M = segment_step(ti.Matrix.identity(ti.f64, 4), origins, axes, j, q)
        for r, c in ti.static(ti.ndrange(4, 4)):
            out[j, i, r, c] = M[r, c]


class OccupancyRaster:
    """Rasterizes obstacles for one planning chain on one grid.

    Blocks of 16^K, 4^K, 2^K cells, then single cells: each level tests only the children of the
    blocks the previous level flagged, and only the spheres flagged there, so the work follows
    the obstacle's C-space surface, not the grid. All data travel as ndarrays, so the kernels
    compile once per joint count K, not once per grid or robot.
    """

    # Cells per block edge at each level. Measured on the seed world (same cells): 8, 2, 1 took
    # 1.00; 8, 4, 2, 1 0.90; 16, 4, 2, 1 0.82-0.91 at 64^3 (0.96 at 32^3, 0.88 at 128^3).
    LEVELS = (16, 4, 2, 1)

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
        self.seg_start = np.searchsorted(seg, np.arange(K + 2)).astype(np.int32)
        self.sph = np.zeros((max(S, 1), 4))
        if S:
            self.sph[:S, :3] = sphere_center
            self.sph[:S, 3] = sphere_radius
        self.words = max(1, -(-S // 32))
        # Per level, per joint and per block coordinate: origin_j @ Rot(axis_j, q) at the
        # block's centre value, so a test multiplies by a table entry instead of building the
        # rotation (trigonometry and a second matrix product) for every block of every obstacle.
        self._steps = {size: self._segment_table(size) for size in self.LEVELS}
        self._reach_bounds = {size: self._reach_bound(size) for size in self.LEVELS}

    def _segment_table(self, size: int) -> np.ndarray:
        table = np.zeros((self.K, int(-(-self.cells.max() // size)), 4, 4))
        segment_table_kernel(self.K, self.lower, self.widths, size, self.origins, self.axes, table)
        return table

    def _reach_bound(self, size: int) -> np.ndarray:
        """Per sphere, at least the ``reach`` of ``refine``'s test in any child of ``size``
        cells: its distance from joint i's axis is at most the lengths of the segments between
        them plus its own offset (every step a rigid motion), whatever the joints' values. A
        sphere farther from the obstacle than this misses without its levers computed."""
        links = np.linalg.norm(self.origins[:, :3, 3], axis=1)
        half, cell_half = self.widths * size / 2, self.widths / 2
        bound = np.zeros(max(self.S, 1))
        for s in range(self.S):
            j = int(np.searchsorted(self.seg_start, s, side="right")) - 1
            lever = [links[i + 1 : j].sum() + np.linalg.norm(self.sph[s, :3]) for i in range(j)]
            grow = sum(lever[i] * half[i] for i in range(j))
            extra = sum(
                (lever[i] + sum(lever[k] * half[k] for k in range(i + 1, j))) * cell_half[i]
                for i in range(j)
            )
            bound[s] = (grow + (extra if size > 1 else 0.0)) * (1 + 1e-9) + 1e-12
        return bound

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
        coords = np.zeros((n_obstacles, K), dtype=np.int32)
        mask = np.full((n_obstacles, self.words), 0xFFFFFFFF, dtype=np.uint32)
        for o, (_, exclude, _) in enumerate(obstacles):
            for sphere in np.flatnonzero(exclude) if exclude is not None else ():
                mask[o, sphere // 32] &= ~np.uint32(1 << (sphere % 32))
        full = np.zeros(n_obstacles, dtype=np.uint8)
        owner = np.arange(n_obstacles, dtype=np.int32)
        candidates = np.flatnonzero(np.diff(prim_start) > 0).astype(np.int32)
        parent_size = None
        for size in self.LEVELS:
            if parent_size is None:
                ratio = -(-self.cells // size)
            else:
                ratio = np.full(K, parent_size // size, dtype=np.int32)
            ratio = ratio.astype(np.int32)
            n = candidates.size * int(np.prod(ratio))
            out_owner = np.zeros(n, dtype=np.int32)
            out_coords = np.zeros((n, K), dtype=np.int32)
            out_mask = np.zeros((n, self.words), dtype=np.uint32)
            out_full = np.zeros(n, dtype=np.uint8)
            if n:
                refine(
                    K,
                    self.widths,
                    self.cells,
                    size,
                    ratio,
                    self._steps[size],
                    self._reach_bounds[size],
                    self.axes,
                    self.seg_start,
                    self.sph,
                    prims,
                    prim_start,
                    field,
                    owner,
                    coords,
                    mask,
                    full,
                    candidates,
                    out_owner,
                    out_coords,
                    out_mask,
                    out_full,
                )
            owner, coords, mask, full = out_owner, out_coords, out_mask, out_full
            candidates = np.flatnonzero(full | mask.any(axis=1)).astype(np.int32)
            parent_size = size
        # Children follow their parents in order, so each obstacle's cells are one run.
        flat = np.ravel_multi_index(tuple(coords[candidates].T), tuple(self.cells))
        bounds = np.searchsorted(owner[candidates], np.arange(n_obstacles + 1))
        return [np.sort(flat[bounds[o] : bounds[o + 1]]) for o in range(n_obstacles)]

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
