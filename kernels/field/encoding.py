"""How a cell holds activity without underflow, and the update of cells that need no stencil.

Activity decays by ~0.06 per cell, so plain floats underflow after a few dozen cells (float32)
or a few hundred (float64). Each cell therefore stores one float64 ``s``:

* ``s > 0`` encodes positive activity in log form, ``x = exp(s + floor)``;
* ``s <= 0`` is the activity itself (only obstacle cells are ever negative; 0 is "no activity",
  which is also what an inactive sparse block reads as).

The encoding is monotone in x, so greedy ascent compares ``s`` directly. ``floor`` is chosen per
grid below the smallest positive activity any cell can reach: every update gives a cell at least
``mu*b*w*x_j`` of a positive neighbour j, so along any chain of N cells activity stays above
``x_target * (mu_min*b*w_min)^N`` (``log_floor``). The target and obstacle cells, whose activity
is O(1), update linearly (``linear``); blocks whose activity spans more than FAST_RANGE take the
exact log-domain update (``exact``); the rest go through the block-linear stencil. No value is
ever subnormal: every exp() or product whose result could be is skipped.
"""

import math

import numpy as np
import taichi as ti

from .state import PAR_A, PAR_B, PAR_C, PAR_E, PAR_FLOOR, FieldState

LOG_GUARD = -50.0  # exp() of anything below is < 2e-22: dropped instead of computed
# Log range the block-linear sums hold: products of two factors >= e^-300 stay normal floats.
# Blocks whose activity spans more are updated exactly (an exp per neighbour).
FAST_RANGE = 300.0


def log_floor(cells, widths_unit, a, b, E, mu_min) -> float:
    """A log-activity below anything reachable on this grid (module docstring)."""
    n = int(np.prod(cells))
    w_min = 1.0 / float(np.linalg.norm(widths_unit))
    hop = -math.log(mu_min * b * w_min) if mu_min * b * w_min < 1 else 1.0
    start = abs(math.log(min(b, mu_min * b * E))) + abs(math.log(b)) + 10.0
    return -(n + 2) * (hop + 1.0) - start


@ti.data_oriented
class CellUpdate:
    """The shunting update of one cell outside the stencil: the target and obstacle cells,
    and blocks whose activity spans more than the stencil's linear sums hold."""

    def __init__(self, state: FieldState) -> None:
        self.state = state
        self.index = state.index

    @ti.func
    def decode(self, s, floor):
        x = 0.0
        if s > 0:
            if s + floor > LOG_GUARD:
                x = ti.exp(s + floor)
        else:
            x = s
        return x

    @ti.func
    def linear(self, s0, S, mu, is_target, occupied):
        """The target and obstacle cells, whose activity is O(1): the update as written."""
        a, b, c = self.state.model[PAR_A], self.state.model[PAR_B], self.state.model[PAR_C]
        E, floor = self.state.model[PAR_E], self.state.model[PAR_FLOOR]
        x0 = self.decode(s0, floor)
        Ip = E if is_target else 0.0
        In = E if occupied else 0.0
        x1 = x0 + mu * (-a * x0 + (b - x0) * (Ip + S) - (c + x0) * In)
        x1 = ti.math.clamp(x1, -c, b)
        s1 = x1
        if x1 > 0:
            s1 = ti.log(x1) - floor
        return s1

    @ti.func
    def exact(self, src: ti.template(), I, s0, mu, is_target, occupied):
        """One cell in the pure log domain, an exp per neighbour: for blocks whose activity
        spans more than the linear sums can hold (mazes, where a thin wall separates corridors
        whose activities differ by e^-700 and more)."""
        a, b, floor = self.state.model[PAR_A], self.state.model[PAR_B], self.state.model[PAR_FLOOR]
        mx = -1e300
        for j in range(self.index.n_offsets):
            v = src[self.index.neighbour(I, j)]
            if v > 0:
                mx = ti.max(mx, v)
        found = mx > 0
        sigma = 0.0
        if found:
            acc = 0.0
            for j in range(self.index.n_offsets):
                v = src[self.index.neighbour(I, j)]
                if v > 0 and v - mx > -700.0:
                    acc += self.state.weights[j] * ti.exp(v - mx)
            sigma = mx + ti.log(acc)
        S = 0.0
        if found and sigma + floor > LOG_GUARD:
            S = ti.exp(sigma + floor)
        s1 = 0.0
        if not occupied and not is_target:
            # free cell: x' = x (1 - mu (a + S)) + mu b S
            if found:
                src_term = ti.log(mu * b) + sigma
                if s0 > 0:
                    p = s0 + ti.log(1.0 - mu * (a + S))
                    hi = ti.max(p, src_term)
                    lo = ti.min(p, src_term)
                    s1 = hi
                    if lo - hi > LOG_GUARD:
                        s1 = hi + ti.log(1.0 + ti.exp(lo - hi))
                else:
                    s1 = src_term
            elif s0 > 0:
                s1 = s0 + ti.log(1.0 - mu * a)
            s1 = ti.min(s1, ti.log(b) - floor)
        else:
            s1 = self.linear(s0, S, mu, is_target, occupied)
        return s1
