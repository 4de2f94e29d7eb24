"""How much of the field a change would invalidate, estimated from sampled ascent chains in a
fraction of the invalidation's cost, so a change that would wipe most of the field can restart
cold without paying for the invalidation first.
"""

import math

import numpy as np
import taichi as ti

from .indexing import flat_cells
from .invalidation import Invalidation
from .state import FieldState


@ti.data_oriented
class StaleSampling:
    """The stale-share predictor: ascent chains of random reached cells, checked against the
    invalidation's stale marks."""

    def __init__(self, state: FieldState, invalidation: Invalidation, worker_stride: int) -> None:
        """``worker_stride``: the stencil's, which spreads a short list over the CPU's threads."""
        self.state = state
        self.index = state.index
        self.invalidation = invalidation
        self.worker_stride = worker_stride
        self.sampled_reached = ti.field(ti.i32, shape=())
        self.last_reached_share = 0.0  # of the grid, at the last predict_stale_share
        self.reseed()

    def reseed(self) -> None:
        """Restart the draws: they repeat planner by planner."""
        self.rng = np.random.default_rng(0)

    def predict_stale_share(
        self,
        roots: np.ndarray,
        samples: int = 1024,
        decide_at: float | None = None,
        batch: int = 128,
    ) -> float:
        """The share of the cells the field has reached (positive activity) that
        ``invalidate(roots)`` would reset, estimated from the ascent chains of up to
        ``samples`` reached random cells (binomial error ~1.5% at 1024), in a fraction of the
        invalidation's cost: a change that would wipe most of the field can restart cold
        without paying for the invalidation first. Reached, not the grid: a young field that
        covers a fifth of the grid loses its lead over a cold wave at a fifth of the share
        (measured). ``last_reached_share`` keeps the share of the grid reached. With
        ``decide_at`` (the share a decision turns on) cells are drawn ``batch`` at a time
        until the estimate lies more than 2.5 standard errors from it: most changes stale
        ~0% or far more, and settle in one batch. Unreached draws cost no chain, so up to
        16 x ``samples`` are drawn to find ``samples`` reached ones, each round drawing what
        should reach another batch."""
        self.last_reached_share = 0.0
        if roots.size == 0:
            return 0.0
        roots = flat_cells(roots)
        self.state.mark_cells(self.invalidation.stale, roots, 1)
        hits = reached = drawn = 0
        while reached < samples and drawn < 16 * samples:
            n = batch if decide_at is not None else samples
            if drawn:  # as many draws as should reach another batch (or all samples)
                n = min(16 * samples - drawn, math.ceil(n * drawn / max(reached, drawn / 16)))
            draws = [self.rng.integers(0, c, n) for c in self.index.cells]
            starts = np.stack(draws, axis=1).astype(np.int32)
            # the stride spreads a short list over the CPU's threads (the stencil's stride)
            stride = self.worker_stride if n < 1024 else 1
            hits += int(self._sample_stale(self.state.src, starts, self.index.n_cells + 1, stride))
            reached += int(self.sampled_reached[None])
            drawn += n
            if reached == 0:
                continue
            share = hits / reached
            error = math.sqrt(max(share * (1.0 - share), 1.0 / reached) / reached)
            if decide_at is not None and abs(share - decide_at) > 2.5 * error:
                break
        self.state.mark_cells(self.invalidation.stale, roots, 0)
        self.last_reached_share = reached / drawn
        return hits / reached if reached else 0.0

    @ti.kernel
    def _sample_stale(
        self, src: ti.template(), starts: ti.types.ndarray(), max_steps: ti.i32, stride: ti.i32
    ) -> ti.i32:
        """How many of the start cells have a stale cell on their ascent chain, the chain
        the invalidation follows (argmax of positive activity); how many have
        positive activity into ``sampled_reached``."""
        hits = 0
        self.sampled_reached[None] = 0
        for g in range(starts.shape[0] * stride):  # a chain per CPU task
            if g % stride != 0:
                continue
            s = g // stride
            cur = ti.Vector([0] * self.index.K)
            for k in ti.static(range(self.index.K)):
                cur[k] = starts[s, k] + 1
            stale = 0
            steps = 0
            if src[cur] > 0:
                self.sampled_reached[None] += 1
            else:
                steps = max_steps  # unreached: no chain, not counted
            while steps < max_steps:
                if self.invalidation.stale[cur] != 0:
                    stale = 1
                    break
                nxt = self.state.steepest(src, cur, False)
                if (nxt == cur).all():
                    break
                cur = nxt
                steps += 1
            hits += stale
        return hits
