"""neuroplan against the planners a user would pick instead, on the same worlds, interleaved.

    python -m benchmarks.bench_peers [--families ...] [--worlds 3] [--problems 2] [--cells 64]

Per world family (benchmarks/peers_worlds.py: today's worlds, clutter of 4, 8 and 12 within
reach, large obstacles, a narrow passage), each reported on its own; per problem (start and
goal drawn in the grid's ranges, 2 cm clear in PyBullet), in one process:

* OMPL's RRTConnect plus its path simplifier, and BIT* (asymptotically optimal, path length
  objective) given neuroplan's converged time; validity from PyBullet on the URDF as its users
  would write it (one collision pass, an early exit), motions checked every 0.5 degrees, 5 s
  limit;
* neuroplan cold (world and goal from scratch to the first valid path, then converged) and, from
  the converged field, each kind of change (a small sphere dropped on the path, the nearest
  obstacle moved, a cluster of three moved together, a large sphere sweeping across in steps):
  the warm replan against RRTConnect from scratch and our own cold plan of the changed world.

Every path of every planner is checked the same way, every 0.25 degrees per joint in PyBullet.
Lengths are joint-space polylines in radians, also against the grid optimum (Dijkstra over the
free cells between the ends' cells, plus the straight joins of the exact ends). OMPL needs
``pip install ompl`` (the ``peers`` extra). ``--arm panda|kuka``: the 7-joint arms instead
(benchmarks/peers_arms.py). ``--sphere-margin``, ``--min-clearance``: the planner with another
margin or clearance floor, written to its own JSON file; ``ours_closer_than_margin`` counts
the answers that passed closer than the margin.
"""

from __future__ import annotations

import argparse
import itertools
import math
import statistics
import time
from functools import partial

import numpy as np

from neuroplan.clients.motion import advance, polyline_length
from neuroplan.service import Planner, PlanningError, PlanResult
from neuroplan.service.planning.warm_up import warm_up
from neuroplan.service.view.bullet_world import BulletWorld
from tests.support.oracles import dijkstra_length

from .common import print_table, write_json
from .peers_arms import ARMS, clear, fast_valid
from .peers_arms import run as run_arm
from .peers_worlds import CHANGES, FAMILIES, apply_change, change_steps, family_world

CHECK_STEP = math.radians(0.25)
MOTION_STEP = math.radians(0.5)
TIME_LIMIT = 5.0


def contacts_along(bullet: BulletWorld, waypoints: np.ndarray) -> int:
    """Configurations in contact, every 0.25 degrees per joint along the polyline."""
    hits = 0
    for a, b in itertools.pairwise(waypoints):
        n = max(2, int(np.ceil(np.abs(b - a).max() / CHECK_STEP)) + 1)
        hits += sum(bullet.in_collision(a + (b - a) * t) for t in np.linspace(0, 1, n))
    return hits


def ompl(bullet: BulletWorld, lower, upper, start, goal, planner: str, limit: float, valid=None):
    """(path or None, seconds): RRTConnect + simplifier, or BIT* for ``limit`` seconds;
    ``valid(bullet, q)``: the state validity (default ``fast_valid``, as its users write it)."""
    from ompl import base as ob
    from ompl import geometric as og

    dof = len(start)
    space = ob.RealVectorStateSpace(dof)
    bounds = ob.RealVectorBounds(dof)
    for k in range(dof):
        bounds.setLow(k, float(lower[k]))
        bounds.setHigh(k, float(upper[k]))
    space.setBounds(bounds)
    ss = og.SimpleSetup(space)
    valid = valid or fast_valid
    ss.setStateValidityChecker(lambda s: valid(bullet, np.array([s[k] for k in range(dof)])))
    si = ss.getSpaceInformation()
    si.setStateValidityCheckingResolution(MOTION_STEP / space.getMaximumExtent())
    a, b = space.allocState(), space.allocState()
    for k in range(dof):
        a[k], b[k] = float(start[k]), float(goal[k])
    ss.setStartAndGoalStates(a, b)
    if planner == "rrt_connect":
        ss.setPlanner(og.RRTConnect(si))
    else:
        ss.setOptimizationObjective(ob.PathLengthOptimizationObjective(si))
        ss.setPlanner(og.BITstar(si))
    t0 = time.perf_counter()
    solved = ss.solve(limit)
    if not solved or not ss.haveExactSolutionPath():
        return None, time.perf_counter() - t0
    if planner == "rrt_connect":
        ss.simplifySolution()
    seconds = time.perf_counter() - t0
    path = ss.getSolutionPath()
    states = [path.getState(i) for i in range(path.getStateCount())]
    return np.array([[s[k] for k in range(dof)] for s in states]), seconds


