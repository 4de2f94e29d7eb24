"""The ``neuroplan`` command line: its options, and the exit codes and messages of every command.

Flags a container user would rather set as environment variables also read
``NEUROPLAN_<FLAG>``; a flag on the command line wins.
"""

from __future__ import annotations

import argparse
import logging
import os
import sys
from collections.abc import Callable, Sequence
from typing import Any, NoReturn

from . import commands
from .commands import (
    DEFAULT_TIMEOUT,
    EXIT_REJECTED,
    EXIT_TIMEOUT,
    EXIT_UNAVAILABLE,
    EXIT_USAGE,
    UsageError,
)
from .protocol import STREAMS

DESCRIPTION = (
    "Real-time joint-space replanning for robot arms. 'neuroplan serve' runs the service; "
    "'neuroplan demo' runs the seed scenario in one process; the other commands talk to a "
    "running service over Zenoh (joint values in radians unless --deg)."
)
EPILOG = (
    "Client commands exit 0 when the service did what was asked, 1 when it refused (its reason "
    "on stderr), 2 for a malformed argument, 4 when no service answered within --timeout, 5 "
    "when it did not answer in time (a write's outcome, watch's next message). "
    "Environment: NEUROPLAN_CONNECT (comma-separated), NEUROPLAN_LISTEN, NEUROPLAN_MODE, "
    "NEUROPLAN_CONFIG, NEUROPLAN_ZENOH_CONFIG, NEUROPLAN_RERUN_SERVE=1, NEUROPLAN_LOG_LEVEL, ..."
)

# Adds commands to the parser's subparsers (argparse's private type: Any).
Extension = Callable[[Any], None]


class Parser(argparse.ArgumentParser):
    """One line naming what was wrong, instead of the usage block."""

    def error(self, message: str) -> NoReturn:
        self.exit(EXIT_USAGE, f"{self.prog}: error: {message} (see {self.prog} --help)\n")


def env(name: str, default=None):
    """Settings a container user sets as environment variables (docker/compose.yaml)."""
    return os.environ.get(f"NEUROPLAN_{name}", default)


def env_flag(name: str) -> bool:
    return env(name, "").strip().lower() in ("1", "true", "yes", "on")


def env_list(name: str) -> list[str] | None:
    value = env(name)
    return [v.strip() for v in value.split(",") if v.strip()] if value else None


def add_session_options(p: argparse.ArgumentParser) -> argparse.ArgumentParser:
    """Where the Zenoh session connects, for the service and its clients alike."""
    from .protocol import DEFAULT_ENDPOINT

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
        default=env("ZENOH_CONFIG"),
        help="Zenoh JSON5 config (TLS, authentication, routers); endpoints given here win",
    )
    return p


def add_common(p: argparse.ArgumentParser) -> argparse.ArgumentParser:
    """The options of every client command."""
    p.add_argument(
        "--robot",
        default=env("ROBOT"),
        help="the robot id in the service's keys, neuroplan/<robot>/... (default: the "
        "only service that answers; env NEUROPLAN_ROBOT)",
    )
    add_session_options(p)
    p.add_argument("--deg", action="store_true", help="joint values in degrees, not radians")
    p.add_argument("--json", action="store_true", help="print the protocol payloads")
    p.add_argument(
        "--timeout",
        type=float,
        metavar="SECONDS",
        help=f"how long to wait for the service and its answer (default {DEFAULT_TIMEOUT:g} "
        "s; watch: for the next message, default forever)",
    )
    return p


def build_parser(extensions: Sequence[Extension] = ()) -> argparse.ArgumentParser:
    """The client commands, and those each of ``extensions`` adds to the subparsers (the
    service adds ``serve`` and ``demo``: this package never imports the service)."""
    parser = Parser(prog="neuroplan", description=DESCRIPTION, epilog=EPILOG)
    parser.add_argument(
        "--log-level",
        default=env("LOG_LEVEL", "INFO"),
        choices=["DEBUG", "INFO", "WARNING", "ERROR"],
        help="log level on stderr (default INFO)",
    )
    # not required here: main names an unknown flag before it says a command is missing
    sub = parser.add_subparsers(
        dest="command", metavar="COMMAND", parser_class=Parser, help="what to do (COMMAND --help)"
    )
    for add in extensions:
        add(sub)

    _add_scenario(sub)
    _add_writes(sub)
    _add_views(sub)
    return parser


