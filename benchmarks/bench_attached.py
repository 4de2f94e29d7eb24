"""A held box against the world: problems where the bare arm's path would drive it into an
obstacle, planned again with the box attached.

    python -m benchmarks.bench_attached [--worlds 10] [--problems 8] [--cells 64] [--seed 33]

Per random world (six obstacles within the arm's reach, 0.35-0.95 m from the shoulder, of the
sizes of tests.support.oracles.random_world) the PUMA 560 holds a 10 x 10 x 40 cm box on its
flange (centre 20 cm out along the flange's z). Starts and goals are drawn free for the arm and
the box in PyBullet. Each problem is planned bare (the box ignored) and its path checked in
PyBullet with the box on the flange, every 0.25 degrees per joint. Where the box hits nothing,
a 4 cm sphere is put where the box's far end passes halfway along the path, if the bare arm
keeps 3 cm from it all along, and the bare path planned again with it. The problems whose bare
path drives the box into something (one of the world's obstacles, or the sphere) are planned
again with the box attached (``Planner.hold``), and by OMPL's RRTConnect + simplifier with the
box on the flange in PyBullet (where ``pip install ompl`` put it: whether a path exists at all),
and those paths checked the same way, arm and box.
"""

from __future__ import annotations

import argparse
import importlib.util
import itertools
import statistics
import time

import numpy as np
import pybullet as pb

from neuroplan.clients.motion import advance, polyline_length
from neuroplan.service import Planner, PlanningError
from neuroplan.service.cspace.held import parse_attached
from neuroplan.service.planning.warm_up import warm_up
from neuroplan.service.view.bullet_world import BulletWorld
from tests.support.oracles import random_world

from .bench_peers import CHECK_STEP, ompl
from .common import print_table, write_json

BOX = {
    "link": "flange",
    "shape": "box",
    "center": [0.0, 0.0, 0.2],
    "half_extents": [0.05, 0.05, 0.2],
}
HELD = "attached/box"
IN_THE_WAY = "in_the_way"
TIP = np.array([0.0, 0.0, 0.35])  # a point of the box near its far end, in the flange's frame
RRT = ("rrt_connect", 5.0)  # OMPL's RRTConnect + simplifier, 5 s
ARM_CLEARANCE = 0.03  # metres the bare arm keeps from a sphere put in the box's way


SHOULDER = np.array([0.0, 0.0, 0.67])  # the PUMA's second joint, about which the arm reaches


def world_within_reach(rng, n: int = 6) -> dict:
    """random_world's obstacles, moved to 0.35-0.95 m from the shoulder: every one of them
    is where the arm and its box go."""
    world = random_world(rng, n)
    for o in world.values():
        direction = rng.normal(size=3)
        direction[2] *= 0.5  # flatter: the arm works around its shoulder, not above it
        where = SHOULDER + direction / np.linalg.norm(direction) * rng.uniform(0.35, 0.95)
        if o["shape"] == "capsule":
            half = (np.array(o["p1"]) - np.array(o["p0"])) / 2
            o["p0"], o["p1"] = (where - half).tolist(), (where + half).tolist()
        else:
            o["center"] = where.tolist()
    return world


def contacts_along(bullet: BulletWorld, waypoints: np.ndarray) -> tuple[int, int]:
    """(configurations where the arm or the box touches something, those where the box
    does), every 0.25 degrees per joint along the polyline."""
    hits = boxed = 0
    for a, b in itertools.pairwise(waypoints):
        n = max(2, int(np.ceil(np.abs(b - a).max() / CHECK_STEP)) + 1)
        for t in np.linspace(0, 1, n):
            found = bullet.contacts(a + (b - a) * t)
            hits += bool(found)
            boxed += any(oid == HELD for oid, _ in found)
    return hits, boxed


def plan(p: Planner, start, goal) -> tuple[np.ndarray | None, float, str | None]:
    t0 = time.perf_counter()
    try:
        p.set_goal(goal)
        r = p.plan(start)
    except PlanningError as exc:
        return None, time.perf_counter() - t0, type(exc).__name__
    return (r.waypoints if r.reached else None), time.perf_counter() - t0, None


def draw_free(bullet: BulletWorld, p: Planner, rng) -> np.ndarray:
    while True:
        q = rng.uniform(p.lower, p.upper)
        if not bullet.contacts(q):
            return q


def arm_keeps_clear(bullet: BulletWorld, body: int, path: np.ndarray) -> bool:
    """Whether the bare arm stays ARM_CLEARANCE from ``body`` all along the path (1 degree
    steps)."""
    for a, b in itertools.pairwise(path):
        n = max(2, int(np.ceil(np.abs(b - a).max() / np.radians(1.0))) + 1)
        for t in np.linspace(0, 1, n):
            bullet.set_configuration(a + (b - a) * t)
            if pb.getClosestPoints(
                bullet.robot, body, ARM_CLEARANCE, physicsClientId=bullet.client
            ):
                return False
    return True


def in_the_way(p: Planner, bullet: BulletWorld, path, start, goal) -> dict | None:
    """A 4 cm sphere where the box's far end passes halfway along the bare path, when the bare
    arm keeps clear of it all along and the box does at both ends: only the box would hit it."""
    mid = advance(path, polyline_length(path) / 2)
    T = p.chain.link_frames(mid)["flange"]
    sphere = {"shape": "sphere", "center": (T[:3, :3] @ TIP + T[:3, 3]).tolist(), "radius": 0.04}
    bullet.put(IN_THE_WAY, sphere)
    (body,) = bullet.bodies[IN_THE_WAY]
    if arm_keeps_clear(bullet, body, path) and not bullet.contacts(start) + bullet.contacts(goal):
        return sphere
    bullet.remove(IN_THE_WAY)
    return None


