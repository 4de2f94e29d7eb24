"""What each ``neuroplan`` command does; ``cli`` parses the command line into these.

Client commands exit 0 only when the service did what was asked (a write it accepted, a query
it answered), ``EXIT_REJECTED`` with the service's reason when it refused, ``EXIT_USAGE`` for a
malformed argument, ``EXIT_UNAVAILABLE`` when no service answered within ``--timeout``, and
``EXIT_TIMEOUT`` when one did but its answer did not come in time (a write's outcome, the next
message ``watch`` waits for): a slow answer is not reported as a failure of the service.
"""

from __future__ import annotations

import json
import math
import sys
import time
from pathlib import Path

from . import protocol as proto
from .errors import PlannerError, PlannerUnavailable

EXIT_REJECTED, EXIT_USAGE, EXIT_UNAVAILABLE, EXIT_TIMEOUT = 1, 2, 4, 5
DEFAULT_TIMEOUT = 5.0  # seconds


class UsageError(ValueError):
    """A malformed argument: exit EXIT_USAGE with a one-line message naming it."""


class WatchTimeout(Exception):
    """``watch --timeout``: no message came for that long."""


def degrees_hint(exc: PlannerError, args) -> str:
    """For a refusal of values out of range that look like degrees sent as radians."""
    if exc.code != "out_of_range" or getattr(args, "deg", True):
        return ""
    values = [v for k in ("q", "start", "goal") for v in getattr(args, k, None) or []]
    if any(abs(v) > 2 * math.pi for v in values):
        return " (these values look like degrees: add --deg)"
    return ""


def _joints(values: list[float], deg: bool) -> list[float]:
    return [math.radians(v) for v in values] if deg else list(values)


def _fmt(q, deg: bool) -> str:
    vals = [math.degrees(v) for v in q] if deg else q
    unit = "deg" if deg else "rad"
    return "[" + ", ".join(f"{v:.3f}" for v in vals) + f"] {unit}"


def _client(args, find_within: float | None = None):
    """A client of ``--robot``, or of the only service found within ``find_within`` (by
    default the timeout)."""
    from .client import PlannerClient

    return PlannerClient(
        args.robot,
        connect=args.connect or None,
        zenoh_config=args.zenoh_config,
        timeout=DEFAULT_TIMEOUT if args.timeout is None else args.timeout,
        find_within=find_within,
    )


def _print_path(msg: dict, args) -> None:
    if args.json:
        print(json.dumps(msg))
        return
    clearance = msg.get("clearance")  # absent from services before it was reported
    kept = "" if clearance is None else f", at least {clearance * 1e3:g} mm clear"
    print(
        f"path seq {msg.get('seq')} world v{msg['world_version']}: {len(msg['waypoints'])} "
        f"waypoints, length {msg['length']:.3f} rad, {msg['iterations']} iterations, "
        f"{'converged' if msg['converged'] else 'improving'}, "
        f"planned in {msg['planned_ms']:.1f} ms{kept}"
    )
    for w in msg["waypoints"]:
        print("  " + _fmt(w, args.deg))


def cmd_scenario(args) -> int:
    from .scenario_loop import run_cycles

    with _client(args, find_within=args.wait) as c:
        deadline = time.monotonic() + args.wait
        while not c.alive(timeout=1.0):  # in compose the service may still be compiling
            if time.monotonic() > deadline:
                print(
                    f"neuroplan scenario: no service answered in {args.wait:.0f} s", file=sys.stderr
                )
                return EXIT_UNAVAILABLE
        failed = 0
        for leg in run_cycles(c, args.cycles, dt=args.dt):
            failed += not leg.reached
            outcome = "reached the goal" if leg.reached else "DID NOT REACH the goal"
            print(
                f"cycle {leg.cycle} {leg.leg}: {outcome} in {leg.steps} steps "
                f"({leg.seconds:.1f} s), {leg.paths} paths adopted, {leg.held_steps} steps "
                f"held{'; ' + leg.problem if leg.problem else ''}",
                flush=True,
            )
    return EXIT_REJECTED if failed else 0


