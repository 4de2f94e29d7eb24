"""Pose goals: inverse kinematics per robot, then every solution in the field at once against
OMPL planning to one solution, as a MoveIt user gets by default.

    python -m benchmarks.bench_pose_goals [--worlds 8] [--problems 3] [--panda 8] [--cells 64]

* Inverse kinematics (``robot.ik``: PyBullet's solver on the path's joints, 32 seeds): 30 poses
  of random configurations each, the PUMA 560's flange by position, the KUKA iiwa's link 7
  and the Franka Panda's hand by full pose (all seven joints): how often a solution is found,
  how many distinct ones, the time per pose.
* PUMA 560 position goals for the flange in random worlds (a floor and four obstacles within
  reach, peers_arms.reach_world): a start and a goal configuration drawn clear, the goal's
  flange position the target. "One solution" is the solution nearest the start (where a
  solver seeded at the arm's state lands), planned to by OMPL's RRTConnect + simplifier;
  neuroplan gets every solution as targets. Every second problem puts a 9 cm sphere on that
  solution's elbow where the other solutions and the start stay clear (the nearest solution
  blocked, another free). Ends checked with PyBullet's forward kinematics (5 mm), paths every
  0.25 degrees per joint.
* Franka Panda full poses of its hand, all seven joints (three on the grid, four carried), in
  the same kind of world: reached within 5 mm and 0.05 rad, contacts.
"""

from __future__ import annotations

import argparse
import statistics
import time

import numpy as np
from scipy.spatial.transform import Rotation

from neuroplan.service import Planner, PlanningError
from neuroplan.service.planning.goal import PoseSolutions
from neuroplan.service.planning.warm_up import warm_up
from neuroplan.service.robot.chain import build_chain
from neuroplan.service.robot.ik import InverseKinematics, PoseTarget
from neuroplan.service.robot.urdf import load_robot
from neuroplan.service.view.bullet_world import BulletWorld

from .bench_peers import mirror
from .common import print_table, write_json
from .peers_arms import ARMS, clear, contacts_along, ompl_rrt, reach_world

LINKS = {"puma": "flange", "kuka": "lbr_iiwa_link_7", "panda": "panda_hand"}


def chain_of(robot: str):
    if robot == "puma":
        return build_chain(load_robot("puma560"))
    urdf, joints = ARMS[robot]
    return build_chain(load_robot(str(urdf)), planned=joints)


def target_of(chain, q, link: str, full: bool) -> PoseTarget:
    F = chain.link_frames(q)[link]
    return PoseTarget(link, F[:3, 3], Rotation.from_matrix(F[:3, :3]).as_quat() if full else None)


def ik_table(rng) -> list[dict]:
    rows = []
    for robot in ("puma", "kuka", "panda"):
        chain = chain_of(robot)
        ik = InverseKinematics(chain)
        found, ms = [], []
        for q in rng.uniform(chain.lower, chain.upper, (30, chain.dof)):
            t0 = time.perf_counter()
            found.append(len(ik.solve(target_of(chain, q, LINKS[robot], robot != "puma"))))
            ms.append((time.perf_counter() - t0) * 1e3)
        ik.close()
        rows.append(
            {
                "robot": robot,
                "link": LINKS[robot],
                "goal": "position" if robot == "puma" else "pose",
                "solved": f"{sum(n > 0 for n in found)}/30",
                "median_solutions": statistics.median(found),
                "median_ms": statistics.median(ms),
            }
        )
    return rows


def reached(bullet: BulletWorld, q, target: PoseTarget) -> bool:
    """Whether PyBullet's forward kinematics puts the link within the target's tolerance."""
    from neuroplan.service.robot.geometry import quat_matrix

    bullet.set_configuration(np.asarray(q))
    pos, orn = bullet.link_pose(target.link)
    F = np.eye(4)
    F[:3, :3], F[:3, 3] = quat_matrix(orn), pos
    return target.met(F)


def ours(p: Planner, bullet, world, start, solutions, target: PoseTarget) -> dict:
    """neuroplan to every solution at once: reached (PyBullet's forward kinematics), contacts."""
    pose = {"link": target.link, "position": target.position.tolist()}
    if target.quat is not None:
        pose["quat"] = target.quat.tolist()
    t0 = time.perf_counter()
    try:
        p.set_world(world)
        p.set_goal(PoseSolutions(tuple(solutions), {"pose": pose}))
        r = p.plan(start)
    except PlanningError as exc:
        return {"ours_ok": False, "ours_refused": type(exc).__name__}
    out = {"ours_ok": r.reached, "ours_ms": (time.perf_counter() - t0) * 1e3}
    if r.reached:
        out["ours_at_pose"] = reached(bullet, r.waypoints[-1], target)
        out["ours_contacts"] = contacts_along(bullet, r.waypoints)
    return out


def one_solution(p: Planner, bullet, start, first) -> dict:
    """OMPL to the one solution a MoveIt user gets (None: it collides)."""
    path, seconds = (
        (None, 0.0) if first is None else ompl_rrt(bullet, p.lower, p.upper, start, first)
    )
    row = {"ompl_ok": path is not None, "ompl_ms": seconds * 1e3}
    if path is not None:
        row["ompl_contacts"] = contacts_along(bullet, path)
    return row


def draw(p: Planner, bullet, ik, rng, link: str, full: bool):
    """A world, a start and a goal configuration drawn clear, and the goal's link pose's
    solutions; None when the draw gives none."""
    world = reach_world(rng)
    mirror(bullet, world)
    drawn = [q for q in rng.uniform(p.lower, p.upper, (400, p.dof)) if clear(bullet, q)]
    if len(drawn) < 2:
        return None
    start, goal = drawn[:2]
    target = target_of(p.chain, goal, link, full)
    solutions = ik.solve(target)
    return (world, start, target, solutions) if solutions else None