def grid_optimum(p: Planner, start, goal) -> float:
    """Dijkstra between the ends' cells, plus the joins from the exact ends to their centres."""
    s_cell, g_cell = p.start_cell(start), p.goal_cell
    assert g_cell is not None
    inner = dijkstra_length(p.occupied, p.grid.widths, s_cell, g_cell)
    ends = np.linalg.norm(p.grid.centre(s_cell) - start) + np.linalg.norm(
        p.grid.centre(g_cell) - goal
    )
    return float(inner + ends)


def timed_plan(p: Planner, start, change) -> tuple[PlanResult | None, float, str | None]:
    """The plan reaching the goal (None if refused), seconds, and the refusal."""
    t0 = time.perf_counter()
    try:
        change()
        r = p.plan(start)
    except PlanningError as exc:
        return None, time.perf_counter() - t0, type(exc).__name__
    return (r if r.reached else None), time.perf_counter() - t0, None


def neuroplan(p: Planner, start, goal, world: dict) -> dict:
    """Cold to the first valid path, then converged, in the problem's world."""
    out: dict = {"ok": False}
    p.set_world({})  # every obstacle rasterized within the time (a held one keeps its cells)
    first, first_s, refused = timed_plan(p, start, lambda: (p.set_world(world), p.set_goal(goal)))
    if first is None:
        out["refused"] = refused or "not_reached"
        return out
    t0 = time.perf_counter()
    r = p.plan(start, until="converged")
    out.update(
        ok=True, first_s=first_s, first=first.waypoints, converged=r.waypoints,
        clearance=first.clearance,
        converged_s=first_s + time.perf_counter() - t0, grid_optimum=grid_optimum(p, start, goal),
    )  # fmt: skip
    out["cold_again_s"] = cold_plan(p, start, goal, world)  # the control: cold against cold
    return out


def warm_changes(p: Planner, bullet: BulletWorld, start, goal, world, hand, rng) -> dict:
    """Each kind of change from the converged field of ``world``, step by step: the warm
    replan's time and path, its contacts, and in the changed world a cold plan of ours and
    RRTConnect from scratch (what a user without warm starts pays)."""
    out = {}
    for kind in CHANGES:
        p.set_world(world)
        p.plan(start, until="converged")
        current, steps = dict(world), []
        for puts in change_steps(kind, world, hand, rng):
            r, seconds, code = timed_plan(
                p, start, partial(apply_change, p, kind, dict(current), puts)
            )
            path, kept = (None, False) if r is None else (r.waypoints, r.kept)
            current.update(puts)
            mirror(bullet, current)
            again, again_s = ompl(
                bullet, p.grid.lower, p.grid.upper, start, goal, "rrt_connect", TIME_LIMIT
            )
            step: dict = {"s": seconds, "ok": path is not None, "refused": code, "kept": kept}
            step.update(rrt_ok=again is not None, rrt_s=again_s if again is not None else None)
            if path is None:
                step["obstacles"] = dict(current)  # the refused world, to plan again
            else:
                step["contacts"] = contacts_along(bullet, path)
                step["length"] = polyline_length(path)
                step["clearance"] = r.clearance
                step["cold_s"] = cold_plan(p, start, goal, current)  # the next step goes on warm
            steps.append(step)
        out[kind] = steps
    mirror(bullet, world)
    return out


def cold_plan(p: Planner, start, goal, world: dict) -> float:
    """Seconds to the first valid path from a restarted field: the world and the goal from
    scratch, as the cold figure is measured."""
    p.clear_goal()
    p.set_world({})
    t0 = time.perf_counter()
    p.set_world(world)
    p.set_goal(goal)
    p.plan(start)
    return time.perf_counter() - t0


def mirror(bullet: BulletWorld, obstacles: dict) -> None:
    """PyBullet's obstacles replaced by ``obstacles``."""
    for k in list(bullet.bodies):
        bullet.remove(k)
    for k, o in obstacles.items():
        bullet.put(k, o)


