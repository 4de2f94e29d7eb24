"""How fast each planned joint may move: the URDF's velocity limits, a documented default
acceleration, and the overrides a user configures (``joint_limits`` in ``--config``)."""

from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np

from neuroplan.service.robot.chain import PlanningChain

DEFAULT_VELOCITY = 1.0  # rad/s (m/s prismatic) for a joint whose URDF gives none
DEFAULT_ACCELERATION = 2.0  # rad/s^2 (m/s^2 prismatic); URDF has no acceleration limits


@dataclass(frozen=True)
class JointLimits:
    names: tuple[str, ...]
    velocity: np.ndarray  # (K,) > 0
    acceleration: np.ndarray  # (K,) > 0

    def to_message(self) -> dict[str, dict[str, float]]:
        """The form ``config`` reports and ``--config`` takes."""
        return {
            n: {"velocity": float(v), "acceleration": float(a)}
            for n, v, a in zip(self.names, self.velocity, self.acceleration, strict=True)
        }


def resolve(chain: PlanningChain, overrides: dict[str, dict[str, float]] | None) -> JointLimits:
    """Limits of the chain's planned joints; ``ValueError`` names an unknown joint or key, or a
    value that is not a finite positive number."""
    overrides = dict(overrides or {})
    joints = {j.name: j for j in chain.robot.joints}
    unknown = sorted(set(overrides) - set(chain.planned))
    if unknown:
        raise ValueError(
            f"joint_limits: {unknown} are not planned joints (planned: {list(chain.planned)})"
        )
    velocity, acceleration = [], []
    for name in chain.planned:
        given = overrides.get(name, {})
        if not isinstance(given, dict) or set(given) - {"velocity", "acceleration"}:
            raise ValueError(f"joint_limits.{name}: expected {{velocity, acceleration}}")
        v = given.get("velocity", joints[name].velocity or DEFAULT_VELOCITY)
        a = given.get("acceleration", DEFAULT_ACCELERATION)
        for key, value in (("velocity", v), ("acceleration", a)):
            if (
                isinstance(value, bool)
                or not isinstance(value, (int, float))
                or not (math.isfinite(value) and value > 0)
            ):
                raise ValueError(f"joint_limits.{name}.{key}: expected a number > 0, got {value!r}")
        velocity.append(float(v))
        acceleration.append(float(a))
    return JointLimits(tuple(chain.planned), np.array(velocity), np.array(acceleration))
