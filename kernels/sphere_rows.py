"""The arm's side of the cell test, computed once per chain and grid, not once per obstacle.

The first grid joint turns everything after it rigidly. A sphere's distances from every joint
axis, and so how far its centre can move within a block (its growth), do not depend on that
joint's value, and neither does the sphere's centre in the frame that joint turns. Both depend
only on the other grid joints: one row of blocks along the first joint shares them. This module
tabulates them per level and row, so the rasterizer's test of a block is one rigid motion of a
tabulated centre and the obstacle's distance, with the growth read from the table (why the
growth bounds the motion over the whole block: service/robot/chain.py).
"""

import numpy as np
import taichi as ti

from neuroplan.kernels.primitives import ND

# A row's entry per sphere: its centre in the first grid joint's frame (columns 0-2), the
# obstacle distance at or below which the test hits (its radius, EPS and the test's growth:
# with a cell's own test on top when blocks hold several cells, what finer levels may add),
# and the distance at or below which every configuration of the block collides (its radius
# less its growth within the block).
LIMIT, FULL = 3, 4
ROW_VALUES = 5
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


@ti.kernel
def segment_table_kernel(
    K: ti.template(), lower: ND(), widths: ND(), size: ti.i32, origins: ND(), axes: ND(), out: ND()
):
    """out[j, i] = origin_j @ Rot(axis_j, q) at the centre value q of block i (size cells) on
    joint j."""
    for j, i in ti.ndrange(out.shape[0], out.shape[1]):
        q = lower[j] + (i * size + size * 0.5) * widths[j]
        M = segment_step(ti.Matrix.identity(ti.f64, 4), origins, axes, j, q)
        for r, c in ti.static(ti.ndrange(4, 4)):
            out[j, i, r, c] = M[r, c]


@ti.kernel
def row_table_kernel(
    K: ti.template(),
    widths: ND(),
    size: ti.i32,
    blocks: ND(),
    steps: ND(),
    axes: ND(),
    seg_start: ND(),
    sph: ND(),
    out: ND(),
):
    """out[row, s]: sphere s's ROW_VALUES at the centre of the blocks (``size`` cells a side)
    of row ``row`` (the flat index of the other grid joints' block coordinates). Frames are
    those after the first joint's turn: its own step counts as the identity."""
    for row in range(out.shape[0]):
        coords = ti.Vector([0] * K)
        rest = row
        for k in ti.static(range(K - 1)):
            kk = K - 1 - k
            coords[kk] = rest % blocks[kk]
            rest = rest // blocks[kk]
        # Every segment's frame, all computed before any sphere is tested: Taichi 1.7's CFG
        # optimisation mis-forwards stores to local matrices across the sphere loop when the
        # two are interleaved (a toy kernel reproduced it); the rasterizer-equals-brute-force
        # tests catch it.
        frame = ti.Matrix.zero(ti.f64, K + 1, 12)
        FR = ti.Matrix.identity(ti.f64, 3)
        Ft = ti.Vector([0.0, 0.0, 0.0])
        for j in ti.static(range(K + 1)):
            if ti.static(j > 1):
                i = coords[j - 1]
                MR = ti.Matrix([[steps[j - 1, i, r, c] for c in range(3)] for r in range(3)])
                Mt = ti.Vector([steps[j - 1, i, r, 3] for r in range(3)])
                Ft = FR @ Mt + Ft
                FR = FR @ MR
            for r in ti.static(range(3)):
                for c in ti.static(range(3)):
                    frame[j, 3 * r + c] = FR[r, c]
                frame[j, 9 + r] = Ft[r]
        axis_line = ti.Matrix.zero(ti.f64, K, 6)  # joint i turns segment i about its axis
        for i in ti.static(range(K)):
            Ri = ti.Matrix([[frame[i + 1, 3 * r + c] for c in range(3)] for r in range(3)])
            direction = Ri @ ti.Vector([axes[i, 0], axes[i, 1], axes[i, 2]])
            for r in ti.static(range(3)):
                axis_line[i, r] = frame[i + 1, 9 + r]
                axis_line[i, 3 + r] = direction[r]
        for j in ti.static(range(K + 1)):
            R = ti.Matrix([[frame[j, 3 * r + c] for c in range(3)] for r in range(3)])
            t = ti.Vector([frame[j, 9 + r] for r in range(3)])
            for s in range(seg_start[j], seg_start[j + 1]):
                centre = R @ ti.Vector([sph[s, 0], sph[s, 1], sph[s, 2]]) + t
                lever = ti.Vector([0.0] * K)
                grow = 0.0
                for i in ti.static(range(j)):
                    point = ti.Vector([axis_line[i, r] for r in range(3)])
                    direction = ti.Vector([axis_line[i, 3 + r] for r in range(3)])
                    lever[i] = axis_lever(centre, point, direction)
                    grow += lever[i] * widths[i] * size * 0.5
                reach = grow
                if size > 1:  # a cell's test, each lever grown by the later joints' motion
                    for i in ti.static(range(j)):
                        later = lever[i]
                        for k in ti.static(range(i + 1, j)):
                            later += lever[k] * widths[k] * size * 0.5
                        reach += later * widths[i] * 0.5
                for r in ti.static(range(3)):
                    out[row, s, r] = centre[r]
                out[row, s, LIMIT] = sph[s, 3] + EPS + reach
                out[row, s, FULL] = sph[s, 3] - grow


def table_bytes(cells, spheres: int, sizes) -> int:
    """What ``row_table`` holds for blocks of each of ``sizes`` cells: one row per block of the
    grid joints after the first."""
    rows = sum(int(np.prod(-(-np.asarray(cells[1:]) // size))) for size in sizes)
    return rows * max(spheres, 1) * ROW_VALUES * 8


def row_table(
    widths: np.ndarray,
    cells: np.ndarray,
    size: int,
    steps: np.ndarray,
    axes: np.ndarray,
    seg_start: np.ndarray,
    sph: np.ndarray,
) -> np.ndarray:
    """(rows, spheres, ROW_VALUES) for blocks of ``size`` cells; ``steps``: that level's
    ``segment_table_kernel`` output."""
    K = len(cells)
    blocks = (-(-np.asarray(cells) // size)).astype(np.int32)
    out = np.zeros((int(np.prod(blocks[1:])), sph.shape[0], ROW_VALUES))  # (no spheres: one)
    row_table_kernel(K, widths, size, blocks, steps, axes, seg_start, sph, out)
    return out
