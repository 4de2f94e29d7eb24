"""The ``neuroplan`` command line: its options, and the exit codes and messages of every command.

Flags a container user would rather set as environment variables also read
``NEUROPLAN_<FLAG>``; a flag on the command line wins.
"""

from __future__ import annotations

import argparse
import logging
import os
import sys
from typing import NoReturn

from . import commands
from .commands import EXIT_REJECTED, EXIT_UNAVAILABLE, EXIT_USAGE, UsageError

DESCRIPTION = (
    "Real-time joint-space replanning for robot arms. 'neuroplan serve' runs the service; "
    "'neuroplan demo' runs the seed scenario in one process; the other commands talk to a "
    "running service over Zenoh (joint values in radians unless --deg)."
)
EPILOG = (
    "Client commands exit 0 when the service did what was asked, 1 when it refused (its reason "
    "on stderr), 2 for a malformed argument, 4 when no service answered within --timeout. "
    "Environment: NEUROPLAN_CONNECT (comma-separated), NEUROPLAN_LISTEN, NEUROPLAN_MODE, "
    "NEUROPLAN_CONFIG, NEUROPLAN_ZENOH_CONFIG, NEUROPLAN_RERUN_SERVE=1, NEUROPLAN_LOG_LEVEL, ..."
)
STREAMS = ("path", "status", "events", "outcomes")


class Parser(argparse.ArgumentParser):
    """One line naming what was wrong, instead of the usage block."""

    def error(self, message: str) -> NoReturn:
        self.exit(EXIT_USAGE, f"{self.prog}: error: {message} (see {self.prog} --help)\n")


def _env(name: str, default=None):
    """Settings a container user sets as environment variables (docker/compose.yaml)."""
    return os.environ.get(f"NEUROPLAN_{name}", default)


def _env_flag(name: str) -> bool:
    return _env(name, "").strip().lower() in ("1", "true", "yes", "on")


def _env_list(name: str) -> list[str] | None:
    value = _env(name)
    return [v.strip() for v in value.split(",") if v.strip()] if value else None


def _common(p: argparse.ArgumentParser, client: bool = True) -> argparse.ArgumentParser:
    from .protocol import DEFAULT_ENDPOINT, DEFAULT_ROBOT

    p.add_argument(
        "--robot",
        default=_env("ROBOT", DEFAULT_ROBOT),
        help=f"the robot id in the service's keys, neuroplan/<robot>/... (default {DEFAULT_ROBOT})"
        if client
        else "the robot: built in (puma560, planar2) or a URDF file; its meshes are looked up "
        f"beside it and in the config's search_path (default {DEFAULT_ROBOT})",
    )
    p.add_argument(
        "--connect",
        action="append",
        metavar="ENDPOINT",
        help=f"Zenoh endpoint to connect to, repeatable (default {DEFAULT_ENDPOINT} for client "
        "commands; env NEUROPLAN_CONNECT, comma-separated)",
    )
    p.add_argument(
        "--zenoh-config",
        metavar="FILE",
        default=_env("ZENOH_CONFIG"),
        help="Zenoh JSON5 config (TLS, authentication, routers); endpoints given here win",
    )
    if client:
        p.add_argument("--deg", action="store_true", help="joint values in degrees, not radians")
        p.add_argument("--json", action="store_true", help="print the protocol payloads")
        p.add_argument(
            "--timeout",
            type=float,
            default=5.0,
            metavar="SECONDS",
            help="how long to wait for the service (default 5 s)",
        )
    return p


def _serve(sub) -> None:
    from neuroplan.service.view.settings import RERUN_GRPC_PORT, RERUN_WEB_PORT

    from .protocol import DEFAULT_ENDPOINT

    s = _common(sub.add_parser("serve", help="run the replanning service"), client=False)
    s.add_argument(
        "--robot-id",
        default=_env("ROBOT_ID"),
        help="the robot's id in the keys, neuroplan/<id>/... (default: the URDF's robot name)",
    )
    s.add_argument(
        "--listen",
        action="append",
        metavar="ENDPOINT",
        help=f"Zenoh endpoint to listen on, repeatable (default {DEFAULT_ENDPOINT} unless "
        "--connect or --zenoh-config is given; env NEUROPLAN_LISTEN)",
    )
    s.add_argument(
        "--config", metavar="FILE", default=_env("CONFIG"), help="planner settings, JSON"
    )
    s.add_argument(
        "--mode",
        default=_env("MODE", "peer"),
        choices=["peer", "client", "router"],
        help="Zenoh mode (default peer, multicast scouting off)",
    )
    s.add_argument(
        "--rerun-save",
        metavar="FILE.rrd",
        default=_env("RERUN_SAVE"),
        help="record to a Rerun file",
    )
    s.add_argument(
        "--rerun-serve",
        action="store_true",
        default=_env_flag("RERUN_SERVE"),
        help="serve the recording over gRPC with the Rerun web viewer",
    )
    s.add_argument(
        "--rerun-grpc-port",
        type=int,
        default=int(_env("RERUN_GRPC_PORT", RERUN_GRPC_PORT)),
        help=f"Rerun gRPC port for --rerun-serve (default {RERUN_GRPC_PORT})",
    )
    s.add_argument(
        "--rerun-web-port",
        type=int,
        default=int(_env("RERUN_WEB_PORT", RERUN_WEB_PORT)),
        help=f"Rerun web viewer port for --rerun-serve (default {RERUN_WEB_PORT})",
    )
    s.add_argument(
        "--no-playback",
        action="store_true",
        default=_env_flag("NO_PLAYBACK"),
        help="no PyBullet playback and contact monitor in the Rerun view",
    )
    s.add_argument(
        "--state-dir",
        metavar="DIR",
        default=_env("STATE_DIR"),
        help="keep the world and the goal here; reloaded on start",
    )
    s.set_defaults(func=commands.cmd_serve)