def run_problem(p: Planner, bullet: BulletWorld, world: dict, start, goal, rng) -> dict:
    lower, upper = p.grid.lower, p.grid.upper
    ours = neuroplan(p, start, goal, world)
    rrt, rrt_s = ompl(bullet, lower, upper, start, goal, "rrt_connect", TIME_LIMIT)
    row: dict = {
        "rrt_ok": rrt is not None,
        "rrt_s": rrt_s,
        "rrt_length": polyline_length(rrt) if rrt is not None else None,
        "rrt_contacts": contacts_along(bullet, rrt) if rrt is not None else None,
        "ours_ok": ours["ok"],
        "ours_refused": ours.get("refused"),
        "start": start.tolist(),  # with the row's world: the problem, to plan again
        "goal": goal.tolist(),
    }
    if not ours["ok"]:
        return row
    bit, bit_s = ompl(bullet, lower, upper, start, goal, "bit_star", ours["converged_s"])
    row.update(
        bit_ok=bit is not None,
        bit_s=bit_s,
        bit_length=polyline_length(bit) if bit is not None else None,
        bit_contacts=contacts_along(bullet, bit) if bit is not None else None,
        first_s=ours["first_s"],
        cold_again_s=ours["cold_again_s"],
        converged_s=ours["converged_s"],
        first_length=polyline_length(ours["first"]),
        converged_length=polyline_length(ours["converged"]),
        grid_optimum=ours["grid_optimum"],
        ours_clearance=ours["clearance"],
        ours_contacts=contacts_along(bullet, ours["first"])
        + contacts_along(bullet, ours["converged"]),
    )
    mid = advance(ours["converged"], polyline_length(ours["converged"]) / 2)
    hand = p.chain.link_frames(mid)["flange"][:3, 3]  # halfway along the path, not an end
    row["changes"] = warm_changes(p, bullet, start, goal, world, hand, rng)
    return row


def summarize(rows: list[dict], margin: float) -> dict:
    """One family's figures; ``margin``: the planner's, which answers passing closer (down to
    its ``min_clearance``) are counted against."""
    both = [r for r in rows if r["rrt_ok"] and r["ours_ok"]]
    med = statistics.median

    def ratio(rs, a, b):
        pairs = [r[a] / r[b] for r in rs if r.get(a) and r.get(b)]
        return round(med(pairs), 3) if pairs else None

    steps = {c: [s for r in rows for s in r.get("changes", {}).get(c, [])] for c in CHANGES}
    out = {
        "problems": len(rows),
        "rrt_solved": sum(r["rrt_ok"] for r in rows),
        "ours_solved": sum(r["ours_ok"] for r in rows),
        "ours_refused": sum(r["ours_refused"] is not None for r in rows),
        "bit_solved": sum(bool(r.get("bit_ok")) for r in rows),
        "invalid_paths_rrt": sum(bool(r["rrt_contacts"]) for r in rows if r["rrt_ok"]),
        "invalid_paths_bit": sum(bool(r.get("bit_contacts")) for r in rows if r.get("bit_ok")),
        "invalid_paths_ours": sum(bool(r.get("ours_contacts")) for r in rows)
        + sum(bool(s.get("contacts")) for ss in steps.values() for s in ss),
        "ours_closer_than_margin": sum(r.get("ours_clearance", margin) < margin for r in rows)
        + sum(s.get("clearance", margin) < margin for ss in steps.values() for s in ss),
    }
    if both:
        out.update(
            rrt_median_ms=round(med(r["rrt_s"] for r in both) * 1e3, 1),
            first_median_ms=round(med(r["first_s"] for r in both) * 1e3, 1),
            converged_median_ms=round(med(r["converged_s"] for r in both) * 1e3, 1),
            first_over_rrt=ratio(both, "first_s", "rrt_s"),
            converged_over_first=ratio(both, "converged_s", "first_s"),
            control_cold_over_cold=ratio(both, "cold_again_s", "first_s"),
            first_length_over_rrt=ratio(both, "first_length", "rrt_length"),
            converged_length_over_rrt=ratio(both, "converged_length", "rrt_length"),
            converged_length_over_bit=ratio(both, "converged_length", "bit_length"),
            converged_length_over_grid_optimum=ratio(both, "converged_length", "grid_optimum"),
        )
    for c, ss in steps.items():
        out[f"{c}_solved"] = f"{sum(s['ok'] for s in ss)}/{len(ss)}"
        out[f"{c}_rrt_solved"] = f"{sum(s['rrt_ok'] for s in ss)}/{len(ss)}"
        out[f"{c}_median_ms"] = round(med(s["s"] for s in ss) * 1e3, 1) if ss else None
        out[f"{c}_over_rrt"] = ratio(ss, "s", "rrt_s")
        out[f"{c}_over_cold"] = ratio(ss, "s", "cold_s")
        waited = [s for s in ss if not s.get("kept")]  # the kept path answers the others
        out[f"{c}_kept"] = f"{len(ss) - len(waited)}/{len(ss)}"
        out[f"{c}_rasterized_over_rrt"] = ratio(waited, "s", "rrt_s")
    return out


