"""Obstacles that touch links no planned joint moves, each contact reported once.

Such a contact holds in every configuration, so the cells ignore it, as MoveIt's allowed
collisions are ignored, instead of blocking everything; the user is told once per obstacle and
set of links, not on every change.
"""

from __future__ import annotations

from dataclasses import dataclass, field

from neuroplan.service.planning.planner import Planner


@dataclass
class FixedContactReports:
    reported: dict[str, list[str]] = field(default_factory=dict)  # obstacle id -> fixed links

    def news(self, planner: Planner) -> list[tuple[str, str]]:
        """(obstacle id, detail) for each obstacle whose fixed contacts changed to some since
        the last call."""
        now = {
            oid: links
            for oid, links in planner.fixed_contacts().items()
            if oid in planner.cspace.obstacles
        }
        out = [
            (
                oid,
                f"obstacle {oid!r} touches {', '.join(links)}, which no planned joint moves: "
                "that contact is ignored (allowed_contacts names others)",
            )
            for oid, links in now.items()
            if self.reported.get(oid) != links
        ]
        self.reported = now
        return out