def _pose(words: list[str], flag: str) -> dict:
    """``LINK X Y Z [QX QY QZ QW]`` from the command line as a pose goal's ``pose``."""
    if len(words) not in (4, 8):
        raise UsageError(f"{flag}: give LINK X Y Z, or LINK X Y Z QX QY QZ QW")
    try:
        numbers = [float(w) for w in words[1:]]
    except ValueError:
        raise UsageError(f"{flag}: X Y Z [QX QY QZ QW] must be numbers, got {words[1:]}") from None
    return proto.pose_request(words[0], numbers[:3], numbers[3:] or None)


def cmd_plan(args) -> int:
    if args.goal and args.goal_pose:
        raise UsageError("give --goal or --goal-pose, not both")
    with _client(args) as c:
        start = _joints(args.start, args.deg)
        if args.goal_pose:
            path = c.plan(start, goal_pose=_pose(args.goal_pose, "--goal-pose"))
        else:
            path = c.plan(start, _joints(args.goal, args.deg) if args.goal else None)
        _print_path(path, args)
    return 0


def _report(outcome: dict | None, args) -> int:
    """Exit 0 only for an accepted write (a rejection was raised as PlannerError)."""
    assert outcome is not None
    if args.json:
        print(json.dumps(outcome))
    elif outcome["outcome"] == "accepted":
        note = f": {outcome['detail']}" if outcome.get("detail") else ""
        print(f"accepted: {outcome['key']} (world v{outcome['world_version']}){note}")
    if outcome["outcome"] != "accepted":
        print(
            f"neuroplan {args.command}: not applied: a later write to {outcome['key']} "
            "superseded it",
            file=sys.stderr,
        )
        return EXIT_REJECTED
    return 0


def cmd_goal(args) -> int:
    if [args.clear, bool(args.q), bool(args.pose)].count(True) != 1:
        raise UsageError("give the goal's joint values, --pose, or --clear")
    if args.tolerance and not args.pose:
        raise UsageError("--tolerance goes with --pose")
    with _client(args) as c:
        if args.clear:
            return _report(c.clear_goal(), args)
        if args.pose:
            pose = _pose(args.pose, "--pose")
            tol = None
            if args.tolerance:
                tol = {"position": args.tolerance[0], "angle": args.tolerance[1]}
            return _report(
                c.set_goal_pose(pose["link"], pose["position"], pose.get("quat"), tol, args.id),
                args,
            )
        return _report(c.set_goal(_joints(args.q, args.deg), args.id), args)


def cmd_state(args) -> int:
    with _client(args) as c:
        return _report(c.report_state(_joints(args.q, args.deg)), args)


def _json_arg(text: str | None, what: str):
    if text is None:
        raise UsageError(f"{what}: missing")
    try:
        return json.loads(text)
    except ValueError as exc:
        raise UsageError(f"{what} is not valid JSON: {exc}") from None


def _read(path: str) -> str:
    if path == "-":
        return sys.stdin.read()
    try:
        return Path(path).read_text()
    except OSError as exc:
        raise UsageError(f"--file: {exc.strerror}: {path}") from None


def _geometry(args, what: str):
    """The JSON given on the command line or with ``--file``."""
    if args.file is None and args.json_obstacle is None:
        raise UsageError(f"{what}: missing (give it as JSON, or --file)")
    if args.file is not None and args.json_obstacle is not None:
        raise UsageError(f"{what}: give it as JSON or with --file, not both")
    text = args.json_obstacle if args.file is None else _read(args.file)
    return _json_arg(text, what if args.file is None else args.file)


def cmd_obstacle(args) -> int:
    if args.action == "put":
        obstacle = _geometry(args, "the obstacle")
    elif args.json_obstacle is not None or args.file is not None:
        raise UsageError("obstacle rm takes no JSON")
    with _client(args) as c:
        if args.action == "put":
            return _report(c.put_obstacle(args.id, obstacle), args)
        return _report(c.remove_obstacle(args.id), args)