def main() -> None:
    ap = argparse.ArgumentParser()
    ap.add_argument("--worlds", type=int, default=3, help="worlds per family")
    ap.add_argument("--problems", type=int, default=2, help="problems per world")
    ap.add_argument("--families", nargs="+", choices=FAMILIES, default=list(FAMILIES))
    ap.add_argument("--cells", type=int, default=64)
    ap.add_argument("--seed", type=int, default=1912)
    ap.add_argument(
        "--sphere-margin", type=float, help="metres (default the planner's); its own JSON file"
    )
    ap.add_argument(
        "--min-clearance", type=float, help="metres (default the planner's); its own JSON file"
    )
    ap.add_argument("--arm", choices=sorted(ARMS), help="the 7-joint comparison instead")
    ap.add_argument(
        "--grid-joints", type=int, nargs="+", help="with --arm: the grid's joints, 1-based"
    )
    args = ap.parse_args()
    if args.arm:
        run_arm(args.arm, args.worlds * args.problems, args.cells, args.seed, args.grid_joints)
        return
    from ompl import util as ou

    ou.setLogLevel(ou.LOG_WARN)
    rng = np.random.default_rng(args.seed)
    rows = []
    chosen = {"sphere_margin": args.sphere_margin, "min_clearance": args.min_clearance}
    settings = {k: v for k, v in chosen.items() if v is not None}
    with Planner("puma560", cells=args.cells, **settings) as p, BulletWorld(p.chain) as bullet:
        warm_up(p)
        margin = p.chain.sphere_margin
        forearm = 2 * float(p.chain.sphere_radius[p.chain.sphere_segment == p.dof].max())
        for family in args.families:
            w = 0
            while w < args.worlds:
                world = family_world(family, rng, forearm)
                mirror(bullet, world)
                drawn = [draw_ends(p, bullet, rng) for _ in range(args.problems)]
                if any(ends is None for ends in drawn):  # no room for the arm: another world
                    continue
                for k, ends in enumerate(drawn):
                    assert ends is not None
                    start, goal = ends
                    # its changes drawn apart: the worlds after it do not depend on whether
                    # it was solved (a refused problem has no changes to draw)
                    changes_rng = np.random.default_rng([args.seed, FAMILIES.index(family), w, k])
                    problem = run_problem(p, bullet, world, start, goal, changes_rng)
                    row = {"family": family, "world": w, "obstacles": world, **problem}
                    rows.append(row)
                    print(
                        f"{family} world {w} problem {k}: RRTConnect "
                        f"{'ok' if row['rrt_ok'] else 'FAILED'} {row['rrt_s'] * 1e3:.0f} ms; "
                        f"neuroplan {'ok' if row['ours_ok'] else row['ours_refused']}"
                        + (f" {row['first_s'] * 1e3:.0f} ms" if row["ours_ok"] else ""),
                        flush=True,
                    )
                w += 1
    summaries = {f: summarize([r for r in rows if r["family"] == f], margin) for f in args.families}
    metrics = dict.fromkeys(k for s in summaries.values() for k in s)
    table = [{"metric": k, **{f: s.get(k) for f, s in summaries.items()}} for k in metrics]
    print_table("neuroplan against OMPL RRTConnect + simplifier, per world family", table)
    tags = {"sphere_margin": "margin", "min_clearance": "min"}
    name = "bench_peers" + "".join(f"_{tags[k]}{v * 1e3:g}mm" for k, v in settings.items())
    write_json(name, {"args": vars(args), "rows": rows, "summary": summaries})


def draw_ends(p: Planner, bullet: BulletWorld, rng) -> tuple[np.ndarray, np.ndarray] | None:
    """A start and a goal uniform in the grid's ranges, each 2 cm clear of every obstacle (the
    base, which no joint moves, may touch one), or None when 2,000 draws find no two."""
    drawn = [q for q in rng.uniform(p.grid.lower, p.grid.upper, (2000, p.dof)) if clear(bullet, q)]
    return (drawn[0], drawn[1]) if len(drawn) >= 2 else None


if __name__ == "__main__":
    main()
