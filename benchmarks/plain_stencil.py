"""The hardware ceiling for the field's iteration: the shunting update as written, in plain
floats on a dense grid, with nothing that keeps activity from underflowing. It is no planner
(design.md: float32 underflows after ~30-40 cells, float64 after ~150-250); it shows how fast
any encoding of this equation could be on this machine."""

from collections.abc import Callable
from dataclasses import dataclass

import numpy as np
import taichi as ti

from neuroplan.kernels.field import neighbour_offsets


@dataclass
class PlainStepper:
    run: Callable[[], None]  # one iteration, waited for (the caller times it)
    result: Callable[[], np.ndarray]  # the n^3 grid it computed (the test against NumPy)


def _start_grid(n: int) -> np.ndarray:
    """Activity in [0.1, 1] (no denormals), 0 outside the grid."""
    x = np.zeros((n + 2,) * 3)
    x[1 : n + 1, 1 : n + 1, 1 : n + 1] = np.random.default_rng(0).uniform(0.1, 1.0, (n,) * 3)
    return x


def _weights(widths_unit) -> tuple[list, list[float]]:
    offsets = neighbour_offsets(3)
    return offsets, [1.0 / float(np.linalg.norm(np.array(o) * widths_unit)) for o in offsets]


def plain_stepper(n: int, widths_unit, dtype=ti.f64) -> PlainStepper:
    """One iteration of the plain-float update on an n^3 grid, a scalar loop over the cells."""
    offsets, weights = _weights(widths_unit)
    np_dtype = np.float64 if dtype == ti.f64 else np.float32
    src = ti.field(dtype, shape=(n + 2,) * 3)
    dst = ti.field(dtype, shape=(n + 2,) * 3)
    w = ti.field(dtype, shape=len(offsets))
    w.from_numpy(np.array(weights, dtype=np_dtype))
    src.from_numpy(_start_grid(n).astype(np_dtype))

    @ti.kernel
    def step(mu: ti.f64):
        for I in ti.grouped(ti.ndrange((1, n + 1), (1, n + 1), (1, n + 1))):
            acc = ti.cast(0.0, dtype)
            for j in ti.static(range(len(offsets))):
                acc += w[j] * ti.max(src[I + ti.Vector(offsets[j])], 0)
            x = src[I]
            dst[I] = ti.math.clamp(x + ti.cast(mu, dtype) * (-10 * x + (1 - x) * acc), -1, 1)

    def run() -> None:
        step(0.03)
        ti.sync()

    run()  # compile
    return PlainStepper(run, lambda: dst.to_numpy()[1 : n + 1, 1 : n + 1, 1 : n + 1])


def plain_lane_stepper(n: int, widths_unit, lanes: int = 8) -> PlainStepper:
    """The same plain-float update with the grid cut into ``lanes`` slabs along the first axis,
    slab l in vector lane l: every neighbour read is then one read of a vector, which Taichi's
    CPU code does 1.7-3.5x faster than the scalar loop above (bench_field, five runs). Each
    slab has a halo plane on both sides, refreshed from the neighbouring slabs every iteration
    (timed with it). This is what vectorizing the field's update on a CPU would take: every
    array of the field in this lane-major layout."""
    if n % lanes:
        raise ValueError(f"{n} cells do not split into {lanes} slabs")
    S = n // lanes
    offsets, weights = _weights(widths_unit)
    src = ti.Vector.field(lanes, ti.f64, shape=(S + 2, n + 2, n + 2))
    dst = ti.Vector.field(lanes, ti.f64, shape=(S + 2, n + 2, n + 2))
    grid = _start_grid(n)[1 : n + 1]  # slab l: cells l*S .. (l+1)*S - 1 of the first axis
    lanes_init = np.zeros((S + 2, n + 2, n + 2, lanes))
    lanes_init[1 : S + 1] = np.stack(np.split(grid, lanes), axis=-1)
    src.from_numpy(lanes_init)

    @ti.kernel
    def halo():
        for j, k in ti.ndrange(n + 2, n + 2):
            lo, hi = src[S, j, k], src[1, j, k]
            for lane in ti.static(range(1, lanes)):
                src[0, j, k][lane] = lo[lane - 1]
                src[S + 1, j, k][lane - 1] = hi[lane]
            src[0, j, k][0] = 0.0
            src[S + 1, j, k][lanes - 1] = 0.0

    @ti.kernel
    def step(mu: ti.f64):
        for i, j in ti.ndrange((1, S + 1), (1, n + 1)):
            for k in range(1, n + 1):
                acc = ti.Vector([0.0] * lanes, dt=ti.f64)
                for q in ti.static(range(len(offsets))):
                    o = ti.static(offsets[q])
                    acc += ti.static(weights[q]) * ti.max(src[i + o[0], j + o[1], k + o[2]], 0)
                x = src[i, j, k]
                dst[i, j, k] = ti.math.clamp(x + mu * (-10 * x + (1 - x) * acc), -1, 1)

    def run() -> None:
        halo()
        step(0.03)
        ti.sync()

    def result() -> np.ndarray:
        out = dst.to_numpy()[1 : S + 1, 1 : n + 1, 1 : n + 1]  # (S, n, n, lanes)
        return np.concatenate([out[..., lane] for lane in range(lanes)], axis=0)

    run()  # compile
    return PlainStepper(run, result)


def check_against_numpy() -> None:
    """Both ceilings must compute the update NumPy does, or their timings mean nothing: run
    before timing them (``bench_field``), on a small grid."""
    import numpy as np

    from tests.support.reference_field import numpy_step

    n, widths = 16, np.array([5.0, 3.906, 3.281])
    target = (0, 0, 0)  # the plain update has no target bias: that cell is left out
    inner = _start_grid(n)[1 : n + 1, 1 : n + 1, 1 : n + 1]
    want = numpy_step(inner, np.zeros((n,) * 3, bool), target, widths, 0.03)
    for stepper in (plain_stepper(n, widths), plain_lane_stepper(n, widths)):
        got = stepper.result()
        got[target] = want[target]
        np.testing.assert_allclose(got, want, rtol=1e-13, atol=0)
