"""The hardware ceiling for the field's iteration: the shunting update as written, in plain
floats on a dense grid, with nothing that keeps activity from underflowing. It is no planner
(design.md: float32 underflows after ~30-40 cells, float64 after ~150-250); it shows how fast
any encoding of this equation could be on this machine."""

import itertools
import time

import numpy as np
import taichi as ti


def plain_iteration_ms(n: int, widths_unit, dtype=ti.f64, repeats: int = 7) -> float:
    offsets = [o for o in itertools.product((-1, 0, 1), repeat=3) if any(o)]
    weights = [1.0 / float(np.linalg.norm(np.array(o) * widths_unit)) for o in offsets]
    src = ti.field(dtype, shape=(n + 2,) * 3)
    dst = ti.field(dtype, shape=(n + 2,) * 3)
    w = ti.field(dtype, shape=len(offsets))
    w.from_numpy(np.array(weights, dtype=np.float64 if dtype == ti.f64 else np.float32))
    rng = np.random.default_rng(0)
    state = rng.uniform(0.1, 1.0, (n + 2,) * 3)  # normal floats: no denormal slow-down
    src.from_numpy(state.astype(np.float64 if dtype == ti.f64 else np.float32))

    @ti.kernel
    def step(mu: ti.f64):
        for I in ti.grouped(ti.ndrange((1, n + 1), (1, n + 1), (1, n + 1))):
            acc = ti.cast(0.0, dtype)
            for j in ti.static(range(len(offsets))):
                acc += w[j] * ti.max(src[I + ti.Vector(offsets[j])], 0)
            x = src[I]
            dst[I] = ti.math.clamp(x + ti.cast(mu, dtype) * (-10 * x + (1 - x) * acc), -1, 1)

    step(0.03)
    ti.sync()
    times = []
    for _ in range(repeats):
        t0 = time.perf_counter()
        step(0.03)
        ti.sync()
        times.append(time.perf_counter() - t0)
    return float(np.median(times)) * 1e3
