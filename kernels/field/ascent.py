"""Greedy ascent of the field (the seed's equation (2)): the path the planner extracts."""

import numpy as np
import taichi as ti


class Ascent:
    """The ascent kernel and its path buffer (a mixin of ``ActivityField``)."""

    def _allocate_ascent(self) -> None:
        self.max_path = int(np.prod(self.cells)) + 1
        self.path = ti.Vector.field(self.K, ti.i32, shape=self.max_path)
        self._head = np.zeros(self.K + 1, dtype=np.int32)

    def ascend_head(self, start_cell) -> tuple[int, np.ndarray]:
        """Greedy ascent (seed equation (2)) from a cell: its length and last cell."""
        self._ascend(self.src, np.asarray(start_cell, dtype=np.int32), self.max_path, self._head)
        return int(self._head[0]), self._head[1:].copy()

    def ascend(self, start_cell) -> np.ndarray:
        """The whole ascent path: (n, K) cell indices, starting at start_cell."""
        n, _ = self.ascend_head(start_cell)
        out = np.zeros((n, self.K), dtype=np.int32)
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
        cur = ti.Vector([0] * self.K)
        for k in ti.static(range(self.K)):
            cur[k] = start[k] + 1
        self.path[0] = cur
        n = 1
        while n < max_steps:
            if self.has_target[None] == 1 and (cur == self.target[None]).all():
                break
            best = src[cur]
            nxt = cur
            for j in ti.static(range(len(self.offsets))):
                J = cur + ti.Vector(self.offsets[j])
                if self._interior(J) and self.occ[J] == 0:
                    v = src[J]
                    if v > best:
                        best = v
                        nxt = J
            if (nxt == cur).all():
                break
            cur = nxt
            self.path[n] = cur
            n += 1
        out[0] = n
        for k in ti.static(range(self.K)):
            out[k + 1] = cur[k] - 1

    @ti.kernel
    def _copy_path(self, n: ti.i32, out: ti.types.ndarray()):
        for i in range(n):
            for k in ti.static(range(self.K)):
                out[i, k] = self.path[i][k] - 1
