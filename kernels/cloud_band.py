"""The cell test of a cloud's cells, sphere by sphere, between its distance field's two bounds.

A cloud rasterized through its distance field (kernels/occupancy.py) occupies every cell whose
lower bound of the distance passes the cell test, a band of cells more than the cloud's own
balls. For each such cell and sphere this computes the test's limit (the sphere's radius plus
how far the cell lets its centre move) and sorts the pair: surely hit (even an upper bound of
the distance, through the same voxel, passes), surely clear (the lower bound fails), or to be
decided on the points themselves (service/cspace/cloud_cells.py), so the cells end up exactly
those of one ball a point.
"""

import numpy as np
import taichi as ti

from neuroplan.kernels.occupancy import OccupancyRaster
from neuroplan.kernels.primitives import ND, PRIM_FIELD, field_voxel, primitive_sdf
from neuroplan.kernels.sphere_rows import EPS, axis_lever, segment_step

CLEAR, HIT, UNDECIDED = 0, 1, 2


@ti.func
def field_upper(p, prims: ND(), k, field: ND()):
    """An upper bound of the distance from p to a field's balls: through c (p's nearest point
    of the box), the voxel centre v nearest c and the occupied voxel nearest v, which holds a
    ball centre within the offset of its own centre."""
    outside, flat, gap = field_voxel(p, prims, k)
    start = ti.cast(prims[k, 9], ti.i32)
    radius = prims[k, 10]
    return ti.sqrt(outside) + ti.sqrt(gap) + field[start + flat] + (prims[k, 8] - radius) - radius


@ti.kernel
def band_kernel(
    K: ti.template(),
    lower: ND(),
    widths: ND(),
    coords: ND(),
    origins: ND(),
    axes: ND(),
    seg_start: ND(),
    sph: ND(),
    prims: ND(),
    field: ND(),
    exclude: ND(),
    status: ND(),
    centres: ND(),
    limit: ND(),
):
    for n in range(coords.shape[0]):
        frame = ti.Matrix.zero(ti.f64, K + 1, 12)  # every frame first (row_table_kernel)
        F = ti.Matrix.identity(ti.f64, 4)
        for j in ti.static(range(K + 1)):
            if ti.static(j > 0):
                q = lower[j - 1] + (coords[n, j - 1] + 0.5) * widths[j - 1]
                F = segment_step(F, origins, axes, j - 1, q)
            for r in ti.static(range(3)):
                for c in ti.static(range(4)):
                    frame[j, 3 * r + c if c < 3 else 9 + r] = F[r, c]
        hit = 0  # once a sphere surely hits, the cell is decided: the rest stay CLEAR
        for j in ti.static(range(K + 1)):
            R = ti.Matrix([[frame[j, 3 * r + c] for c in range(3)] for r in range(3)])
            t = ti.Vector([frame[j, 9 + r] for r in range(3)])
            for s in range(seg_start[j], seg_start[j + 1]):
                if hit == 1 or exclude[s] != 0:
                    continue
                centre = R @ ti.Vector([sph[s, 0], sph[s, 1], sph[s, 2]]) + t
                reach = 0.0
                for i in ti.static(range(j)):
                    Ri = ti.Matrix([[frame[i + 1, 3 * r + c] for c in range(3)] for r in range(3)])
                    point = ti.Vector([frame[i + 1, 9 + r] for r in range(3)])
                    direction = Ri @ ti.Vector([axes[i, 0], axes[i, 1], axes[i, 2]])
                    reach += axis_lever(centre, point, direction) * widths[i] * 0.5
                bound = sph[s, 3] + EPS + reach
                low, high = 1e30, 1e30
                for k in range(prims.shape[0]):
                    d = primitive_sdf(centre, prims, k, field)
                    low = ti.min(low, d)
                    if ti.cast(prims[k, 0], ti.i32) == PRIM_FIELD:
                        d = field_upper(centre, prims, k, field)
                    high = ti.min(high, d)
                code = CLEAR
                if high <= bound:
                    code = HIT
                    hit = 1
                elif low <= bound:
                    code = UNDECIDED
                status[n, s] = ti.u8(code)
                for d in ti.static(range(3)):
                    centres[n, s, d] = centre[d]
                limit[n, s] = bound


def band_tests(
    raster: OccupancyRaster,
    coords: np.ndarray,
    prims: np.ndarray,
    field: np.ndarray,
    exclude: np.ndarray | None = None,
) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """For cells ``coords`` (N, K): each sphere's (N, S) status (CLEAR, HIT, UNDECIDED), its
    centre at the cell's centre (N, S, 3) and the distance its cell test allows (N, S)."""
    coords = np.ascontiguousarray(coords, dtype=np.int32).reshape(-1, raster.K)
    n, S = len(coords), raster.S
    status = np.zeros((n, max(S, 1)), dtype=np.uint8)
    centres = np.zeros((n, max(S, 1), 3))
    limit = np.zeros((n, max(S, 1)))
    skip = np.zeros(max(S, 1), dtype=np.uint8)
    if exclude is not None:
        skip[:S] = np.asarray(exclude, dtype=bool)
    if n and S:
        band_kernel(
            raster.K,
            raster.lower,
            raster.widths,
            coords,
            raster.origins,
            raster.axes,
            raster.seg_start,
            raster.sph,
            np.ascontiguousarray(prims, dtype=np.float64),
            np.ascontiguousarray(field, dtype=np.float64),
            skip,
            status,
            centres,
            limit,
        )
    return status[:, :S], centres[:, :S], limit[:, :S]
