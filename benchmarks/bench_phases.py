"""Where a plan's time goes, per world family: cold (a new world and goal) and warm (after a
change to the converged field: by default a sphere dropped on the path), phase by phase.

    python -m benchmarks.bench_phases [--families ...] [--changes drop ...] [--problems 6]
        [--cells 64] [--warm-max-stale 0.6] [--no-focus]

``--warm-max-stale`` and ``--no-focus`` set the warm start's rules (FieldParams), to measure
them: the stale share above which a change restarts cold, and the focused refill.

Phases: rasterizing the world or the change (``CSpace`` and the warm start's invalidation),
anchoring the ends (the goal's cells and joins, the start's), field iterations, the ascents that
check each iteration's path, extracting the path (the tube's shortest path and the exact ends'
joins), the trajectory (toppra), and encoding it as the path message's JSON. Each is the wall
time of the planner's own calls, summed per plan, medians over the family's problems.
"""

from __future__ import annotations

import argparse
import json
import statistics
import time
from collections import defaultdict
from functools import partial

import numpy as np

from neuroplan.clients.motion import advance, polyline_length
from neuroplan.service import FieldParams, Planner, PlanningError
from neuroplan.service.planning.warm_up import warm_up
from neuroplan.service.view.bullet_world import BulletWorld

from .bench_peers import draw_ends, mirror
from .common import print_table, write_json
from .peers_worlds import CHANGES, FAMILIES, apply_change, change_steps, family_world

PHASES = ("raster", "anchor", "iterations", "ascent", "extract", "trajectory", "encode")


class PhaseClock:
    """Wall time per phase, from wrappers around the planner's own calls."""

    def __init__(self, p: Planner):
        self.spent: dict[str, float] = defaultdict(float)
        self._wrap(p, "step", "iterations")
        self._wrap(p.field, "ascend_head", "ascent")
        self._wrap(p, "path_from", "extract")
        self._wrap(p.bases, "connect", "anchor")

    def _wrap(self, owner, name: str, phase: str) -> None:
        inner = getattr(owner, name)

        def timed(*args, **kwargs):
            t0 = time.perf_counter()
            try:
                return inner(*args, **kwargs)
            finally:
                self.spent[phase] += time.perf_counter() - t0

        setattr(owner, name, timed)

    def timed(self, phase: str, fn):
        t0 = time.perf_counter()
        try:
            return fn()
        finally:
            self.spent[phase] += time.perf_counter() - t0

    def take(self) -> dict[str, float]:
        out = {k: self.spent.get(k, 0.0) * 1e3 for k in PHASES}
        self.spent.clear()
        return out


def one_plan(p: Planner, clock: PhaseClock, start, changes) -> dict | None:
    """``changes`` ((phase, call) pairs) timed, then the plan and its path message; None if
    refused."""
    t0 = time.perf_counter()
    try:
        for phase, call in changes:
            clock.timed(phase, call)
        r = p.plan(start)
    except PlanningError:
        clock.take()
        return None
    if not r.reached:
        clock.take()
        return None
    tr = clock.timed("trajectory", lambda: p.trajectory(r.waypoints))
    message = {"waypoints": r.waypoints.tolist(), "trajectory": tr.to_message()}
    clock.timed("encode", lambda: json.dumps(message).encode())
    total = (time.perf_counter() - t0) * 1e3
    phases = clock.take()
    return {**phases, "total": total, "other": total - sum(phases.values())}


def problem(p: Planner, clock: PhaseClock, bullet: BulletWorld, world: dict, changes, rng):
    """The cold phase row of one problem in ``world``, then (kind, row) for each step of each
    kind of change from the converged field (refused steps left out); None when no ends fit
    or the cold plan is refused."""
    mirror(bullet, world)
    ends = draw_ends(p, bullet, rng)
    if ends is None:
        return None
    start, goal = ends
    p.clear_goal()
    p.set_world({})  # every obstacle rasterized within the time (a held one keeps its cells)
    cold = one_plan(
        p,
        clock,
        start,
        [("raster", lambda: p.set_world(world)), ("anchor", lambda: p.set_goal(goal))],
    )
    if cold is None:
        return None
    r = p.plan(start, until="converged")
    hand = p.chain.link_frames(advance(r.waypoints, polyline_length(r.waypoints) / 2))["flange"]
    rows = []
    for kind in changes:
        p.set_world(world)
        p.plan(start, until="converged")
        clock.take()  # the convergence is not the change's
        current = dict(world)
        for puts in change_steps(kind, world, hand[:3, 3], rng):
            put = [("raster", partial(apply_change, p, kind, dict(current), puts))]
            warm = one_plan(p, clock, start, put)
            current.update(puts)
            if warm is not None:
                rows.append((kind, warm))
    return cold, rows


def main() -> None:
    ap = argparse.ArgumentParser()
    ap.add_argument("--families", nargs="+", choices=FAMILIES, default=list(FAMILIES))
    ap.add_argument("--problems", type=int, default=6)
    ap.add_argument("--cells", type=int, default=64)
    ap.add_argument("--seed", type=int, default=1912)
    ap.add_argument("--changes", nargs="+", choices=CHANGES, default=["drop"])
    defaults = FieldParams()
    ap.add_argument("--warm-max-stale", type=float, default=defaults.warm_max_stale)
    ap.add_argument("--no-focus", action="store_true", help="refill without the focus")
    args = ap.parse_args()
    rng = np.random.default_rng(args.seed)
    rows = []
    params = FieldParams(warm_max_stale=args.warm_max_stale, warm_focus=not args.no_focus)
    with (
        Planner("puma560", cells=args.cells, params=params) as p,
        BulletWorld(p.chain) as bullet,
    ):
        warm_up(p)
        clock = PhaseClock(p)
        forearm = 2 * float(p.chain.sphere_radius[p.chain.sphere_segment == p.dof].max())
        for family in args.families:
            cold, warm = [], []
            while len(cold) < args.problems:
                world = family_world(family, rng, forearm)
                got = problem(p, clock, bullet, world, args.changes, rng)
                if got is not None:
                    cold.append(got[0])
                    warm += got[1]
            plans = [("cold", cold)] + [
                (f"warm ({c})", [row for kind, row in warm if kind == c]) for c in args.changes
            ]
            for kind, runs in plans:
                if not runs:
                    continue
                medians = {
                    k: round(statistics.median(r[k] for r in runs), 1)
                    for k in (*PHASES, "other", "total")
                }
                rows.append({"family": family, "plan": kind, "n": len(runs), **medians})
    print_table("where a plan's time goes (ms, medians)", rows)
    rules = f"_stale{args.warm_max_stale:g}" * (args.warm_max_stale != defaults.warm_max_stale)
    rules += "_nofocus" * args.no_focus
    write_json(f"bench_phases{rules}", {"args": vars(args), "rows": rows})


if __name__ == "__main__":
    main()
