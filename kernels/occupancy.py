"""Conservative configuration-space rasterization of one obstacle at a time.

A cell is marked occupied when any configuration in the closed cell may collide: each robot
sphere is inflated by sum_j rho_j * d_j / 2 (lever-arm bound times half the cell width). A first
pass does the same test for blocks of B^K cells (inflated by the half block width), and records
per block which spheres may touch the obstacle; the cell pass then tests only those spheres in
only those blocks. That is what makes re-rasterizing a small obstacle cheap.
"""

import numpy as np
import taichi as ti

PRIM_SPHERE, PRIM_CAPSULE, PRIM_BOX, PRIM_PLANE = 1, 2, 3, 4
EPS = 1e-9  # metres; absorbs rounding, keeps the test conservative


@ti.func
def rotation4(axis, angle):
    c, s = ti.cos(angle), ti.sin(angle)
    C = 1.0 - c
    x, y, z = axis[0], axis[1], axis[2]
    return ti.Matrix([
        [c + x * x * C, x * y * C - z * s, x * z * C + y * s, 0.0],
        [y * x * C + z * s, c + y * y * C, y * z * C - x * s, 0.0],
        [z * x * C - y * s, z * y * C + x * s, c + z * z * C, 0.0],
        [0.0, 0.0, 0.0, 1.0],
    ], dt=ti.f64)


@ti.func
def primitive_sdf(p, prims: ti.types.ndarray(), k):
    """Signed distance from p to primitive k (layout: service/obstacles.py)."""
    code = ti.cast(prims[k, 0], ti.i32)
    d = 1e30
    if code == PRIM_SPHERE:
        c = ti.Vector([prims[k, 1], prims[k, 2], prims[k, 3]])
        d = (p - c).norm() - prims[k, 4]
    elif code == PRIM_CAPSULE:
        a = ti.Vector([prims[k, 1], prims[k, 2], prims[k, 3]])
        b = ti.Vector([prims[k, 4], prims[k, 5], prims[k, 6]])
        ba = b - a
        pa = p - a
        denom = ba.dot(ba)
        h = 0.0
        if denom > 0:
            h = ti.math.clamp(pa.dot(ba) / denom, 0.0, 1.0)
        d = (pa - h * ba).norm() - prims[k, 7]
    elif code == PRIM_BOX:
        v = p - ti.Vector([prims[k, 1], prims[k, 2], prims[k, 3]])
        q = ti.Vector([0.0, 0.0, 0.0])
        for j in ti.static(range(3)):
            q[j] = (prims[k, 4 + j] * v[0] + prims[k, 7 + j] * v[1] + prims[k, 10 + j] * v[2])
        e = ti.abs(q) - ti.Vector([prims[k, 13], prims[k, 14], prims[k, 15]])
        d = ti.max(e, 0.0).norm() + ti.min(ti.max(e[0], e[1], e[2]), 0.0)
    elif code == PRIM_PLANE:
        v = p - ti.Vector([prims[k, 1], prims[k, 2], prims[k, 3]])
        d = v[0] * prims[k, 4] + v[1] * prims[k, 5] + v[2] * prims[k, 6]
    return d


ND = ti.types.ndarray


@ti.func
def segment_step(F, origins: ND(), axes: ND(), j, angle):
    """F @ origin_j @ Rot(axis_j, angle): the frame of segment j+1 from that of segment j."""
    origin = ti.Matrix.identity(ti.f64, 4)
    for r, c in ti.static(ti.ndrange(4, 4)):
        origin[r, c] = origins[j, r, c]
    return F @ origin @ rotation4(ti.Vector([axes[j, 0], axes[j, 1], axes[j, 2]]), angle)


@ti.func
def unravel(flat, cells: ND(), K: ti.template()):
    idx = ti.Vector([0] * K)
    rest = flat
    for k in ti.static(range(K)):
        kk = K - 1 - k
        idx[kk] = rest % cells[kk]
        rest = rest // cells[kk]
    return idx


@ti.func
def sphere_hits(s, F, half, sph: ND(), prims: ND(), n_prims, K: ti.template()):
    """Does sphere s (rows: centre xyz, radius, K lever arms), placed by F and inflated for a
    region of the given half-widths, reach any primitive?"""
    c4 = F @ ti.Vector([sph[s, 0], sph[s, 1], sph[s, 2], 1.0])
    c = ti.Vector([c4[0], c4[1], c4[2]])
    reach = sph[s, 3] + EPS
    for j in ti.static(range(K)):
        reach += sph[s, 4 + j] * half[j]
    hit = 0
    for k in range(n_prims):
        if primitive_sdf(c, prims, k) <= reach:
            hit = 1
            break
    return hit


