"""Cells where the arm may touch itself: its own sphere pairs against each other.

Computed once per chain (a new carried interval is a new chain), over the whole grid: blocks of
``SELF_BLOCK``^K cells are tested first, with the block's half widths in the bound, and only the
cells of flagged blocks are tested one by one, so the result is the cell test everywhere.
"""

import numpy as np
import taichi as ti

from neuroplan.kernels.occupancy import OccupancyRaster
from neuroplan.kernels.primitives import ND
from neuroplan.kernels.sphere_rows import EPS, axis_lever, segment_step

SELF_BLOCK = 4  # cells a side of the blocks culled first


@ti.kernel
def self_contact_kernel(
    K: ti.template(),
    lower: ND(),
    widths: ND(),
    size: ti.i32,
    coords: ND(),
    origins: ND(),
    axes: ND(),
    seg: ND(),
    sph: ND(),
    pairs: ND(),
    shrink: ti.f64,
    out: ND(),
):
    """out[n] = 1 when some configuration of block n (``coords[n]``, ``size`` cells a side)
    may bring a pair of the arm's own spheres, each less ``shrink``, into contact. Joints
    above both spheres of a pair turn them together and keep their distance; only those
    between them (the later one's levers times the block's half widths) can close it, by
    the cell bound of service/robot/chain.py."""
    for n in range(out.shape[0]):
        frame = ti.Matrix.zero(ti.f64, K + 1, 12)  # all frames first (row_table_kernel)
        F = ti.Matrix.identity(ti.f64, 4)
        for j in ti.static(range(K + 1)):
            if ti.static(j > 0):
                q = lower[j - 1] + (coords[n, j - 1] + 0.5) * size * widths[j - 1]
                F = segment_step(F, origins, axes, j - 1, q)
            for r in ti.static(range(3)):
                for c in ti.static(range(4)):
                    frame[j, 3 * r + c if c < 3 else 9 + r] = F[r, c]
        hit = 0
        for p in range(pairs.shape[0]):
            if hit == 1:
                break
            a, b = pairs[p, 0], pairs[p, 1]
            ca = ti.Vector([0.0, 0.0, 0.0])
            cb = ti.Vector([0.0, 0.0, 0.0])
            for j in ti.static(range(K + 1)):
                R = ti.Matrix([[frame[j, 3 * r + c] for c in range(3)] for r in range(3)])
                t = ti.Vector([frame[j, 9 + r] for r in range(3)])
                if seg[a] == j:
                    ca = R @ ti.Vector([sph[a, 0], sph[a, 1], sph[a, 2]]) + t
                if seg[b] == j:
                    cb = R @ ti.Vector([sph[b, 0], sph[b, 1], sph[b, 2]]) + t
            grow = 0.0
            for i in ti.static(range(K)):
                if seg[a] <= i and i < seg[b]:  # joint i moves b but not a
                    Ri = ti.Matrix([[frame[i + 1, 3 * r + c] for c in range(3)] for r in range(3)])
                    point = ti.Vector([frame[i + 1, 9 + r] for r in range(3)])
                    direction = Ri @ ti.Vector([axes[i, 0], axes[i, 1], axes[i, 2]])
                    grow += axis_lever(cb, point, direction) * widths[i] * size * 0.5
            if (ca - cb).norm() <= sph[a, 3] + sph[b, 3] - 2 * shrink + grow + EPS:
                hit = 1
        out[n] = ti.u8(hit)


def self_contacts(raster: OccupancyRaster, pairs: np.ndarray, shrink: float = 0.0) -> np.ndarray:
    """Sorted flat indices of the cells where a pair of the chain's own spheres (P, 2),
    each ``shrink`` metres smaller, may touch."""
    pairs = np.ascontiguousarray(pairs, dtype=np.int32).reshape(-1, 2)
    if pairs.shape[0] == 0:
        return np.empty(0, dtype=np.int64)
    seg = np.searchsorted(raster.seg_start, np.arange(raster.S), side="right").astype(np.int32)
    size = SELF_BLOCK
    blocks = np.indices(-(-raster.cells // size)).reshape(raster.K, -1).T
    flagged = blocks[_test(raster, blocks, size, seg - 1, pairs, shrink)]
    # the cells of the flagged blocks, within the grid
    local = np.indices((size,) * raster.K).reshape(raster.K, -1).T
    cells = (flagged[:, None, :] * size + local[None]).reshape(-1, raster.K)
    cells = cells[np.all(cells < raster.cells, axis=1)]
    hit = cells[_test(raster, cells, 1, seg - 1, pairs, shrink)]
    return np.sort(np.ravel_multi_index(tuple(hit.T), tuple(raster.cells))).astype(np.int64)


def _test(raster: OccupancyRaster, coords, size, seg, pairs, shrink) -> np.ndarray:
    coords = np.ascontiguousarray(coords, dtype=np.int32)
    out = np.zeros(len(coords), dtype=np.uint8)
    if len(coords):
        self_contact_kernel(
            raster.K,
            raster.lower,
            raster.widths,
            size,
            coords,
            raster.origins,
            raster.axes,
            seg,
            raster.sph,
            pairs,
            shrink,
            out,
        )
    return out.astype(bool)
