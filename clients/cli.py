"""The ``neuroplan`` command line: the service, the demo, and client commands.

Joint values are radians unless ``--deg``. Client commands print human-readable text, or the
raw protocol payload with ``--json``. Flags a container user would rather set as environment
variables also read ``NEUROPLAN_<FLAG>`` (``NEUROPLAN_CONNECT=tcp/zenoh:7447``, ``NEUROPLAN_MODE``,
``NEUROPLAN_RERUN_SERVE=1``, ...); a flag on the command line wins.
"""

from __future__ import annotations

import argparse
import json
import logging
import math
import os
import sys
import time

EXIT_ERROR = 1


def _joints(values: list[float], deg: bool) -> list[float]:
    return [math.radians(v) for v in values] if deg else list(values)


def _fmt(q, deg: bool) -> str:
    vals = [math.degrees(v) for v in q] if deg else q
    unit = "deg" if deg else "rad"
    return "[" + ", ".join(f"{v:.3f}" for v in vals) + f"] {unit}"


def _client(args):
    from .client import PlannerClient

    return PlannerClient(
        args.robot,
        connect=args.connect or None,
        zenoh_config=args.zenoh_config,
        timeout=args.timeout,
    )


def _print_path(msg: dict, args) -> None:
    if args.json:
        print(json.dumps(msg))
        return
    print(
        f"path seq {msg.get('seq')} world v{msg['world_version']}: {len(msg['waypoints'])} "
        f"waypoints, length {msg['length']:.3f} rad, {msg['iterations']} iterations, "
        f"{'converged' if msg['converged'] else 'improving'}, "
        f"planned in {msg['planned_ms']:.1f} ms"
    )
    for w in msg["waypoints"]:
        print("  " + _fmt(w, args.deg))


