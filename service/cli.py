"""The ``neuroplan`` command line in full: the client commands (``neuroplan.clients.cli``)
and the two that run the service's own code, ``serve`` and ``demo``. The console script points
here, so the client package never imports the service."""

from __future__ import annotations

import argparse
import logging
import sys

from neuroplan.clients import cli as client_cli
from neuroplan.clients.cli import add_session_options, env, env_flag
from neuroplan.clients.commands import EXIT_REJECTED
from neuroplan.clients.protocol import DEFAULT_ENDPOINT
from neuroplan.service.cspace.grid import DEFAULT_CELLS
from neuroplan.service.robot.urdf import BUILTIN_ROBOTS, DEFAULT_ROBOT
from neuroplan.service.view.settings import RERUN_GRPC_PORT, RERUN_WEB_PORT, ViewSettings


def add_serve(sub) -> None:
    s = sub.add_parser("serve", help="run the replanning service")
    s.add_argument(
        "--robot",
        default=env("ROBOT", DEFAULT_ROBOT),
        help=f"the robot: built in ({', '.join(BUILTIN_ROBOTS)}) or a URDF file; its meshes are "
        "looked "
        f"up beside it and in the config's search_path (default {DEFAULT_ROBOT})",
    )
    add_session_options(s)
    s.add_argument(
        "--robot-id",
        default=env("ROBOT_ID"),
        help="the robot's id in the keys, neuroplan/<id>/... (default: the URDF's robot name)",
    )
    s.add_argument(
        "--listen",
        action="append",
        metavar="ENDPOINT",
        help=f"Zenoh endpoint to listen on, repeatable (default {DEFAULT_ENDPOINT} unless "
        "--connect or --zenoh-config is given; env NEUROPLAN_LISTEN)",
    )
    s.add_argument("--config", metavar="FILE", default=env("CONFIG"), help="planner settings, JSON")
    s.add_argument(
        "--mode",
        default=env("MODE", "peer"),
        choices=["peer", "client", "router"],
        help="Zenoh mode (default peer, multicast scouting off)",
    )
    s.add_argument(
        "--rerun-save",
        metavar="FILE.rrd",
        default=env("RERUN_SAVE"),
        help="record to a Rerun file",
    )
    s.add_argument(
        "--rerun-serve",
        action="store_true",
        default=env_flag("RERUN_SERVE"),
        help="serve the recording over gRPC with the Rerun web viewer",
    )
    s.add_argument(
        "--rerun-grpc-port",
        type=int,
        default=int(env("RERUN_GRPC_PORT", RERUN_GRPC_PORT)),
        help=f"Rerun gRPC port for --rerun-serve (default {RERUN_GRPC_PORT})",
    )
    s.add_argument(
        "--rerun-web-port",
        type=int,
        default=int(env("RERUN_WEB_PORT", RERUN_WEB_PORT)),
        help=f"Rerun web viewer port for --rerun-serve (default {RERUN_WEB_PORT})",
    )
    s.add_argument(
        "--no-playback",
        action="store_true",
        default=env_flag("NO_PLAYBACK"),
        help="no PyBullet playback and contact monitor in the Rerun view",
    )
    s.add_argument(
        "--state-dir",
        metavar="DIR",
        default=env("STATE_DIR"),
        help="keep the world and the goal here; reloaded on start",
    )
    s.set_defaults(func=cmd_serve)


def add_demo(sub) -> None:
    d = sub.add_parser("demo", help="the seed scenario end to end: figures, recording, summary")
    d.add_argument("--out", default="neuroplan-demo", help="output folder (default neuroplan-demo)")
    d.add_argument(
        "--cells",
        type=int,
        default=DEFAULT_CELLS,
        help=f"cells per joint (default {DEFAULT_CELLS})",
    )
    d.add_argument(
        "--arch", default="cpu", help="Taichi arch: cpu, cuda, vulkan or amdgpu (default cpu)"
    )
    d.add_argument(
        "--arm",
        action="store_true",
        help="instead: the KUKA iiwa with all seven joints turning its wrist past a post",
    )
    d.set_defaults(func=cmd_demo)


def cmd_serve(args) -> int:
    from neuroplan.service.runtime.server import EXIT_CONFIG, Server
    from neuroplan.service.runtime.settings import ServeSettings

    view = ViewSettings(
        save=args.rerun_save,
        serve=args.rerun_serve,
        grpc_port=args.rerun_grpc_port,
        web_port=args.rerun_web_port,
        playback=not args.no_playback,
    )
    base = ServeSettings(
        robot=args.robot,
        robot_id=args.robot_id,
        listen=args.listen or [],
        connect=args.connect or [],
        zenoh_config=args.zenoh_config,
        mode=args.mode,
        state_dir=args.state_dir,
        view=view,
    )
    try:
        settings = base.with_config_file(args.config)
    except ValueError as exc:
        logging.getLogger("neuroplan.serve").error("bad configuration: %s", exc)
        return EXIT_CONFIG
    return Server(settings).run()


def cmd_demo(args) -> int:
    from neuroplan.kernels.runtime import ArchUnavailable
    from neuroplan.service.sim.demo import run_demo

    try:
        if args.arm:
            from neuroplan.service.sim.whole_arm import run_whole_arm_demo

            return run_whole_arm_demo(args.out, args.cells, args.arch)
        return run_demo(out_dir=args.out, cells=args.cells, arch=args.arch)
    except ArchUnavailable as exc:
        print(f"neuroplan demo: {exc}", file=sys.stderr)
        return EXIT_REJECTED


EXTENSIONS = (add_serve, add_demo)


def build_parser() -> argparse.ArgumentParser:
    return client_cli.build_parser(EXTENSIONS)


def main(argv: list[str] | None = None) -> int:
    return client_cli.main(argv, extensions=EXTENSIONS)


if __name__ == "__main__":
    sys.exit(main())
