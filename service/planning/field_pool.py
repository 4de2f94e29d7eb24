"""Activity fields given back by closed planners, kept for later planners of the same shape.

Each new Taichi field compiles its kernels again (tens of seconds on a fresh machine), so a
released field is reused instead of built anew.
"""

from __future__ import annotations

from typing import Any

POOL: dict[tuple, list[Any]] = {}


def pool_key(cells, layout: str, block) -> tuple:
    return (tuple(cells), layout, block)


def take_field(cells, layout: str, block):
    """A released field of this shape, or a new one."""
    from neuroplan.kernels.field import ActivityField

    free = POOL.get(pool_key(cells, layout, block))
    if free:
        return free.pop()
    return ActivityField(cells, layout=layout, block=block)


def give_back(field, cells, layout: str, block) -> None:
    POOL.setdefault(pool_key(cells, layout, block), []).append(field)
