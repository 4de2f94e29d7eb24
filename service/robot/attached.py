"""Objects the arm holds: geometry fixed to one of its links, part of the arm while it is held.

A held object is covered by spheres like a link (``service/cspace/held.py`` builds them from the
obstacle's message) and its spheres ride on that link's segment of the chain, so the cells, the
exact ends' checks and the certified joins keep it clear of the world exactly as they keep the
links clear. Its spheres carry the name ``attached/<id>`` instead of the link's: the arm's own
link pairs were decided without it, and the pairs it adds (``holding_pairs``) are its own.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

ATTACHED_PREFIX = "attached/"


@dataclass(frozen=True)
class Attached:
    """``message``: the obstacle's wire form in the link's frame; ``centres``/``radii``: spheres
    containing all of it, in the link's frame; ``allowed``: links other than its own it may
    touch (the fingers that grip it)."""

    id: str
    link: str
    message: dict
    centres: np.ndarray  # (n, 3)
    radii: np.ndarray  # (n,)
    allowed: tuple[str, ...] = ()

    @property
    def name(self) -> str:
        """The name its spheres carry in a chain, where a link's name would be."""
        return ATTACHED_PREFIX + self.id

    def to_message(self) -> dict:
        out = {"link": self.link, **self.message}
        if self.allowed:
            out["allowed_contacts"] = list(self.allowed)
        return out


def holding_pairs(
    attached: tuple[Attached, ...], segment_of: dict[str, int]
) -> tuple[tuple[str, str], ...]:
    """The pairs a held object adds to the arm's own checks: it against every link (and every
    other held object) that can move relative to it, that is on another segment of the chain
    of every path joint (``segment_of``: link -> segment; those on its own segment are rigid
    with it), except its link and the links it may touch."""
    out = []
    for k, a in enumerate(attached):
        mine = segment_of[a.link]
        skip = {a.link, *a.allowed}
        others = [(link, seg) for link, seg in segment_of.items() if link not in skip]
        others += [(b.name, segment_of[b.link]) for b in attached[k + 1 :]]
        out += [(a.name, link) for link, seg in sorted(others) if seg != mine]
    return tuple(out)