def build_parser() -> argparse.ArgumentParser:
    parser = Parser(prog="neuroplan", description=DESCRIPTION, epilog=EPILOG)
    parser.add_argument(
        "--log-level",
        default=_env("LOG_LEVEL", "INFO"),
        choices=["DEBUG", "INFO", "WARNING", "ERROR"],
        help="log level on stderr (default INFO)",
    )
    # not required here: main names an unknown flag before it says a command is missing
    sub = parser.add_subparsers(
        dest="command", metavar="COMMAND", parser_class=Parser, help="what to do (COMMAND --help)"
    )
    _serve(sub)

    sc = _common(
        sub.add_parser(
            "scenario",
            help="drive a running service with a simulated arm: the seed scenario, then a "
            "moving obstacle, in cycles",
        )
    )
    sc.add_argument("--cycles", type=int, help="stop after this many cycles (default: forever)")
    sc.add_argument("--dt", type=float, default=0.1, help="control step, s (default 0.1)")
    sc.add_argument(
        "--wait",
        type=float,
        default=300.0,
        metavar="SECONDS",
        help="how long to wait for the service to come up (default 300 s)",
    )
    sc.set_defaults(func=commands.cmd_scenario)

    d = sub.add_parser("demo", help="the seed scenario end to end: figures, recording, summary")
    d.add_argument("--out", default="neuroplan-demo", help="output folder (default neuroplan-demo)")
    d.add_argument("--cells", type=int, default=64, help="cells per joint (default 64)")
    d.add_argument(
        "--arch", default="cpu", help="Taichi arch: cpu, cuda, vulkan or amdgpu (default cpu)"
    )
    d.set_defaults(func=commands.cmd_demo)

    p = _common(sub.add_parser("plan", help="ask for a path (changes nothing in the service)"))
    p.add_argument("--start", type=float, nargs="+", required=True, help="start configuration")
    p.add_argument("--goal", type=float, nargs="+", help="goal (default: the live goal)")
    p.set_defaults(func=commands.cmd_plan)

    g = _common(sub.add_parser("goal", help="set or clear the goal"))
    g.add_argument("q", type=float, nargs="*", help="the goal's joint values")
    g.add_argument("--id", help="a goal id the paths for it carry")
    g.add_argument("--clear", action="store_true", help="clear the goal instead")
    g.set_defaults(func=commands.cmd_goal)

    st = _common(sub.add_parser("state", help="report the arm's configuration"))
    st.add_argument("q", type=float, nargs="+", help="the arm's joint values")
    st.set_defaults(func=commands.cmd_state)

    o = _common(sub.add_parser("obstacle", help="put or remove an obstacle"))
    o.add_argument("action", choices=["put", "rm"], help="put (replace) or rm (remove)")
    o.add_argument("id", help="the obstacle id")
    o.add_argument("json_obstacle", nargs="?", metavar="JSON", help="the obstacle (for put)")
    o.set_defaults(func=commands.cmd_obstacle)

    w = _common(sub.add_parser("world", help="show the world, or replace it from a file"))
    w.add_argument("--file", help='JSON {"obstacles": {...}} to replace the world with, at once')
    w.set_defaults(func=commands.cmd_world)

    wa = _common(sub.add_parser("watch", help="print what the service publishes as it comes"))
    wa.add_argument(
        "--streams",
        nargs="+",
        choices=STREAMS,
        default=["path", "status", "events"],
        help=f"which of {', '.join(STREAMS)} (default path status events)",
    )
    wa.add_argument("--count", type=int, help="stop after this many messages (default: never)")
    wa.set_defaults(func=commands.cmd_watch)
    return parser


def main(argv: list[str] | None = None) -> int:
    parser = build_parser()
    args, unknown = parser.parse_known_args(argv)
    if unknown:
        parser.error(f"unrecognized arguments: {' '.join(unknown)}")
    if args.command is None:
        parser.error(
            "a command is required: serve, demo, plan, goal, state, obstacle, world, "
            "watch or scenario"
        )
    if getattr(args, "connect", None) is None and hasattr(args, "connect"):
        args.connect = _env_list("CONNECT")
    if getattr(args, "listen", None) is None and hasattr(args, "listen"):
        args.listen = _env_list("LISTEN")
    logging.basicConfig(
        level=args.log_level,
        stream=sys.stderr,
        format="%(asctime)s %(levelname)s %(name)s: %(message)s",
    )
    from .client import PlannerError, PlannerUnavailable

    name = f"neuroplan {args.command}"
    try:
        return int(args.func(args) or 0)
    except UsageError as exc:
        print(f"{name}: error: {exc}", file=sys.stderr)
        return EXIT_USAGE
    except PlannerUnavailable as exc:
        print(f"{name}: {exc.detail}", file=sys.stderr)
        return EXIT_UNAVAILABLE
    except PlannerError as exc:
        print(f"{name}: rejected: {exc.code}: {exc.detail}", file=sys.stderr)
        return EXIT_REJECTED
    except KeyboardInterrupt:
        return 130


if __name__ == "__main__":
    sys.exit(main())
