"""Greedy ascent of the field (the seed's equation (2)): the path the planner extracts."""

import numpy as np
import taichi as ti

from .state import FieldState


@ti.data_oriented
class Ascent:
    """The ascent kernel and its path buffer."""

    def __init__(self, state: FieldState) -> None:
        self.state = state
        self.index = ix = state.index
        self.max_path = ix.n_cells + 1
        self.path = ti.Vector.field(ix.K, ti.i32, shape=self.max_path)
        self._head = np.zeros(ix.K + 1, dtype=np.int32)

    def ascend_head(self, start_cell) -> tuple[int, np.ndarray]:
        """Greedy ascent (seed equation (2)) from a cell: its length and last cell."""
        start = np.asarray(start_cell, dtype=np.int32)
        self._ascend(self.state.src, start, self.max_path, self._head)
        return int(self._head[0]), self._head[1:].copy()

    def ascend(self, start_cell) -> np.ndarray:
        """The whole ascent path: (n, K) cell indices, starting at start_cell."""
        n, _ = self.ascend_head(start_cell)
        out = np.zeros((n, self.index.K), dtype=np.int32)
        self._copy_path(n, out)
        return out

    @ti.kernel
    def _ascend(
        self,
        src: ti.template(),
        start: ti.types.ndarray(),
        max_steps: ti.i32,
        out: ti.types.ndarray(),
    ):
        cur = ti.Vector([0] * self.index.K)
        for k in ti.static(range(self.index.K)):
            cur[k] = start[k] + 1
        self.path[0] = cur
        n = 1
        while n < max_steps:
            if self.state.is_target(cur):
                break
            nxt = self.state.steepest(src, cur, True)
            if (nxt == cur).all():
                break
            cur = nxt
            self.path[n] = cur
            n += 1
        out[0] = n
        for k in ti.static(range(self.index.K)):
            out[k + 1] = cur[k] - 1

    def chain_is_clear(self, start_cell) -> bool:
        """Whether the ascent from ``start_cell`` into free cells is also its ascent through
        any cell: no cell of it has an occupied neighbour with more activity than its step.
        A cell just occupied holds the activity that reached past it until the warm start's
        invalidation, so a clear ascent passes no cell the invalidation resets, and is the
        very ascent the invalidated field gives (only those cells' activity drops)."""
        start = np.asarray(start_cell, dtype=np.int32)
        return bool(self._chain_is_clear(self.state.src, start, self.max_path))

    @ti.kernel
    def _chain_is_clear(
        self, src: ti.template(), start: ti.types.ndarray(), max_steps: ti.i32
    ) -> ti.i32:
        cur = ti.Vector([0] * self.index.K)
        for k in ti.static(range(self.index.K)):
            cur[k] = start[k] + 1
        clear = 1
        n = 1
        while n < max_steps:
            if self.state.is_target(cur):
                break
            nxt = self.state.steepest(src, cur, True)
            if (self.state.steepest(src, cur, False) != nxt).any():
                clear = 0
                break
            if (nxt == cur).all():
                break
            cur = nxt
            n += 1
        return clear

    @ti.kernel
    def _copy_path(self, n: ti.i32, out: ti.types.ndarray()):
        for i in range(n):
            for k in ti.static(range(self.index.K)):
                out[i, k] = self.path[i][k] - 1
