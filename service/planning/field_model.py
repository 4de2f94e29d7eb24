"""The seed's model on one grid: the unit of its weights, the stability bound of its time step,
the floor of its log-activity encoding, and a field configured with them."""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from neuroplan.service.cspace.grid import Grid
from neuroplan.service.planning.settings import FieldParams


@dataclass(frozen=True)
class FieldModel:
    widths_unit: np.ndarray  # cell widths in the weights' unit (degrees or radians)
    mu_max: float  # the largest stable time step
    floor: float  # log-activity floor of the encoding


def configure(field, grid: Grid, p: FieldParams) -> FieldModel:
    """Configure ``field`` for the seed's model on ``grid``; ValueError when ``mu1`` exceeds
    the stability bound."""
    from neuroplan.kernels.field import log_floor, neighbour_offsets

    widths_unit = np.degrees(grid.widths) if p.unit == "deg" else grid.widths.copy()
    weight_sum = sum(
        1.0 / np.linalg.norm(np.array(o) * widths_unit) for o in neighbour_offsets(grid.dof)
    )
    # Explicit Euler keeps free cells positive and contracting while mu (a + b sum w) <= 1.
    mu_max = float(1.0 / (p.a + p.b * weight_sum))
    if p.mu1 > mu_max:
        raise ValueError(f"mu1 = {p.mu1} exceeds the stability bound {mu_max:.4f}")
    floor = log_floor(grid.cells, widths_unit, p.a, p.b, p.E, p.d_mu)
    field.configure(
        widths_unit, p.a, p.b, p.c, p.E, floor, quiet=p.quiet_tol if p.active_set else -1.0
    )
    return FieldModel(widths_unit, mu_max, floor)
