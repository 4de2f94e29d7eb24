"""The joint-space grid: one neuron per cell (docs/design.md, the model)."""

from __future__ import annotations

import math
import os
from dataclasses import dataclass

import numpy as np

DEFAULT_CELLS = 64  # per grid joint: the seed's 64^3
# An upper bound of what a planner holds per cell: the field's buffers and bookkeeping, the
# occupancy and the rasterizer's levels (docs/performance.md, memory).
BYTES_PER_CELL = 128


def unique_cells(flat: np.ndarray) -> np.ndarray:
    """The distinct flat cell indices of ``flat``, sorted: ``np.unique`` by sorting, since
    NumPy 2 finds the distinct values of an integer array by hashing, which is several times
    slower on a change's cells (docs/performance.md, sets of cells)."""
    s = np.sort(np.asarray(flat).ravel())
    return s[np.concatenate(([True], s[1:] != s[:-1]))] if s.size else s


class OutOfRangeError(ValueError):
    """A configuration lies outside the grid's joint ranges."""


class GridTooLarge(ValueError):
    """A grid this machine cannot hold: the message says its size, the room there is, and
    what to change."""


def available_memory() -> int:
    """Bytes this machine can still give (Linux's MemAvailable; all of memory elsewhere)."""
    try:
        with open("/proc/meminfo") as f:
            for line in f:
                if line.startswith("MemAvailable:"):
                    return int(line.split()[1]) * 1024
    except OSError:
        pass
    return os.sysconf("SC_PAGE_SIZE") * os.sysconf("SC_PHYS_PAGES")


def check_fits(cells: tuple[int, ...], available: int | None = None, fixed: int = 0) -> None:
    """GridTooLarge unless a planner on this grid fits in the memory available; ``fixed``:
    what it holds besides its cells (the rasterizer's tables of the arm)."""
    available = available_memory() if available is None else available
    n = math.prod(cells)
    if n * BYTES_PER_CELL + fixed <= available:
        return
    room = max(available - fixed, 0) // BYTES_PER_CELL
    per_joint = int(room ** (1 / len(cells)))
    raise GridTooLarge(
        f"a grid of {' x '.join(map(str, cells))} cells ({n:.3g} cells, about "
        f"{_bytes(n * BYTES_PER_CELL + fixed)}) does not fit in the {_bytes(available)} this "
        f"machine has available, room for about {room:.3g} cells ({per_joint} per joint for "
        f"{len(cells)} joints): put fewer joints in 'grid_joints' (the others are carried "
        "along the path) or fewer 'cells'"
    )


def _bytes(n: float) -> str:
    for unit in ("B", "KiB", "MiB", "GiB", "TiB", "PiB"):
        if n < 1024 or unit == "PiB":
            return f"{n:.3g} {unit}"
        n /= 1024
    raise AssertionError("unreachable")


@dataclass(frozen=True)
class Grid:
    lower: np.ndarray  # radians, (K,)
    upper: np.ndarray
    cells: tuple[int, ...]

    def __post_init__(self):
        lower = np.asarray(self.lower, dtype=float)
        upper = np.asarray(self.upper, dtype=float)
        if lower.shape != upper.shape or lower.shape != (len(self.cells),):
            raise ValueError("lower, upper and cells must have one entry per joint")
        if not np.all(upper > lower):
            raise ValueError("every joint range must have upper > lower")
        if any(int(g) < 2 for g in self.cells):
            raise ValueError("every joint needs at least 2 cells")
        object.__setattr__(self, "lower", lower)
        object.__setattr__(self, "upper", upper)
        object.__setattr__(self, "cells", tuple(int(g) for g in self.cells))

    @property
    def dof(self) -> int:
        return len(self.cells)

    @property
    def widths(self) -> np.ndarray:
        return (self.upper - self.lower) / np.array(self.cells)

    @property
    def size(self) -> int:
        return int(np.prod(self.cells))

    def centre(self, index) -> np.ndarray:
        return self.lower + (np.asarray(index, dtype=float) + 0.5) * self.widths

    def centres(self) -> np.ndarray:
        """(*cells, K) centres of every cell, C order."""
        axes = [
            self.lower[k] + (np.arange(g) + 0.5) * self.widths[k] for k, g in enumerate(self.cells)
        ]
        return np.stack(np.meshgrid(*axes, indexing="ij"), axis=-1)

    def contains(self, q) -> bool:
        q = np.asarray(q, dtype=float)
        return bool(np.all(q >= self.lower) and np.all(q <= self.upper))

    def cell_of(self, q) -> tuple[int, ...]:
        q = np.asarray(q, dtype=float)
        if q.shape != (self.dof,) or not np.all(np.isfinite(q)):
            raise OutOfRangeError(f"expected {self.dof} finite joint values, got {q.tolist()}")
        if not self.contains(q):
            raise OutOfRangeError(
                f"configuration {np.round(q, 4).tolist()} rad is outside the joint ranges "
                f"{np.round(self.lower, 4).tolist()} .. {np.round(self.upper, 4).tolist()}"
            )
        idx = np.floor((q - self.lower) / self.widths).astype(int)
        return tuple(int(v) for v in np.minimum(idx, np.array(self.cells) - 1))

    def flat(self, index) -> int:
        return int(np.ravel_multi_index(tuple(index), self.cells))

    def unflat(self, flat: int) -> tuple[int, ...]:
        return tuple(int(v) for v in np.unravel_index(flat, self.cells))

    @classmethod
    def for_chain(cls, chain, cells: int | tuple[int, ...] = DEFAULT_CELLS) -> Grid:
        """The grid over a chain's planned joint limits (the URDF's)."""
        shape = (cells,) * chain.dof if isinstance(cells, int) else tuple(cells)
        return cls(chain.lower.copy(), chain.upper.copy(), shape)
