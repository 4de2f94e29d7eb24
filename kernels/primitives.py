"""Signed distances from points to obstacle primitives, in Taichi.

One row of a primitives array per shape (layout: service/cspace/obstacles.py); distance fields
index into a separate array of values. Kept apart from the rasterizer because the point-cloud
band and the tests measure the same distances the rasterizer tests against.
"""

import numpy as np
import taichi as ti

PRIM_SPHERE, PRIM_CAPSULE, PRIM_BOX, PRIM_PLANE, PRIM_FIELD = 1, 2, 3, 4, 5
ND = ti.types.ndarray


@ti.func
def field_voxel(p, prims: ti.types.ndarray(), k):
    """Where p meets distance-field primitive k: its squared distance from the field's box,
    the flat index of the voxel holding c (p's nearest point of the box), and c's squared
    distance from that voxel's centre."""
    edge = prims[k, 4]
    flat = 0
    gap = 0.0
    outside = 0.0
    for j in ti.static(range(3)):
        n = ti.cast(prims[k, 5 + j], ti.i32)
        c = ti.math.clamp(p[j], prims[k, 1 + j], prims[k, 1 + j] + n * edge)
        outside += (p[j] - c) * (p[j] - c)
        i = ti.math.clamp(ti.cast(ti.floor((c - prims[k, 1 + j]) / edge), ti.i32), 0, n - 1)
        flat = flat * n + i
        off = c - (prims[k, 1 + j] + (i + 0.5) * edge)
        gap += off * off
    return outside, flat, gap


@ti.func
def primitive_sdf(p, prims: ti.types.ndarray(), k, field: ti.types.ndarray()):
    """Signed distance from p to primitive k (layout: service/cspace/obstacles.py); a distance
    field's is a lower bound. With c the point of the field's box nearest p and v the voxel
    centre nearest c, every ball centre x lies in the box, so |p - x|^2 >= |p - c|^2 +
    |c - x|^2 (c is p's projection on a convex set), and |c - x| >= field(v) - |c - v| - the
    farthest a centre lies from its voxel's centre (the triangle inequality twice)."""
    code = ti.cast(prims[k, 0], ti.i32)
    d = 1e30
    if code == PRIM_FIELD:
        outside, flat, gap = field_voxel(p, prims, k)
        start = ti.cast(prims[k, 9], ti.i32)
        radius = prims[k, 10]
        inner = ti.max(field[start + flat] - (prims[k, 8] - radius) - ti.sqrt(gap), 0.0)
        d = ti.sqrt(outside + inner * inner) - radius
    elif code == PRIM_SPHERE:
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
            q[j] = prims[k, 4 + j] * v[0] + prims[k, 7 + j] * v[1] + prims[k, 10 + j] * v[2]
        e = ti.abs(q) - ti.Vector([prims[k, 13], prims[k, 14], prims[k, 15]])
        d = ti.max(e, 0.0).norm() + ti.min(ti.max(e[0], e[1], e[2]), 0.0)
    elif code == PRIM_PLANE:
        v = p - ti.Vector([prims[k, 1], prims[k, 2], prims[k, 3]])
        d = v[0] * prims[k, 4] + v[1] * prims[k, 5] + v[2] * prims[k, 6]
    return d


@ti.func
def primitives_distance(c, prims: ND(), first, last, field: ND()):
    """Smallest signed distance from point c to primitives ``first`` to ``last`` - 1."""
    d = 1e30
    for k in range(first, last):
        d = ti.min(d, primitive_sdf(c, prims, k, field))
    return d


@ti.kernel
def distances_kernel(points: ND(), prims: ND(), n_prims: ti.i32, field: ND(), out: ND()):
    for n in range(points.shape[0]):
        c = ti.Vector([points[n, 0], points[n, 1], points[n, 2]])
        out[n] = primitives_distance(c, prims, 0, n_prims, field)


def distances(points: np.ndarray, primitives: np.ndarray, field: np.ndarray | None = None):
    """The distances the rasterizer uses, at points (N, 3): exact for shapes, a lower bound for
    a distance field; what tests hold against the exact distances."""
    out = np.zeros(len(points))
    prims = np.ascontiguousarray(primitives, dtype=np.float64)
    values = np.ascontiguousarray(np.zeros(1) if field is None else field, dtype=np.float64)
    pts = np.ascontiguousarray(points, dtype=np.float64)
    distances_kernel(pts, prims, prims.shape[0], values, out)
    return out
