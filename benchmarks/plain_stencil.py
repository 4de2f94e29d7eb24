"""The hardware ceiling for the field's iteration: the shunting update as written, in plain
floats on a dense grid, with nothing that keeps activity from underflowing. It is no planner
(design.md: float32 underflows after ~30-40 cells, float64 after ~150-250); it shows how fast
any encoding of this equation could be on this machine."""

import itertools

import numpy as np
import taichi as ti


def plain_stepper(n: int, widths_unit, dtype=ti.f64):
    """A function that runs one iteration of the plain-float update on an n^3 grid and waits
    for it (timed by the caller, interleaved with the contenders it bounds)."""
    offsets = [o for o in itertools.product((-1, 0, 1), repeat=3) if any(o)]
    weights = [1.0 / float(np.linalg.norm(np.array(o) * widths_unit)) for o in offsets]
    np_dtype = np.float64 if dtype == ti.f64 else np.float32
    src = ti.field(dtype, shape=(n + 2,) * 3)
    dst = ti.field(dtype, shape=(n + 2,) * 3)
    w = ti.field(dtype, shape=len(offsets))
    w.from_numpy(np.array(weights, dtype=np_dtype))
    rng = np.random.default_rng(0)
    src.from_numpy(rng.uniform(0.1, 1.0, (n + 2,) * 3).astype(np_dtype))  # no denormals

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
    return run
