"""When the service publishes a status, and what it says.

A status goes out at the end of a loop turn that took an accepted input (however many), when
what it reports changes (the state, the world version, the number of obstacles), and otherwise
at a low rate, so a silent service is known to be alive without flooding the key.
"""

from __future__ import annotations

import time
from dataclasses import dataclass

from neuroplan.service.planning.planner import Planner
from neuroplan.service.runtime import messages


@dataclass
class StatusReports:
    period_s: float  # at least this often, besides on every change
    due: bool = False  # an input was accepted since the last status
    _last: tuple | None = None  # (state, world version, obstacles) of the last status
    _last_t: float = 0.0

    def outputs(
        self, state: str, planner: Planner, blocked: tuple[str, str] | None
    ) -> list[tuple[str, messages.Message]]:
        """The status to publish now, if one is due; ``blocked``: why the arm's state cannot
        reach the goal (code, detail), said while ``state`` is ``unreachable``."""
        key = (state, planner.world_version, len(planner.cspace.obstacles))
        now = time.perf_counter()
        if not self.due and key == self._last and now - self._last_t < self.period_s:
            return []
        self._last, self._last_t, self.due = key, now, False
        reason = None if blocked is None else messages.Reason(code=blocked[0], detail=blocked[1])
        status = messages.Status(
            state=state,
            world_version=planner.world_version,
            iteration=planner.iterations,
            mu=planner.mu,
            obstacles=key[2],
            reason=reason,
        )
        return [("status", status)]