def cmd_serve(args) -> int:
    from neuroplan.service.runtime.server import EXIT_CONFIG, Server
    from neuroplan.service.runtime.settings import ServeSettings
    from neuroplan.service.view.settings import ViewSettings

    view = ViewSettings(
        save=args.rerun_save,
        serve=args.rerun_serve,
        grpc_port=args.rerun_grpc_port,
        web_port=args.rerun_web_port,
        playback=not args.no_playback,
    )
    base = ServeSettings(
        robot=args.robot,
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


def cmd_scenario(args) -> int:
    from .scenario_loop import run_cycles

    with _client(args) as c:
        deadline = time.monotonic() + args.wait
        while not c.alive(timeout=1.0):  # in compose the service may still be compiling
            if time.monotonic() > deadline:
                print(
                    f"neuroplan scenario: no service answered in {args.wait:.0f} s", file=sys.stderr
                )
                return EXIT_ERROR
        failed = 0
        for leg in run_cycles(c, args.cycles, speed=args.speed, dt=args.dt):
            failed += not leg.reached
            outcome = "reached the goal" if leg.reached else "DID NOT REACH the goal"
            print(
                f"cycle {leg.cycle} {leg.leg}: {outcome} in {leg.steps} steps "
                f"({leg.seconds:.1f} s), {leg.paths} paths adopted, {leg.held_steps} steps "
                f"held{'; ' + leg.problem if leg.problem else ''}",
                flush=True,
            )
    return EXIT_ERROR if failed else 0


def cmd_demo(args) -> int:
    from neuroplan.kernels.runtime import ArchUnavailable
    from neuroplan.service.sim.demo import run_demo

    try:
        return run_demo(out_dir=args.out, cells=args.cells, arch=args.arch)
    except ArchUnavailable as exc:
        print(f"neuroplan demo: {exc}", file=sys.stderr)
        return EXIT_ERROR


def cmd_plan(args) -> int:
    with _client(args) as c:
        goal = _joints(args.goal, args.deg) if args.goal else None
        _print_path(c.plan(_joints(args.start, args.deg), goal), args)
    return 0


def cmd_goal(args) -> int:
    with _client(args) as c:
        if args.clear:
            c.clear_goal()
        else:
            c.set_goal(_joints(args.q, args.deg), args.id)
    return 0


def cmd_state(args) -> int:
    with _client(args) as c:
        c.report_state(_joints(args.q, args.deg))
    return 0


def cmd_obstacle(args) -> int:
    with _client(args) as c:
        if args.action == "put":
            c.put_obstacle(args.id, json.loads(args.json_obstacle))
        else:
            c.remove_obstacle(args.id)
    return 0


def cmd_world(args) -> int:
    with _client(args) as c:
        if args.file:
            with open(args.file) as f:
                msg = json.load(f)
            c.set_world(msg.get("obstacles", msg))
            return 0
        w = c.world()
        if args.json:
            print(json.dumps(w))
        else:
            print(f"world v{w['world_version']}: {len(w['obstacles'])} obstacles")
            for k, o in w["obstacles"].items():
                print(f"  {k}: {o['shape']}")
    return 0


def cmd_watch(args) -> int:
    import queue

    with _client(args) as c:
        q: queue.Queue = queue.Queue()
        for stream in args.streams:
            c.on(stream, lambda m, s=stream: q.put((s, m)))
        seen = 0
        try:
            while args.count is None or seen < args.count:
                stream, msg = q.get()
                seen += 1
                if stream == "path":
                    _print_path(msg, args)
                elif args.json:
                    print(json.dumps({"stream": stream, **msg}))
                else:
                    print(f"{stream}: {json.dumps(msg)}")
                sys.stdout.flush()
        except KeyboardInterrupt:
            pass
    return 0


def _env(name: str, default=None):
    """Settings a container user sets as environment variables (docker/compose.yaml); a
    command-line flag still wins."""
    return os.environ.get(f"NEUROPLAN_{name}", default)


def _env_flag(name: str) -> bool:
    return _env(name, "").strip().lower() in ("1", "true", "yes", "on")


def _env_list(name: str) -> list[str] | None:
    value = _env(name)
    return [v.strip() for v in value.split(",") if v.strip()] if value else None


def build_parser() -> argparse.ArgumentParser:
    from neuroplan.service.view.settings import RERUN_GRPC_PORT, RERUN_WEB_PORT

    from .motion import ARM_SPEED

    parser = argparse.ArgumentParser(prog="neuroplan", description=__doc__)
    parser.add_argument(
        "--log-level",
        default=_env("LOG_LEVEL", "INFO"),
        choices=["DEBUG", "INFO", "WARNING", "ERROR"],
    )
    sub = parser.add_subparsers(dest="command", required=True)

    def common(p, client=True):
        p.add_argument("--robot", default=_env("ROBOT", "puma560"))
        p.add_argument(
            "--connect",
            action="append",
            help="Zenoh endpoint (repeatable; env NEUROPLAN_CONNECT, comma-separated)",
        )
        p.add_argument(
            "--zenoh-config",
            default=_env("ZENOH_CONFIG"),
            help="Zenoh JSON5 config (TLS, auth, routers)",
        )
        if client:
            p.add_argument("--deg", action="store_true", help="joint values in degrees")
            p.add_argument("--json", action="store_true", help="print protocol payloads")
            p.add_argument("--timeout", type=float, default=5.0)
        return p

    s = common(sub.add_parser("serve", help="run the replanning service"), client=False)
    s.add_argument("--listen", action="append", help="endpoint (default tcp/127.0.0.1:7447)")
    s.add_argument("--config", default=_env("CONFIG"), help="planner settings (JSON)")
    s.add_argument("--mode", default=_env("MODE", "peer"), choices=["peer", "client", "router"])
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
        default=_env("STATE_DIR"),
        help="keep the world and the goal here; reloaded on start",
    )
    s.set_defaults(func=cmd_serve)

    sc = common(
        sub.add_parser(
            "scenario",
            help="drive a running service with a simulated "
            "arm: the seed scenario, then a moving obstacle, in cycles",
        )
    )
    sc.add_argument("--cycles", type=int, help="stop after this many cycles (default: forever)")
    sc.add_argument(
        "--speed", type=float, default=ARM_SPEED, help=f"joint speed, rad/s (default {ARM_SPEED})"
    )
    sc.add_argument("--dt", type=float, default=0.1, help="control step, s")
    sc.add_argument(
        "--wait", type=float, default=300.0, help="seconds to wait for the service to come up"
    )
    sc.set_defaults(func=cmd_scenario)

    d = sub.add_parser("demo", help="the seed scenario end to end, figures and summary")
    d.add_argument("--out", default="neuroplan-demo", help="output folder")
    d.add_argument("--cells", type=int, default=64, help="cells per joint")
    d.add_argument("--arch", default="cpu", help="Taichi arch (cpu, cuda, vulkan)")
    d.set_defaults(func=cmd_demo)

    p = common(sub.add_parser("plan", help="ask for a path"))
    p.add_argument("--start", type=float, nargs="+", required=True)
    p.add_argument("--goal", type=float, nargs="+")
    p.set_defaults(func=cmd_plan)

    g = common(sub.add_parser("goal", help="set or clear the goal"))
    g.add_argument("q", type=float, nargs="*")
    g.add_argument("--id")
    g.add_argument("--clear", action="store_true")
    g.set_defaults(func=cmd_goal)

    st = common(sub.add_parser("state", help="report the arm's configuration"))
    st.add_argument("q", type=float, nargs="+")
    st.set_defaults(func=cmd_state)

    o = common(sub.add_parser("obstacle", help="put or remove an obstacle"))
    o.add_argument("action", choices=["put", "rm"])
    o.add_argument("id")
    o.add_argument("json_obstacle", nargs="?", help="the obstacle as JSON (for put)")
    o.set_defaults(func=cmd_obstacle)

    w = common(sub.add_parser("world", help="show the world, or replace it from a file"))
    w.add_argument("--file", help='JSON {"obstacles": {...}} to replace the world with')
    w.set_defaults(func=cmd_world)

    wa = common(sub.add_parser("watch", help="print paths, status and events as they come"))
    wa.add_argument("--streams", nargs="+", default=["path", "status", "events"])
    wa.add_argument("--count", type=int, help="stop after this many messages")
    wa.set_defaults(func=cmd_watch)
    return parser


def main(argv: list[str] | None = None) -> int:
    args = build_parser().parse_args(argv)
    if getattr(args, "connect", None) is None and hasattr(args, "connect"):
        args.connect = _env_list("CONNECT")
    if getattr(args, "listen", None) is None and hasattr(args, "listen"):
        args.listen = _env_list("LISTEN")
    logging.basicConfig(
        level=args.log_level,
        stream=sys.stderr,
        format="%(asctime)s %(levelname)s %(name)s: %(message)s",
    )
    try:
        return int(args.func(args) or 0)
    except Exception as exc:  # client commands: a clear message, not a traceback
        from .client import PlannerError

        if isinstance(exc, PlannerError):
            print(f"neuroplan {args.command}: {exc}", file=sys.stderr)
            return EXIT_ERROR
        raise


if __name__ == "__main__":
    sys.exit(main())
