"""Plain NumPy implementation of the shunting update (docs/design.md, the model), the kernels'
oracle."""

import itertools

import numpy as np


def numpy_step(x, occupied, target, widths_unit, mu, a=10.0, b=1.0, c=1.0, E=100.0):
    """``target``: one cell, or a list of cells (each gets the input E)."""
    K = x.ndim
    I = np.zeros_like(x)
    I[occupied] = -E
    for t in [target] if np.ndim(target[0]) == 0 else target:
        I[tuple(t)] = E
    pad = np.pad(np.maximum(x, 0), 1)
    total = np.zeros_like(x)
    for off in itertools.product((-1, 0, 1), repeat=K):
        if not any(off):
            continue
        w = 1.0 / np.linalg.norm(np.array(off) * widths_unit)
        sl = tuple(slice(1 + o, 1 + o + n) for o, n in zip(off, x.shape, strict=True))
        total += w * pad[sl]
    new = x + mu * (-a * x + (b - x) * (np.maximum(I, 0) + total) - (c + x) * np.maximum(-I, 0))
    return np.clip(new, -c, b)


def decode(s, floor):
    with np.errstate(under="ignore"):
        return np.where(s > 0, np.exp(np.where(s > 0, s, 0) + floor), s)
