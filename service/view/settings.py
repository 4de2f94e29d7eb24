"""What the service shows and where: Rerun streaming and PyBullet playback settings.

Light on purpose (no Rerun, no PyBullet): the command line reads its defaults from here.
"""

from __future__ import annotations

from dataclasses import dataclass

from neuroplan.clients.motion import ARM_SPEED

RERUN_GRPC_PORT = 9876
RERUN_WEB_PORT = 9090


@dataclass(frozen=True)
class ViewSettings:
    save: str | None = None  # .rrd file
    serve: bool = False  # gRPC server + web viewer
    grpc_port: int = RERUN_GRPC_PORT
    web_port: int = RERUN_WEB_PORT
    playback: bool = True  # PyBullet playback and contact monitor
    speed: float = ARM_SPEED  # rad/s along a path that carries no trajectory
    dt: float = 0.05  # s between playback frames
    server_memory_limit: str = "256MiB"  # what the gRPC server keeps for late viewers

    @property
    def enabled(self) -> bool:
        return bool(self.save or self.serve)
