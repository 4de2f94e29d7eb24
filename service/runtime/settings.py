"""One settings object for ``neuroplan serve``: where it listens, the planner, limits, view.

Built from the command line and the ``--config`` file (JSON); every default is written once, in
the dataclass that owns it.
"""

from __future__ import annotations

import json
from dataclasses import dataclass, field, replace
from pathlib import Path
from typing import Any

from neuroplan.clients import protocol as proto
from neuroplan.service.planning.settings import PlannerSettings
from neuroplan.service.robot.urdf import DEFAULT_ROBOT
from neuroplan.service.runtime.limits import Limits
from neuroplan.service.view.settings import ViewSettings

# --config keys that are not the planner's own.
# The loop's settings, each a positive number of its type.
LOOP_KEYS: dict[str, Any] = {  # key -> the type(s) isinstance takes
    "tick_iterations": int,
    "tick_s": int | float,
    "plan_timeout_s": int | float,
    "status_period_s": int | float,
}
SERVE_KEYS = {*LOOP_KEYS, "playback_speed", "playback_dt", "limits"}


@dataclass(frozen=True)
class ServeSettings:
    robot: str = DEFAULT_ROBOT  # a built-in robot or a URDF file
    robot_id: str | None = None  # the id in the keys; None: the URDF's robot name
    listen: list[str] = field(default_factory=list)  # empty: DEFAULT_ENDPOINT, unless connecting
    connect: list[str] = field(default_factory=list)
    zenoh_config: str | None = None
    mode: str = "peer"
    state_dir: str | None = None
    planner: PlannerSettings = field(default_factory=PlannerSettings)
    limits: Limits = field(default_factory=Limits)
    view: ViewSettings = field(default_factory=ViewSettings)
    tick_iterations: int = 25  # field iterations per loop turn while planning
    # and the most time they take: the loop then looks at its inputs again, so a new frame
    # waits for at most this much planning of the world it replaces
    tick_s: float = 0.03
    plan_timeout_s: float = 5.0  # a plan query's wait for a valid path
    status_period_s: float = 1.0  # status at least this often, besides on every change

    @property
    def endpoints(self) -> list[str]:
        """Where the service listens: the default endpoint when nothing says otherwise."""
        if self.listen or self.connect or self.zenoh_config:
            return list(self.listen)
        return [proto.DEFAULT_ENDPOINT]

    def with_config_file(self, path: str | None) -> ServeSettings:
        """These settings with a ``--config`` file's applied (none: the defaults for the
        robot); ``ValueError`` names what is wrong with it."""
        if not path:
            return self.with_values({}, "settings")
        try:
            values = json.loads(Path(path).read_text())
        except (OSError, ValueError) as exc:
            raise ValueError(f"cannot read planner config {path}: {exc}") from exc
        if not isinstance(values, dict):
            raise ValueError(f"planner config {path}: expected a JSON object")
        return self.with_values(values, f"planner config {path}")

    def with_values(self, values: dict[str, Any], where: str = "settings") -> ServeSettings:
        serve = {k: v for k, v in values.items() if k in SERVE_KEYS}
        planner = {k: v for k, v in values.items() if k not in SERVE_KEYS}
        try:
            view = replace(
                self.view,
                speed=serve.get("playback_speed", self.view.speed),
                dt=serve.get("playback_dt", self.view.dt),
            )
            return replace(
                self,
                planner=PlannerSettings.from_dict({"robot": self.robot, **planner}, where),
                limits=Limits.from_settings(serve.get("limits", {})),
                view=view,
                **{k: _positive(serve[k], k) for k in LOOP_KEYS if k in serve},
            )
        except TypeError as exc:
            raise ValueError(f"{where}: {exc}") from None


def _positive(value: Any, key: str) -> Any:
    kind = LOOP_KEYS[key]
    if isinstance(value, bool) or not isinstance(value, kind) or not value > 0:
        what = "integer" if kind is int else "number"
        raise TypeError(f"{key} must be a positive {what}, got {value!r}")
    return value
