"""When the convergence phase may stop: once the path from the start stops changing.

The field keeps changing long after the path it yields is final (far from the path, activity
still climbs towards its fixed point), so waiting for ``converge_tol`` costs many times the
first valid path. Every change to the world or the goal starts a new epoch; within one, a path
that stayed the same for ``settle_iterations`` counts as converged.
"""

from __future__ import annotations

import numpy as np

SETTLE_EVERY = 5  # iterations between looks at the path while converging


class Settling:
    def __init__(self, settle_iterations: int):
        self.settle_iterations = settle_iterations
        self.epoch = 0
        self._settled_epoch = -1
        self._path: tuple | None = None  # (epoch, start cell, the path's cells)
        self._since = 0  # the iteration the path first looked like this

    def changed(self) -> None:
        """The world or the goal changed: whatever had settled is void."""
        self.epoch += 1

    @property
    def settled(self) -> bool:
        return self._settled_epoch == self.epoch

    def note(self, iteration: int, start_cell, cells: np.ndarray) -> None:
        if not self.settle_iterations:
            return
        key = (self.epoch, tuple(start_cell), cells.tobytes())
        if key != self._path:
            self._path, self._since = key, iteration
        elif iteration - self._since >= self.settle_iterations:
            self._settled_epoch = self.epoch
