"""The seed paper's rules around the field: its adaptive step size and its stopping rule.

Plain functions of numbers, so they read as the paper writes them (equation (3) and the
validity test of its path extraction).
"""

from __future__ import annotations

import numpy as np


def adapt_mu(mu: float, de: float, d_mu: float, mu_max: float) -> float:
    """Seed equation (3). sgn(0) is taken as +1: a head that did not move is the seed's stuck
    case, and a larger mu spreads activity faster. mu stays in [d_mu, mu_max]."""
    sign = 1.0 if de >= 0 else -1.0
    return float(np.clip(mu + sign * d_mu / (abs(de) + 1.0), d_mu, mu_max))


def head_error(head_centre: np.ndarray, target: np.ndarray, unit: str) -> float:
    """The seed's e: the mean squared joint error of the path head's centre to the target, in
    the weights' unit ("deg" or "rad")."""
    scale = np.degrees(1.0) if unit == "deg" else 1.0
    return float(np.mean(((head_centre - target) * scale) ** 2))


def valid_head(head: np.ndarray, goal_cell: tuple[int, ...], e: float, widths) -> bool:
    """Seed stopping rule: head on the target, or e < max(d_i) with the head touching it."""
    if tuple(head) == goal_cell:
        return True
    touching = np.max(np.abs(head - np.array(goal_cell))) <= 1
    return bool(touching and e < float(np.max(widths)))
