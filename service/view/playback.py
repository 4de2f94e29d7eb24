"""The arm of the live view following the newest path in real time, checked by PyBullet.

A real arm drops the path it is on when a new one arrives, so the playback does too: frames are
logged as the clock passes, along the newest path from the moment it arrived, and the
``playback`` timeline is the motion a person would have watched. Every frame is checked for
contact against the URDF's own geometry: an independent safety monitor on the paths.
"""

from __future__ import annotations

from collections.abc import Callable
from dataclasses import dataclass

import numpy as np

from neuroplan.clients.motion import advance, polyline_length, sample_trajectory
from neuroplan.service.view.rerun_log import RerunView


@dataclass(frozen=True)
class Contact:
    seq: int
    world_version: int
    t: float  # seconds into the path's playback
    q: list[float]
    obstacles: list[str]


@dataclass
class _Run:
    waypoints: np.ndarray
    seq: int
    world_version: int
    start: float  # playback time of its first frame
    frames: int  # frames of the whole path
    timing: dict | None  # the path's trajectory: the arm follows it in time
    done: int = 0  # frames logged so far
    reported: bool = False  # one contact report per path


class ArmPlayback:
    def __init__(
        self,
        view: RerunView,
        bullet,
        speed: float,
        dt: float,
        on_contact: Callable[[Contact], None],
    ):
        self.view, self.bullet = view, bullet
        self.speed, self.dt = speed, dt
        self.on_contact = on_contact
        self._run: _Run | None = None

    def follow(self, path: dict, now: float) -> None:
        """Drop the current path at ``now`` (playback seconds) and move along this one."""
        self.advance(now)
        waypoints = np.asarray(path["waypoints"], dtype=float)
        timing = path.get("trajectory")
        if timing is not None:
            seconds = float(timing["t"][-1])
        else:  # a path without one (older services): along it at the playback speed
            seconds = polyline_length(waypoints) / self.speed
        frames = max(1, int(np.ceil(seconds / self.dt))) + 1
        self._run = _Run(waypoints, path.get("seq", 0), path["world_version"], now, frames, timing)

    def advance(self, now: float) -> None:
        """Log the frames of the current path up to ``now``."""
        run = self._run
        if run is None:
            return
        due = min(run.frames, int((now - run.start) / self.dt) + 1)
        self._frames(run, due)

    def finish(self) -> None:
        """The rest of the current path at once (the view is closing)."""
        if self._run is not None:
            self._frames(self._run, self._run.frames)

    def _frames(self, run: _Run, until: int) -> None:
        total = polyline_length(run.waypoints)
        while run.done < until:
            t = run.done * self.dt
            if run.timing is not None:
                q, _ = sample_trajectory(run.timing, t)
            else:
                q = advance(run.waypoints, min(t * self.speed, total))
            hits = self.view.frame(run.start + t, q, self.bullet)
            if hits and not run.reported:
                run.reported = True
                self.on_contact(
                    Contact(run.seq, run.world_version, t, [float(x) for x in q], sorted(hits))
                )
            run.done += 1