def bare_problem(p: Planner, bullet: BulletWorld, start, goal) -> dict | None:
    """The bare arm's path, and the obstacle it drives the box into: one of the world's, or a
    sphere put in the box's way (the bare path planned again with it)."""
    path, seconds, _ = plan(p, start, goal)
    if path is None:
        return None
    _, boxed = contacts_along(bullet, path)
    if boxed:
        return {"start": start, "goal": goal, "bare_s": seconds, "boxed": boxed, "extra": None}
    extra = in_the_way(p, bullet, path, start, goal)
    if extra is None:
        return None
    p.put_obstacle(IN_THE_WAY, extra)
    path, seconds, _ = plan(p, start, goal)
    p.remove_obstacle(IN_THE_WAY)
    boxed = contacts_along(bullet, path)[1] if path is not None else 0
    bullet.remove(IN_THE_WAY)
    if not boxed:
        return None
    return {"start": start, "goal": goal, "bare_s": seconds, "boxed": boxed, "extra": extra}


def run_world(p: Planner, box, world: dict, rng, problems: int, with_ompl: bool) -> list[dict]:
    """The problems of one world whose bare path drives the box into something, planned
    again holding it (and by OMPL's RRTConnect with the box, ``with_ompl``)."""
    rows = []
    p.hold(())
    p.set_world(world)
    with BulletWorld(p.chain) as bullet:
        for k, o in world.items():
            bullet.put(k, o)
        bullet.attach(box)
        pairs = [(draw_free(bullet, p, rng), draw_free(bullet, p, rng)) for _ in range(problems)]
        found = [b for b in (bare_problem(p, bullet, s, g) for s, g in pairs) if b is not None]
        t0 = time.perf_counter()
        p.hold((box,))
        hold_s = time.perf_counter() - t0
        for f in found:
            row = {
                "obstacle": "placed" if f["extra"] else "world's",
                "box_hits_bare": f["boxed"],
                "bare_ms": f["bare_s"] * 1e3,
                "hold_ms": hold_s * 1e3,
            }
            if f["extra"]:
                p.put_obstacle(IN_THE_WAY, f["extra"])
                bullet.put(IN_THE_WAY, f["extra"])
            path, seconds, refused = plan(p, f["start"], f["goal"])
            row.update(held_ms=seconds * 1e3, solved=path is not None, refused=refused)
            if path is not None:
                row["contacts"], row["box_contacts"] = contacts_along(bullet, path)
            if with_ompl:  # the reference: does a path for arm and box exist?
                found, seconds = ompl(bullet, p.lower, p.upper, f["start"], f["goal"], *RRT)
                row.update(ompl_solved=found is not None, ompl_ms=seconds * 1e3)
                if found is not None:
                    row["ompl_contacts"] = contacts_along(bullet, found)[0]
            if f["extra"]:
                p.remove_obstacle(IN_THE_WAY)
                bullet.remove(IN_THE_WAY)
            rows.append(row)
    return rows


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.split("\n")[0])
    ap.add_argument("--worlds", type=int, default=10)
    ap.add_argument("--problems", type=int, default=8)
    ap.add_argument("--cells", type=int, default=64)
    ap.add_argument("--seed", type=int, default=33)
    args = ap.parse_args()
    rng = np.random.default_rng(args.seed)
    box = parse_attached("box", BOX)
    rows: list[dict] = []
    with_ompl = importlib.util.find_spec("ompl") is not None
    if with_ompl:
        from ompl import util as ou

        ou.setLogLevel(ou.LOG_WARN)
    else:
        print("OMPL is not installed (pip install ompl): no reference planner", flush=True)
    with Planner("puma560", cells=args.cells) as p:
        warm_up(p)
        p.hold((box,))  # compiles the self-contact kernel the box's pairs use
        for w in range(args.worlds):
            got = run_world(p, box, world_within_reach(rng), rng, args.problems, with_ompl)
            for r in got:
                r["world"] = w
            rows += got
            print(
                f"world {w}: {len(got)} problems of {args.problems} drive the box into something",
                flush=True,
            )
    hit = rows
    solved = [r for r in hit if r.get("solved")]
    summary = {
        "problems": len(hit),
        "into_the_worlds_obstacles": sum(r["obstacle"] == "world's" for r in hit),
        "solved_with_the_box_attached": len(solved),
        "contacts_with_the_box_attached": sum(r["contacts"] for r in solved),
        "ompl_solved": sum(bool(r.get("ompl_solved")) for r in hit) if with_ompl else None,
        "ompl_contacts": sum(r.get("ompl_contacts", 0) for r in hit) if with_ompl else None,
        "refused": sorted({r["refused"] for r in hit if r.get("refused")}),
        "median_bare_ms": statistics.median(r["bare_ms"] for r in hit) if hit else None,
        "median_held_ms": statistics.median(r["held_ms"] for r in hit) if hit else None,
        "median_hold_ms": statistics.median(r["hold_ms"] for r in hit) if hit else None,
    }
    print_table("problems whose bare path drives the box into something, holding it", hit)
    print_table("summary", [summary])
    write_json("bench_attached", {"args": vars(args), "summary": summary, "rows": rows})


if __name__ == "__main__":
    main()