@ti.kernel
def rasterize_blocks(K: ti.template(), lower: ND(), widths: ND(), nblocks: ND(), block: ti.i32,
                     origins: ND(), axes: ND(), seg_start: ND(), sph: ND(), prims: ND(),
                     n_prims: ti.i32, block_mask: ND()):
    """Per block of block^K cells: a bit per sphere that may touch the obstacle."""
    for b in range(block_mask.shape[0]):
        bi = unravel(b, nblocks, K)
        half = ti.Vector([0.0] * K)
        q = ti.Vector([0.0] * K)
        for k in ti.static(range(K)):
            half[k] = widths[k] * block * 0.5
            q[k] = lower[k] + (bi[k] * block + block * 0.5) * widths[k]
        for w in range(block_mask.shape[1]):
            block_mask[b, w] = ti.u32(0)
        F = ti.Matrix.identity(ti.f64, 4)
        for j in ti.static(range(K + 1)):
            if ti.static(j > 0):
                F = segment_step(F, origins, axes, j - 1, q[j - 1])
            for s in range(seg_start[j], seg_start[j + 1]):
                if sphere_hits(s, F, half, sph, prims, n_prims, K):
                    block_mask[b, s // 32] |= ti.u32(1) << ti.u32(s % 32)


@ti.kernel
def rasterize_cells(K: ti.template(), lower: ND(), widths: ND(), cells: ND(), nblocks: ND(),
                    block: ti.i32, origins: ND(), axes: ND(), seg_start: ND(), sph: ND(),
                    prims: ND(), n_prims: ti.i32, block_mask: ND(), mask: ND()) -> ti.i32:
    """mask[cell] = 1 where some configuration in the closed cell may touch the obstacle."""
    count = 0
    for n in range(mask.shape[0]):
        cell = unravel(n, cells, K)
        b = 0
        for k in ti.static(range(K)):
            b = b * nblocks[k] + cell[k] // block
        any_word = ti.u32(0)
        for w in range(block_mask.shape[1]):
            any_word |= block_mask[b, w]
        hit = 0
        if any_word != 0:
            half = ti.Vector([0.0] * K)
            q = ti.Vector([0.0] * K)
            for k in ti.static(range(K)):
                half[k] = widths[k] * 0.5
                q[k] = lower[k] + (cell[k] + 0.5) * widths[k]
            F = ti.Matrix.identity(ti.f64, 4)
            for j in ti.static(range(K + 1)):
                if ti.static(j > 0):
                    F = segment_step(F, origins, axes, j - 1, q[j - 1])
                if hit == 0:
                    for s in range(seg_start[j], seg_start[j + 1]):
                        bit = (block_mask[b, s // 32] >> ti.u32(s % 32)) & ti.u32(1)
                        if bit != 0 and sphere_hits(s, F, half, sph, prims, n_prims, K):
                            hit = 1
                            break
        mask[n] = ti.u8(hit)
        count += hit
    return count


@ti.kernel
def sphere_centres_kernel(K: ti.template(), origins: ND(), axes: ND(), seg_start: ND(),
                          sph: ND(), q: ND(), out: ND()):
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

    All data travel as ndarrays, so the kernels compile once per joint count K, not once per
    grid or robot.
    """

    def __init__(self, lower, widths, cells, origins, axes, sphere_segment, sphere_center,
                 sphere_radius, sphere_lever, block: int = 4):
        self.K = K = len(cells)
        self.block = block
        self.cells = np.asarray(cells, dtype=np.int32)
        self.nblocks = -(-self.cells // block)
        self.S = S = len(sphere_radius)
        self.lower = np.asarray(lower, dtype=np.float64)
        self.widths = np.asarray(widths, dtype=np.float64)
        self.origins = np.ascontiguousarray(origins, dtype=np.float64)
        self.axes = np.ascontiguousarray(axes, dtype=np.float64)
        seg = np.asarray(sphere_segment)
        self.seg_start = np.searchsorted(seg, np.arange(K + 2)).astype(np.int32)
        self.sph = np.zeros((max(S, 1), 4 + K))
        if S:
            self.sph[:S, :3] = sphere_center
            self.sph[:S, 3] = sphere_radius
            self.sph[:S, 4:] = sphere_lever
        words = max(1, -(-S // 32))
        self.block_mask = np.zeros((int(np.prod(self.nblocks)), words), dtype=np.uint32)
        self.mask = np.zeros(int(np.prod(self.cells)), dtype=np.uint8)

    def rasterize(self, primitives: np.ndarray) -> np.ndarray:
        """Flat C-order indices of the cells this obstacle (its primitives) makes occupied."""
        prims = np.ascontiguousarray(primitives, dtype=np.float64)
        if prims.ndim != 2 or prims.shape[0] == 0:
            return np.empty(0, dtype=np.int64)
        n = prims.shape[0]
        rasterize_blocks(self.K, self.lower, self.widths, self.nblocks, self.block, self.origins,
                         self.axes, self.seg_start, self.sph, prims, n, self.block_mask)
        count = rasterize_cells(self.K, self.lower, self.widths, self.cells, self.nblocks,
                                self.block, self.origins, self.axes, self.seg_start, self.sph,
                                prims, n, self.block_mask, self.mask)
        if count == 0:
            return np.empty(0, dtype=np.int64)
        return np.flatnonzero(self.mask)

    def sphere_centres(self, q: np.ndarray) -> np.ndarray:
        """Forward kinematics in Taichi: (N, S, 3) sphere centres for N configurations."""
        q = np.ascontiguousarray(np.atleast_2d(q), dtype=np.float64)
        out = np.zeros((q.shape[0], self.S, 3))
        sphere_centres_kernel(self.K, self.origins, self.axes, self.seg_start, self.sph, q, out)
        return out
