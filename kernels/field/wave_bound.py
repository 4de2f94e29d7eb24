"""Which blocks a cold wave needs before it reaches the start: a bound per block, on the host.

Activity moves one cell (Chebyshev) per iteration, so a cell y can pass the goal's wave on to
the start no sooner than cheb(goal, y) + cheb(y, start) iterations after a cold start. Until
the wave's age reaches that sum for a block, the block can only matter through a detour; a
cold plan whose path runs near the straight line then computes a thin region around it, not
the whole ball the wave would fill. Blocks whose sum is within ``slack`` of the ends' own
distance are admitted at once (the straight path's neighbourhood computes as without a bound).

A warm refill after an invalidation grows from every reached cell next to the stale ones, so
only the start's side of the sum is known: a block farther from the start than the refill's
age cannot have changed the start's path yet (``refill_bounds``).
"""

import numpy as np


def cheb_to_blocks(points: np.ndarray, nb: tuple[int, ...], block: int) -> np.ndarray:
    """min over ``points`` (N, K padded cell coordinates) of each block's Chebyshev distance
    in cells (0 for the block holding a point): shape ``nb``."""
    grids = np.meshgrid(*[np.arange(n) for n in nb], indexing="ij")
    lo = np.stack([g.ravel() * block for g in grids], axis=1)  # (n_blocks, K)
    hi = lo + block - 1
    best = np.full(lo.shape[0], np.iinfo(np.int32).max, dtype=np.int64)
    for chunk in np.array_split(points, max(1, len(points) // 256)):
        gap = np.maximum(lo[None] - chunk[:, None], chunk[:, None] - hi[None]).clip(0)
        best = np.minimum(best, gap.max(axis=2).min(axis=0))
    return best.reshape(nb)


def focal_bounds(
    targets: np.ndarray, start: np.ndarray, nb: tuple[int, ...], block: int, slack: int
) -> np.ndarray:
    """Per block, the wave age from which it is computed: 0 where the goal-to-start distance
    through it is within ``slack`` of the ends' own, else that distance (int32, shape nb).
    ``targets`` (N, K) and ``start`` (K,) in padded cell coordinates."""
    through = cheb_to_blocks(targets, nb, block) + cheb_to_blocks(start[None], nb, block)
    direct = int(np.abs(targets - start[None]).max(axis=1).min())
    return np.where(through <= direct + slack, 0, through).astype(np.int32)


def refill_bounds(
    start: np.ndarray, nb: tuple[int, ...], block: int, reach: int, slack: int
) -> np.ndarray:
    """Per block, the refill age from which it is computed: 0 within ``reach + slack`` cells
    of ``start`` (its distance to the nearest reached cell, and a slack), else its distance
    from the start (int32, shape nb; ``start`` in padded cell coordinates)."""
    away = cheb_to_blocks(start[None], nb, block)
    return np.where(away <= reach + slack, 0, away).astype(np.int32)
