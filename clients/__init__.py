"""What outside programs use: the protocol, the client library, the CLI and scenarios.

Importing this package must not import Taichi or PyBullet.
"""

from .client import PlannerClient, PlannerError, PlannerUnavailable

__all__ = ["PlannerClient", "PlannerError", "PlannerUnavailable"]
