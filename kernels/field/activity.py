"""The shunting activity field (docs/design.md, the model) in Taichi fields, dense or sparse.

``ActivityField`` joins the field's parts, one module each: the encoding and per-cell update
(``encoding``), the stencil step (``stencil``), the active-set schedule (``schedule``), the
warm start's invalidation (``invalidation``) and stale-share sampling (``sampling``), and the
ascent (``ascent``). This module holds the state they share and the field's public API.
"""

import numpy as np
import taichi as ti

from .. import runtime
from .ascent import Ascent
from .encoding import FAST_RANGE, CellUpdate
from .indexing import GridIndex, flat_cells
from .invalidation import Invalidation
from .sampling import StaleSampling
from .schedule import ActiveSet
from .stencil import Stencil


@ti.data_oriented
class ActivityField(GridIndex, CellUpdate, Stencil, ActiveSet, Invalidation, StaleSampling, Ascent):
    def __init__(self, cells, layout: str = "sparse", block: int = 4, schedule: str | None = None):
        """``schedule`` is how the step spreads its blocks: "host" (a few workers per core over
        runs of the work list, the flag passes on one thread) or "device" (a worker per block,
        every pass parallel: what a GPU needs). None: by the arch Taichi started on. Both
        compute the same field (tested on the CPU, where "device" also runs in parallel)."""
        if layout not in ("sparse", "dense"):
            raise ValueError("layout must be 'sparse' or 'dense'")
        if layout == "sparse" and runtime.started() not in (None, *runtime.SPARSE_ARCHS):
            raise ValueError(
                f"the sparse layout needs pointer SNodes, which Taichi has on "
                f"{', '.join(runtime.SPARSE_ARCHS)} but not {runtime.started()}; "
                f"use the dense layout"
            )
        if schedule is None:
            schedule = "host" if runtime.on_host() else "device"
        if schedule not in ("host", "device"):
            raise ValueError("schedule must be 'host' or 'device'")
        self.schedule = schedule
        self.layout = layout
        with runtime.OwnTree() as self.tree:  # freed by destroy(), see runtime.OwnTree
            self._allocate_index(cells, block)
            self._allocate_buffers()
            on_host = schedule == "host"
            self._allocate_stencil(on_host)
            self._allocate_schedule(on_host)
            self._allocate_model()
            self.occ = ti.field(ti.u8, shape=self.padded)  # 1: occupied cell
            self.target = ti.Vector.field(self.K, ti.i32, shape=())
            self.has_target = ti.field(ti.i32, shape=())
            self._allocate_ascent()
            self._allocate_invalidation()
            self._allocate_sampling()
        self._fill_index()
        self.current = 0  # which buffer holds the state

    def destroy(self) -> None:
        """Free the field's memory and its SNode tree; the field is unusable afterwards."""
        self.tree.destroy()

    def _allocate_buffers(self) -> None:
        """The state before and after an iteration."""
        axes = ti.axes(*range(self.K))
        self.buffers = []
        self.block_snodes = []
        for _ in range(2):
            f = ti.field(ti.f64)
            if self.layout == "sparse":
                # Taichi 1.7.4 (CPU) skips cells in struct-fors over pointer arrays of some
                # non-power-of-two sizes (3 or 5 blocks per axis); powers of two are safe.
                # Blocks past nb are never activated.
                shape = tuple(1 << max(1, (n - 1).bit_length()) for n in self.nb)
                blk = ti.root.pointer(axes, shape)
                blk.dense(axes, self.block).place(f)
                self.block_snodes.append(blk)
            else:
                ti.root.dense(axes, self.padded).place(f)
            self.buffers.append(f)

    def configure(
        self, widths_unit, a, b, c, E, floor, quiet: float = 1e-9, fast_range: float = FAST_RANGE
    ) -> None:
        """Weights 1/|d_ij| from the cell widths in the weight unit (degrees by default).
        ``fast_range`` <= FAST_RANGE; 0 sends every block with a spread down the exact path.
        New parameters (the floor is the encoding itself) restart the field from zero."""
        if not 0.0 <= fast_range <= FAST_RANGE:
            raise ValueError(f"fast_range must be in [0, {FAST_RANGE}]")
        w = np.asarray(widths_unit, dtype=float)
        weights = [1.0 / float(np.linalg.norm(np.array(o) * w)) for o in self.offsets]
        self.weights.from_numpy(np.array(weights))
        moving = [[k for k in range(self.K) if m >> k & 1] for m in range(2**self.K)]
        self.axis_set_weights.from_numpy(
            np.array([1.0 / float(np.linalg.norm(w[ax])) if ax else 0.0 for ax in moving])
        )
        self.model.from_numpy(np.array([a, b, c, E, floor, quiet, fast_range], dtype=float))
        self._every_block = quiet < 0
        self._rng = np.random.default_rng(0)  # the stale-share draws repeat planner by planner
        self.reset()

    def set_target(self, cell) -> None:
        if cell is None:
            self.has_target[None] = 0
        else:
            self.target[None] = [int(v) + 1 for v in cell]
            self.has_target[None] = 1
            self._reach_target()
        self.touch_all()

    def set_occupancy(self, occupied: np.ndarray) -> None:
        padded = np.zeros(self.padded, dtype=np.uint8)
        padded[tuple(slice(1, c + 1) for c in self.cells)] = occupied.astype(np.uint8)
        self.occ.from_numpy(padded)
        self.touch_all()

    def set_cells(self, flat: np.ndarray, value: int) -> None:
        """Mark flat cell indices occupied (1) or free (0)."""
        if flat.size:
            flat = flat_cells(flat)
            self._mark_cells(self.occ, flat, value)
            self._touch_cells(flat)

    def reset(self) -> None:
        """Cold start: x = 0 everywhere."""
        for i, f in enumerate(self.buffers):
            if self.layout == "sparse":
                self.block_snodes[i].deactivate_all()
            else:
                f.fill(0.0)
        # With the active set off (quiet < 0) a dense field computes every block, so every
        # cell follows the equation, obstacles' negative activity included (the NumPy test).
        self.live.fill(1 if self._every_block else 0)
        for i in range(2):  # lin is read only where its block has a ref, and written with it
            self.refs[i].fill(-1e300)
            self.narrows[i].fill(1)
        self.current = 0
        # Only the target's neighbourhood can change: cells without positive activity next to
        # them stay at 0 (obstacle cells keep 0 instead of going negative in blocks the wave
        # has not reached; [x]+ and paths are the same).
        self.pend.fill(0)
        self.wanted.fill(0)
        if self.has_target[None]:
            self._reach_target()

    @property
    def src(self):
        return self.buffers[self.current]

    def step(self, mu: float) -> float:
        """One Jacobi iteration; returns the largest change of any cell over the last two
        iterations (log units; 1e30 where a cell changed sign)."""
        c, d = self.current, 1 - self.current
        if self._every_block:
            self.touch_all()
        self._schedule(self.buffers[c])
        delta = self._step(
            self.buffers[c],
            self.buffers[d],
            self.lins[c],
            self.lins[d],
            self.refs[c],
            self.refs[d],
            self.narrows[c],
            self.narrows[d],
            mu,
        )
        self.current = 1 - self.current
        return float(delta)

    def encoded_slice(self, first_index: int) -> np.ndarray:
        """The encoded state on the plane first joint = cell ``first_index``: a view without
        copying the whole field out of Taichi (which takes tens of ms at 64^3)."""
        out = np.zeros(self.cells[1:], dtype=np.float64)
        self._copy_slice(self.src, int(first_index), out)
        return out

    @ti.kernel
    def _copy_slice(self, src: ti.template(), i: ti.i32, out: ti.types.ndarray()):
        for J in ti.grouped(ti.ndrange(*self.cells[1:])):
            I = ti.Vector([i + 1] + [0] * (self.K - 1))
            for k in ti.static(range(self.K - 1)):
                I[k + 1] = J[k] + 1
            out[J] = src[I]

    def encoded(self) -> np.ndarray:
        """The encoded state s of every cell (shape cells), for tests and views."""
        full = self.src.to_numpy()
        return full[tuple(slice(1, c + 1) for c in self.cells)]
