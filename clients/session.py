"""The Zenoh session configuration shared by the service and its clients.

Peer mode with multicast scouting off and explicit endpoints, unless a Zenoh config file
(JSON5: TLS, authentication, routers) says otherwise; endpoints given here override the file's.
"""

from __future__ import annotations

import json
from collections.abc import Sequence

import zenoh


def session_config(
    *,
    listen: Sequence[str] = (),
    connect: Sequence[str] = (),
    config_file: str | None = None,
    mode: str = "peer",
) -> zenoh.Config:
    """Raises what ``zenoh.Config.from_file`` raises for an unreadable file."""
    if config_file:
        conf = zenoh.Config.from_file(config_file)
    else:
        conf = zenoh.Config()
        conf.insert_json5("mode", json.dumps(mode))
        conf.insert_json5("scouting/multicast/enabled", "false")
    if listen:
        conf.insert_json5("listen/endpoints", json.dumps(list(listen)))
    if connect:
        conf.insert_json5("connect/endpoints", json.dumps(list(connect)))
    return conf