def _add_scenario(sub) -> None:
    sc = add_common(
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


def _add_writes(sub) -> None:
    """The commands that ask for a path or change what the service plans for."""
    p = add_common(sub.add_parser("plan", help="ask for a path (changes nothing in the service)"))
    p.add_argument("--start", type=float, nargs="+", required=True, help="start configuration")
    p.add_argument("--goal", type=float, nargs="+", help="goal (default: the live goal)")
    p.add_argument(
        "--goal-pose",
        nargs="+",
        metavar="LINK X Y Z [QX QY QZ QW]",
        help="a pose goal instead: the link, its position (m), optionally its orientation",
    )
    p.set_defaults(func=commands.cmd_plan)

    g = add_common(sub.add_parser("goal", help="set or clear the goal"))
    g.add_argument("q", type=float, nargs="*", help="the goal's joint values")
    g.add_argument(
        "--pose",
        nargs="+",
        metavar="LINK X Y Z [QX QY QZ QW]",
        help="a pose of a link instead of joint values: position (m), optionally orientation",
    )
    g.add_argument(
        "--tolerance",
        type=float,
        nargs=2,
        metavar=("METRES", "RADIANS"),
        help="how near the pose (default 0.005 m, 0.05 rad)",
    )
    g.add_argument("--id", help="a goal id the paths for it carry")
    g.add_argument("--clear", action="store_true", help="clear the goal instead")
    g.set_defaults(func=commands.cmd_goal)

    st = add_common(sub.add_parser("state", help="report the arm's configuration"))
    st.add_argument("q", type=float, nargs="+", help="the arm's joint values")
    st.set_defaults(func=commands.cmd_state)

    o = add_common(sub.add_parser("obstacle", help="put or remove an obstacle"))
    o.add_argument("action", choices=["put", "rm"], help="put (replace) or rm (remove)")
    o.add_argument("id", help="the obstacle id")
    o.add_argument("json_obstacle", nargs="?", metavar="JSON", help="the obstacle (for put)")
    o.add_argument(
        "--file", help="read the obstacle's JSON from this file ('-': standard input) instead"
    )
    o.set_defaults(func=commands.cmd_obstacle)

    at = add_common(
        sub.add_parser(
            "attach", help="the arm holds an object (an obstacle's JSON in a link's frame)"
        )
    )
    at.add_argument("id", help="the object's id (an obstacle of this id is picked from the world)")
    at.add_argument("json_obstacle", nargs="?", metavar="JSON", help="the object's geometry")
    at.add_argument("--link", required=True, help="the link that holds it")
    at.add_argument("--file", help="read the geometry's JSON from this file instead")
    at.add_argument(
        "--allow", nargs="+", default=[], metavar="LINK", help="links it may touch (the fingers)"
    )
    at.set_defaults(func=commands.cmd_attach)

    de = add_common(
        sub.add_parser("detach", help="let go of a held object: it goes back into the world")
    )
    de.add_argument("id", help="the object's id")
    de.set_defaults(func=commands.cmd_detach)


def _add_views(sub) -> None:
    """The commands that show what the service holds or publishes."""
    cf = add_common(
        sub.add_parser(
            "config", help="show the service's robot, joints, ranges, held values and limits"
        )
    )
    cf.set_defaults(func=commands.cmd_config)

    w = add_common(sub.add_parser("world", help="show the world, or replace it from a file"))
    w.add_argument("--file", help='JSON {"obstacles": {...}} to replace the world with, at once')
    w.set_defaults(func=commands.cmd_world)

    wa = add_common(sub.add_parser("watch", help="print what the service publishes as it comes"))
    wa.add_argument(
        "--streams",
        nargs="+",
        choices=STREAMS,
        default=["path", "status", "events"],
        help=f"which of {', '.join(STREAMS)} (default path status events)",
    )
    wa.add_argument("--count", type=int, help="stop after this many messages (default: never)")
    wa.set_defaults(func=commands.cmd_watch)


def _commands(parser: argparse.ArgumentParser) -> list[str]:
    for action in parser._actions:
        if isinstance(action, argparse._SubParsersAction):
            return list(action.choices)
    return []


def main(argv: list[str] | None = None, extensions: Sequence[Extension] = ()) -> int:
    parser = build_parser(extensions)
    args, unknown = parser.parse_known_args(argv)
    json_after = len(unknown) == 1 and not unknown[0].startswith("-")
    if json_after and getattr(args, "json_obstacle", "") is None:
        # argparse takes a command's positionals together: JSON given after the options
        # (``attach ID --link LINK JSON``) is the optional one left empty
        (args.json_obstacle,), unknown = unknown, []
    if unknown:
        parser.error(f"unrecognized arguments: {' '.join(unknown)}")
    if args.command is None:
        parser.error(f"a command is required: {', '.join(_commands(parser))}")
    if getattr(args, "connect", None) is None and hasattr(args, "connect"):
        args.connect = env_list("CONNECT")
    if getattr(args, "listen", None) is None and hasattr(args, "listen"):
        args.listen = env_list("LISTEN")
    logging.basicConfig(
        level=args.log_level,
        stream=sys.stderr,
        format="%(asctime)s %(levelname)s %(name)s: %(message)s",
    )
    from .errors import OutcomeTimeout, PlannerError, PlannerUnavailable, SeveralServices

    name = f"neuroplan {args.command}"
    try:
        return int(args.func(args) or 0)
    except UsageError as exc:
        print(f"{name}: error: {exc}", file=sys.stderr)
        return EXIT_USAGE
    except SeveralServices as exc:
        print(f"{name}: {exc.detail}", file=sys.stderr)
        return EXIT_USAGE
    except PlannerUnavailable as exc:
        print(f"{name}: {exc.detail}", file=sys.stderr)
        return EXIT_UNAVAILABLE
    except (OutcomeTimeout, commands.WatchTimeout) as exc:
        print(f"{name}: {exc}", file=sys.stderr)
        return EXIT_TIMEOUT
    except PlannerError as exc:
        hint = commands.degrees_hint(exc, args)
        print(f"{name}: rejected: {exc.code}: {exc.detail}{hint}", file=sys.stderr)
        return EXIT_REJECTED
    except KeyboardInterrupt:
        return 130


if __name__ == "__main__":
    sys.exit(main())