def puma_problem(p, bullet, ik, rng, block: bool) -> dict | None:
    """Every second problem: a sphere on the elbow of the solution nearest the start."""
    drawn = draw(p, bullet, ik, rng, "flange", False)
    if drawn is None:
        return None
    world, start, target, solutions = drawn
    first = min(solutions, key=lambda s: float(np.linalg.norm(s - start)))
    if block:
        elbow = p.chain.link_frames(first)["link3"][:3, 3]
        world = {**world, "block": {"shape": "sphere", "center": elbow.tolist(), "radius": 0.09}}
        mirror(bullet, world)
        others = [s for s in solutions if s is not first and clear(bullet, s)]
        if not clear(bullet, start) or not others:
            return None
    free = [s for s in solutions if clear(bullet, s)]
    row = {"kind": "blocked" if block else "random", "solutions": len(solutions)}
    row["first_free"] = any(s is first for s in free)
    row["another_free"] = any(s is not first for s in free)
    row.update(one_solution(p, bullet, start, first if row["first_free"] else None))
    return {**row, **ours(p, bullet, world, start, solutions, target)}


def panda_problem(p, bullet, ik, rng) -> dict | None:
    """A full pose of the hand; the solutions the arm can hold (PyBullet, itself too)."""
    drawn = draw(p, bullet, ik, rng, "panda_hand", True)
    if drawn is None:
        return None
    world, start, target, solutions = drawn
    solutions = [s for s in solutions if clear(bullet, s)]
    if not solutions:
        return None
    first = min(solutions, key=lambda s: float(np.linalg.norm(s - start)))
    row = {"solutions": len(solutions), **one_solution(p, bullet, start, first)}
    return {**row, **ours(p, bullet, world, start, solutions, target)}


def _median(values: list[float]) -> float | None:
    return statistics.median(values) if values else None


def main() -> None:
    from ompl import util as ou

    ou.setLogLevel(ou.LOG_WARN)
    ap = argparse.ArgumentParser(description=__doc__.split("\n")[0])
    ap.add_argument("--worlds", type=int, default=8)
    ap.add_argument("--problems", type=int, default=3)
    ap.add_argument("--panda", type=int, default=8)
    ap.add_argument("--cells", type=int, default=64)
    ap.add_argument("--seed", type=int, default=7)
    args = ap.parse_args()
    rng = np.random.default_rng(args.seed)
    iks = ik_table(rng)
    print_table("inverse kinematics (PyBullet's solver, 32 seeds)", iks)
    puma_rows: list[dict] = []
    chain = chain_of("puma")
    with Planner(chain=chain, cells=args.cells) as p, BulletWorld(chain) as bullet:
        warm_up(p)
        ik = InverseKinematics(chain)
        while len(puma_rows) < args.worlds * args.problems:
            row = puma_problem(p, bullet, ik, rng, block=len(puma_rows) % 2 == 1)
            if row is not None:
                puma_rows.append(row)
                print(f"puma {len(puma_rows)}: {row}", flush=True)
    panda_rows: list[dict] = []
    chain = chain_of("panda")
    with Planner(chain=chain, cells=args.cells) as p, BulletWorld(chain, own=p.own) as bullet:
        warm_up(p)
        ik = InverseKinematics(chain)
        while len(panda_rows) < args.panda:
            row = panda_problem(p, bullet, ik, rng)
            if row is not None:
                panda_rows.append(row)
                print(f"panda {len(panda_rows)}: {row}", flush=True)
    contested = [
        r for r in puma_rows if not (r["first_free"] and r["ompl_ok"]) and r["another_free"]
    ]
    summary = {
        "puma_problems": len(puma_rows),
        "puma_ours_reached": sum(bool(r.get("ours_at_pose")) for r in puma_rows),
        "puma_ours_contacts": sum(r.get("ours_contacts", 0) for r in puma_rows),
        "puma_ompl_one_solution_reached": sum(r["ompl_ok"] for r in puma_rows),
        "first_blocked_another_free": len(contested),
        "of_those_ours_reached": sum(bool(r.get("ours_at_pose")) for r in contested),
        "of_those_ompl_reached": sum(r["ompl_ok"] for r in contested),
        "puma_median_ours_ms": _median([r["ours_ms"] for r in puma_rows if "ours_ms" in r]),
        "puma_median_ompl_ms": _median([r["ompl_ms"] for r in puma_rows if r["ompl_ok"]]),
        "panda_problems": len(panda_rows),
        "panda_ours_reached_pose": sum(bool(r.get("ours_at_pose")) for r in panda_rows),
        "panda_ours_contacts": sum(r.get("ours_contacts", 0) for r in panda_rows),
        "panda_ompl_one_solution_reached": sum(r["ompl_ok"] for r in panda_rows),
        "panda_median_ours_ms": _median([r["ours_ms"] for r in panda_rows if "ours_ms" in r]),
        "panda_median_ompl_ms": _median([r["ompl_ms"] for r in panda_rows if r["ompl_ok"]]),
    }
    print_table("PUMA 560 position goals", puma_rows)
    print_table("Franka Panda full poses", panda_rows)
    print_table("summary", [summary])
    write_json(
        "bench_pose_goals",
        {"args": vars(args), "ik": iks, "summary": summary, "puma": puma_rows, "panda": panda_rows},
    )


if __name__ == "__main__":
    main()
