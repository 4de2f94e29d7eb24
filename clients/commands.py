"""What each ``neuroplan`` command does; ``cli`` parses the command line into these.

Client commands exit 0 only when the service did what was asked (a write it accepted, a query
it answered), ``EXIT_REJECTED`` with the service's reason when it refused, ``EXIT_USAGE`` for a
malformed argument, and ``EXIT_UNAVAILABLE`` when no service answered within ``--timeout``.
"""

from __future__ import annotations

import json
import math
import sys
import time
from pathlib import Path

from .client import PlannerUnavailable

EXIT_REJECTED, EXIT_USAGE, EXIT_UNAVAILABLE = 1, 2, 4


class UsageError(ValueError):
    """A malformed argument: exit EXIT_USAGE with a one-line message naming it."""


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


def cmd_scenario(args) -> int:
    from .scenario_loop import run_cycles

    with _client(args) as c:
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


def cmd_plan(args) -> int:
    with _client(args) as c:
        goal = _joints(args.goal, args.deg) if args.goal else None
        _print_path(c.plan(_joints(args.start, args.deg), goal), args)
    return 0


def _report(outcome: dict | None, args) -> int:
    """Exit 0 only for an accepted write (a rejection was raised as PlannerError)."""
    assert outcome is not None
    if args.json:
        print(json.dumps(outcome))
    elif outcome["outcome"] == "accepted":
        print(f"accepted: {outcome['key']} (world v{outcome['world_version']})")
    if outcome["outcome"] != "accepted":
        print(
            f"neuroplan {args.command}: not applied: a later write to {outcome['key']} "
            "superseded it",
            file=sys.stderr,
        )
        return EXIT_REJECTED
    return 0


def cmd_goal(args) -> int:
    if args.clear == bool(args.q):
        raise UsageError("give the goal's joint values, or --clear")
    with _client(args) as c:
        if args.clear:
            return _report(c.clear_goal(), args)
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


def cmd_obstacle(args) -> int:
    if args.action == "put":
        obstacle = _json_arg(args.json_obstacle, "the obstacle")
    elif args.json_obstacle is not None:
        raise UsageError("obstacle rm takes no JSON")
    with _client(args) as c:
        if args.action == "put":
            return _report(c.put_obstacle(args.id, obstacle), args)
        return _report(c.remove_obstacle(args.id), args)


def cmd_world(args) -> int:
    if args.file:
        try:
            text = Path(args.file).read_text()
        except OSError as exc:
            raise UsageError(f"--file: {exc.strerror}: {args.file}") from None
        msg = _json_arg(text, args.file)
        if not isinstance(msg, dict):
            raise UsageError(f'{args.file}: expected a JSON object {{"obstacles": {{...}}}}')
        with _client(args) as c:
            return _report(c.set_world(msg.get("obstacles", msg)), args)
    with _client(args) as c:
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
        if not c.alive(timeout=args.timeout):
            raise PlannerUnavailable(f"no neuroplan service answered within {args.timeout:g} s")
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
