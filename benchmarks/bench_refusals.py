"""How close to the obstacles the problems neuroplan refuses make the arm pass: RRTConnect
again on each, its validity asking for a clearance from every obstacle.

    python -m benchmarks.bench_refusals [--limit 10] [--tries 2] [--peers FILE]
                                        [--min-clearance M]

Reads ``benchmarks/results/bench_peers.json`` or ``--peers`` (a run that stores its problems):
every cold
problem and change step that RRTConnect solved and neuroplan refused. neuroplan keeps its
spheres' margin (``sphere_margin``, 1 cm by default) from every obstacle, and the spheres cover
the links with some room of their own, so a problem whose every path passes closer than that is
one it refuses by design. Per problem and clearance on the URDF's geometry in PyBullet (0 is
``bench_peers``' own check), how many of ``--tries`` RRTConnect runs of ``--limit`` seconds
found a path. Then the same on neuroplan's own collision model, its spheres with and without
the margin (``model`` and ``model, no margin``): whether a path exists in the model the cells are
built from, so that finer cells or crossings could find it, or only closer than the model lets
the arm come. Last, neuroplan's answer planned again from scratch (with ``--min-clearance``
where given), with its time and the clearance the path keeps; ``--tries 0``: only that.
"""

from __future__ import annotations

import argparse
import json
import time
from functools import partial
from pathlib import Path

import numpy as np

from neuroplan.service import Planner, PlanningError
from neuroplan.service.planning.warm_up import warm_up
from neuroplan.service.view.bullet_world import BulletWorld

from .bench_peers import mirror, ompl
from .common import RESULTS, print_table, write_json
from .peers_arms import clear

CLEARANCES = (0.0, 0.005, 0.01, 0.013, 0.02)  # metres


def refused(rows: list[dict]) -> list[dict]:
    """The problems RRTConnect solved and neuroplan refused: cold ones, then change steps."""
    out = []

    def add(what: str, r: dict, obstacles: dict, code: str) -> None:
        ends = {"start": r["start"], "goal": r["goal"]}
        out.append({"what": f"{r['family']} {r['world']} {what}", "obstacles": obstacles,
                    **ends, "refused": code})  # fmt: skip

    for r in rows:
        if r["rrt_ok"] and not r["ours_ok"]:
            add("cold", r, r["obstacles"], r["ours_refused"])
        for kind, steps in r.get("changes", {}).items():
            for i, s in enumerate(steps):
                if s["rrt_ok"] and not s["ok"]:
                    add(f"{kind} {i}", r, s["obstacles"], s["refused"])
    return out


def in_model(p: Planner, margin: bool):
    """A validity for ``ompl``: the configuration clear in the planner's sphere model of its
    current world (without the spheres' margin unless ``margin``), the arm's own pairs
    included; PyBullet's world is not asked."""
    model = p.ends.sphere_model(0.0 if margin else p.chain.sphere_margin)
    return lambda _bullet, q: model.contact(q) is None


def successes(bullet, p: Planner, start, goal, limit: float, tries: int, valid) -> str:
    """How many of ``tries`` RRTConnect runs found a path with ``valid`` (None: PyBullet
    contacts, ``bench_peers``' own check)."""
    lower, upper = p.grid.lower, p.grid.upper
    n = sum(
        ompl(bullet, lower, upper, start, goal, "rrt_connect", limit, valid)[0] is not None
        for _ in range(tries)
    )
    return f"{n}/{tries}"


def ours(p: Planner, problem: dict) -> tuple[str, float]:
    """Our answer from an empty world and no goal (as ``bench_peers`` plans cold), and its
    seconds: the rasterization, the labels and the crossings tried included."""
    p.clear_goal()
    p.set_world({})
    t0 = time.perf_counter()
    try:
        p.set_world(problem["obstacles"])
        p.set_goal(np.array(problem["goal"]))
        r = p.plan(np.array(problem["start"]))
        answer = f"solved, {r.clearance * 1e3:g} mm" if r.reached else "not reached"
    except PlanningError as exc:
        answer = type(exc).__name__
    return answer, time.perf_counter() - t0


def main() -> None:
    ap = argparse.ArgumentParser()
    ap.add_argument("--limit", type=float, default=10.0, help="seconds a RRTConnect run")
    ap.add_argument("--tries", type=int, default=2, help="RRTConnect runs per clearance")
    ap.add_argument("--peers", default=str(RESULTS / "bench_peers.json"), help="its problems")
    ap.add_argument("--min-clearance", type=float, help="metres, for neuroplan's answer")
    args = ap.parse_args()
    from ompl import util as ou

    ou.setLogLevel(ou.LOG_NONE)
    peers = json.loads(Path(args.peers).read_text())
    if not all("start" in r for r in peers["rows"]):
        raise SystemExit(f"{args.peers} stores no problems: run benchmarks.bench_peers first")
    problems = refused(peers["rows"])
    rows = []
    cells = peers["args"]["cells"]
    with (
        Planner("puma560", cells=cells, min_clearance=args.min_clearance) as p,
        BulletWorld(p.chain) as bullet,
    ):
        warm_up(p)
        for problem in problems:
            mirror(bullet, problem["obstacles"])
            start, goal = np.array(problem["start"]), np.array(problem["goal"])
            row = {"problem": problem["what"], "refused": problem["refused"]}
            if args.tries > 0:
                found = partial(successes, bullet, p, start, goal, args.limit, args.tries)
                for c in CLEARANCES:
                    row[f"{c * 1e3:g} mm"] = found(partial(clear, clearance=c) if c else None)
                p.set_world(problem["obstacles"])
                row["model"] = found(in_model(p, margin=True))
                row["model, no margin"] = found(in_model(p, margin=False))
            answer, seconds = ours(p, problem)
            row.update(again=answer, again_ms=round(seconds * 1e3))
            rows.append(row)
            print(row, flush=True)
    print_table("RRTConnect on the refused problems, per clearance kept from every obstacle", rows)
    write_json("bench_refusals", {"args": vars(args), "rows": rows})


if __name__ == "__main__":
    main()
