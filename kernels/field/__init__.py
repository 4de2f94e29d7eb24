"""The shunting activity field in Taichi: one neuron per joint-space cell, dense or sparse.

Compute only: numpy in, numpy out, no I/O, no field allocated and no ``ti.init`` at import.
"""

from .activity import ActivityField
from .encoding import FAST_RANGE, LOG_GUARD, log_floor
from .indexing import neighbour_offsets

__all__ = ["FAST_RANGE", "LOG_GUARD", "ActivityField", "log_floor", "neighbour_offsets"]