def cmd_attach(args) -> int:
    shape = _geometry(args, "the object")
    if not isinstance(shape, dict):
        raise UsageError("the object: expected a JSON object (an obstacle's fields)")
    with _client(args) as c:
        return _report(c.attach(args.id, args.link, shape, allowed_contacts=args.allow), args)


def cmd_detach(args) -> int:
    with _client(args) as c:
        return _report(c.detach(args.id), args)


def cmd_world(args) -> int:
    if args.file:
        msg = _json_arg(_read(args.file), args.file)
        expected = 'expected {"obstacles": {id: obstacle, ...}}'
        if not isinstance(msg, dict):
            raise UsageError(f"{args.file}: {expected}")
        other = sorted(set(msg) - {"obstacles"})
        if other or "obstacles" not in msg:
            hint = proto.did_you_mean(other[0], ["obstacles"]) if other else ""
            found = f", found {', '.join(map(repr, other))}{hint}" if other else ""
            raise UsageError(f"{args.file}: {expected}{found}")
        with _client(args) as c:
            return _report(c.set_world(msg["obstacles"]), args)
    with _client(args) as c:
        w = c.world()
        if args.json:
            print(json.dumps(w))
        else:
            print(f"world v{w['world_version']}: {len(w['obstacles'])} obstacles")
            for k, o in w["obstacles"].items():
                print(f"  {k}: {o['shape']}")
            for k, o in w.get("attached", {}).items():
                print(f"  {k}: {o['shape']} held by {o['link']}")
    return 0


def cmd_watch(args) -> int:
    import queue

    with _client(args) as c:
        if not c.alive(timeout=c.timeout):
            raise PlannerUnavailable(f"no neuroplan service answered within {c.timeout:g} s")
        q: queue.Queue = queue.Queue()
        for stream in args.streams:
            c.on(stream, lambda m, s=stream: q.put((s, m)))
        seen = 0
        try:
            while args.count is None or seen < args.count:
                try:
                    stream, msg = q.get(timeout=args.timeout)
                except queue.Empty:
                    raise WatchTimeout(
                        f"no message on {', '.join(args.streams)} for {args.timeout:g} s "
                        f"({seen} received)"
                    ) from None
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


def cmd_config(args) -> int:
    with _client(args) as c:
        cfg = c.config()
    if args.json:
        print(json.dumps(cfg))
        return 0
    cells = cfg.get("cells", [])
    print(f"robot {cfg['robot']} (protocol {cfg['protocol']}), grid {' x '.join(map(str, cells))}")
    unit = "deg" if args.deg else "rad"
    print(f"joints, in the order every q is given ({unit}; limits per second):")
    limits = cfg.get("joint_limits", {})
    on_grid = set(cfg.get("grid_joints", cfg["joints"]))
    for name, lo, hi in zip(cfg["joints"], cfg["lower"], cfg["upper"], strict=True):
        lo, hi = (math.degrees(lo), math.degrees(hi)) if args.deg else (lo, hi)
        lim = limits.get(name, {})
        print(
            f"  {name}: {lo:.3f} .. {hi:.3f} {unit}, velocity {lim.get('velocity', float('nan')):g}"
            f" rad/s, acceleration {lim.get('acceleration', float('nan')):g} rad/s^2, "
            + ("on the grid" if name in on_grid else "carried")
        )
    if cfg.get("hold"):
        held = ", ".join(f"{k} = {v:g}" for k, v in cfg["hold"].items())
        print(f"held (radians or metres): {held}")
    if cfg.get("sphere_margin") is not None:
        print(
            f"clearance from obstacles: {cfg['sphere_margin'] * 1e3:g} mm where a path can keep "
            f"it, {cfg['min_clearance'] * 1e3:g} mm at the least"
        )
    return 0
