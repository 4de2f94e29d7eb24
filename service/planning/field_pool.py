"""Activity fields given back by closed planners, kept for later planners of the same shape.

Each new Taichi field compiles its kernels again (tens of seconds on a fresh machine), so a
released field is reused instead of built anew. Taichi 1.7 also holds at most 128 SNode trees
per process (kernels/runtime.py, ``OwnTree``): past ``MAX_LIVE_FIELDS`` fields, released fields
of other shapes are freed, oldest first.
"""

from __future__ import annotations

from typing import Any

MAX_LIVE_FIELDS = 48  # well under Taichi's 128 trees, whatever else the process declares
POOL: dict[tuple, list[Any]] = {}
_live = 0  # fields built and not freed: in use or in the pool


def pool_key(cells, layout: str, block) -> tuple:
    return (tuple(cells), layout, block)


def take_field(cells, layout: str, block):
    """A released field of this shape, or a new one."""
    global _live
    from neuroplan.kernels.field import ActivityField

    free = POOL.get(pool_key(cells, layout, block))
    if free:
        return free.pop()
    while _live >= MAX_LIVE_FIELDS and _free_oldest():
        pass
    if _live >= MAX_LIVE_FIELDS:
        raise RuntimeError(
            f"{_live} planners' fields are alive in this process; Taichi holds only so many "
            "(close planners you no longer use)"
        )
    field = ActivityField(cells, layout=layout, block=block)
    _live += 1
    return field


def give_back(field, cells, layout: str, block) -> None:
    POOL.setdefault(pool_key(cells, layout, block), []).append(field)


def _free_oldest() -> bool:
    global _live
    for key, fields in POOL.items():
        if fields:
            fields.pop(0).destroy()
            _live -= 1
            if not fields:
                del POOL[key]
            return True
    return False
