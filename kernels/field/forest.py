"""The ascent forest of a field that has stopped changing, in depth-first order.

A warm start's invalidation resets the cells whose ascent chain runs through a newly occupied
cell: the subtrees of those cells in the forest where each cell points at its steepest
neighbour (``FieldState.steepest``, through any cell). Walking the subtrees costs a read of 26
neighbours for each stale cell, on one thread (``Invalidation``). Once the field has converged
and stands still until the next change, the forest is numbered once in depth-first preorder:
each subtree is then one run of numbers, so the next change's stale cells are the runs of its
roots, counted exactly and reset without a walk. Any change of the activity makes the numbering
stale (``FieldState.version``); a field that is still moving uses the walk.
"""

import numpy as np
import taichi as ti

from .state import FieldState


@ti.data_oriented
class AscentForest:
    """The preorder numbering and the subtree sizes, and the cells in that order, over the
    parent pointers the invalidation keeps (``Invalidation.parent``)."""

    def __init__(self, state: FieldState, parent, stack) -> None:
        """``parent``: each padded cell's ascent step (flat), computed before ``build``;
        ``stack``: scratch of one int per padded cell."""
        self.state = state
        self.index = ix = state.index
        self.parent, self.stack = parent, stack
        n = int(np.prod(ix.padded))
        self.number = ti.field(ti.i32, shape=n)  # preorder number of each flat cell, or -1
        self.size = ti.field(ti.i32, shape=n)  # cells in its subtree, itself included
        self.order = ti.field(ti.i32, shape=n)  # the flat cell of each preorder number
        self.child_start = ti.field(ti.i32, shape=n + 1)  # children of f: [start[f], start[f+1])
        self.children = ti.field(ti.i32, shape=n)
        self.cells = 0  # cells in the forest: those with positive activity
        self.built_for = -1  # the state version numbered
        # the last ``stale`` answer, by version and roots: the decision asks, then resets
        self._last: tuple[int, bytes, tuple[np.ndarray, np.ndarray]] | None = None

    @property
    def current(self) -> bool:
        return self.built_for == self.state.version

    def build(self) -> None:
        """Number the forest of the activity as it is now, its parents already computed."""
        self.cells = int(self._number(self.state.src))
        self.built_for = self.state.version

    @ti.func
    def _in_forest(self, src: ti.template(), f):
        I = self.index.unravel(f, self.index.padded)
        inside = False
        if self.index.interior(I):  # Taichi's `and` evaluates both sides: I may be outside
            inside = src[I] > 0
        return inside

    @ti.kernel
    def _number(self, src: ti.template()) -> ti.i32:
        """Children lists from the parent pointers (a counting sort), then a depth-first walk
        from every peak with an explicit stack, then the subtree sizes in reverse preorder.
        One thread: each pass is a sweep of the cells."""
        n = self.number.shape[0]
        t = 0
        for _ in range(1):
            for f in range(n + 1):
                self.child_start[f] = 0
            for f in range(n):
                self.number[f] = -1
                self.size[f] = 0
                p = self.parent[self.index.unravel(f, self.index.padded)]
                if self._in_forest(src, f) and p != f:
                    self.child_start[p + 1] += 1
            for f in range(n):
                self.child_start[f + 1] += self.child_start[f]
            for f in range(n):  # size is the fill cursor here, zeroed again below
                p = self.parent[self.index.unravel(f, self.index.padded)]
                if self._in_forest(src, f) and p != f:
                    self.children[self.child_start[p] + self.size[p]] = f
                    self.size[p] += 1
            for f in range(n):
                self.size[f] = 0
            for f in range(n):
                p = self.parent[self.index.unravel(f, self.index.padded)]
                if self._in_forest(src, f) and p == f:  # a peak
                    top = 1
                    self.stack[0] = f
                    while top > 0:
                        top -= 1
                        v = self.stack[top]
                        self.number[v] = t
                        self.order[t] = v
                        t += 1
                        for c in range(self.child_start[v], self.child_start[v + 1]):
                            self.stack[top] = self.children[c]
                            top += 1
            for k in range(t):
                v = self.order[t - 1 - k]
                self.size[v] += 1
                p = self.parent[self.index.unravel(v, self.index.padded)]
                if p != v:
                    self.size[p] += self.size[v]
        return t

    def stale(self, roots: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
        """What ``Invalidation.invalidate(roots)`` resets: the preorder numbers of the roots'
        subtrees, and the roots outside the forest (flat padded cells, no activity). A root
        listed twice is one (its run is dropped as nested)."""
        key = np.ascontiguousarray(roots, dtype=np.int64).tobytes()
        if self._last is not None and self._last[:2] == (self.state.version, key):
            return self._last[2]
        flat = np.frombuffer(key, dtype=np.int64)
        padded, number, size = (np.empty(flat.size, dtype=np.int32) for _ in range(3))
        self._gather(flat, padded, number, size)
        inside = number >= 0
        starts, ends = number[inside], number[inside] + size[inside]
        order = np.argsort(starts, kind="stable")
        starts, ends = starts[order], ends[order]
        # subtrees are nested or apart: a run that starts inside an earlier one adds nothing
        keep = np.ones(starts.size, dtype=bool)
        if starts.size:
            keep[1:] = starts[1:] >= np.maximum.accumulate(ends)[:-1]
        starts, lengths = starts[keep], (ends - starts)[keep]
        offsets = np.repeat(starts - np.cumsum(np.r_[0, lengths[:-1]]), lengths)
        numbers = (offsets + np.arange(offsets.size)).astype(np.int32)
        outside = np.sort(padded[~inside])
        if outside.size:
            outside = outside[np.r_[True, outside[1:] != outside[:-1]]]
        answer = numbers, outside
        self._last = (self.state.version, key, answer)
        return answer

    @ti.kernel
    def _gather(
        self,
        flat: ti.types.ndarray(),
        padded: ti.types.ndarray(),
        number: ti.types.ndarray(),
        size: ti.types.ndarray(),
    ):
        """Each grid cell's flat padded index, preorder number and subtree size."""
        for i in range(flat.shape[0]):
            f = self.index.ravel(self.index.cell_index(flat[i]), self.index.padded)
            padded[i] = f
            number[i] = self.number[f]
            size[i] = self.size[f]
