"""What carrying joints costs: false occupancy of an interval basis, and how often a turn of the
carried joints at one end certifies.

    python -m benchmarks.bench_carried [--arm panda|kuka] [--problems 30] [--cells 64]

Per problem (a floor, a box and a sphere; start and goal drawn free in the planner's own sphere
model): the share of occupied cells with the carried joints held at the goal's values, and over
5%, 25% and 100% of the interval from the goal's values towards the start's; whether the straight
turn of the carried joints at the start (grid joints still), or at the goal, is certified.
Then, over 600 random configurations, how often the planner's spheres have the arm touch itself
against how often the URDF's meshes do in PyBullet (what its own-link cells cost).
"""

from __future__ import annotations

import argparse
import statistics

import numpy as np

from neuroplan.service import Planner
from neuroplan.service.planning.carried import CarryBasis
from neuroplan.service.robot.chain import build_chain
from neuroplan.service.robot.urdf import load_robot

from .common import print_table, write_json
from .peers_arms import ARMS, FLOOR

WORLD = {
    "floor": FLOOR,
    "box": {"shape": "box", "center": [0.5, 0.3, 0.5], "half_extents": [0.06, 0.06, 0.06]},
    "ball": {"shape": "sphere", "center": [-0.4, 0.4, 0.6], "radius": 0.08},
}
SHARES = (0.05, 0.25, 1.0)


def main() -> None:
    ap = argparse.ArgumentParser()
    ap.add_argument("--arm", choices=sorted(ARMS), default="kuka")
    ap.add_argument("--problems", type=int, default=30)
    ap.add_argument("--cells", type=int, default=64)
    args = ap.parse_args()
    urdf, joints = ARMS[args.arm]
    rng = np.random.default_rng(5)
    rows = []
    with Planner(chain=build_chain(load_robot(urdf), planned=joints), cells=args.cells) as p:
        p.set_world(WORLD)
        model, c = p.ends.model(), p.carried

        def free() -> np.ndarray:
            while True:
                q = rng.uniform(p.lower, p.upper)
                if model.contact(q) is None:
                    return q

        for k in range(args.problems):
            start, goal = free(), free()
            turned_start = c.compose(c.grid_part(start), c.carried_part(goal))
            turned_goal = c.compose(c.grid_part(goal), c.carried_part(start))
            row = {
                "problem": k,
                "turn_at_start": model.contact(turned_start) is None
                and model.segment_free(start, turned_start),
                "turn_at_goal": model.contact(turned_goal) is None
                and model.segment_free(turned_goal, goal),
            }
            if k < 5:  # the occupancy of each basis: a full rasterization each
                p.set_goal(goal)
                row["occupied_held"] = float(p.occupied.mean())
                cs, cg = c.carried_part(start), c.carried_part(goal)
                for share in SHARES:
                    p.bases.use(CarryBasis.spanning(cg, cg + share * (cs - cg)))
                    row[f"occupied_interval_{share:g}"] = float(p.occupied.mean())
            rows.append(row)
        own = _self_contact_shares(p, rng)
    summary = {
        "problems": len(rows),
        "turn_at_start_certified": sum(r["turn_at_start"] for r in rows),
        "turn_at_goal_certified": sum(r["turn_at_goal"] for r in rows),
        "either_certified": sum(r["turn_at_start"] or r["turn_at_goal"] for r in rows),
        "occupied_held_median": statistics.median(r["occupied_held"] for r in rows[:5]),
        **{
            f"occupied_interval_{s:g}_median": statistics.median(
                r[f"occupied_interval_{s:g}"] for r in rows[:5]
            )
            for s in SHARES
        },
        **own,
    }
    print_table(
        f"{args.arm}: carried joints, held or over an interval",
        [{"metric": k, "value": v} for k, v in summary.items()],
    )
    write_json(f"bench_carried_{args.arm}", {"args": vars(args), "rows": rows, "summary": summary})


def _self_contact_shares(p: Planner, rng: np.random.Generator) -> dict:
    from neuroplan.service.planning.sphere_model import SphereModel
    from neuroplan.service.view.bullet_world import BulletWorld

    model = SphereModel(p.chain, {}, own=p.own)
    measured = SphereModel(p.chain, {}, own=p.own, meshes=p.cspace.meshes)  # what ends use
    qs = rng.uniform(p.lower, p.upper, (600, p.dof))
    spheres = [model.contact(q) is not None for q in qs]
    planner = [measured.contact(q) is not None for q in qs]
    with BulletWorld(p.chain, own=p.own) as bullet:
        meshes = []
        for q in qs:
            bullet.set_configuration(q)
            meshes.append(bullet.in_self_contact())
    return {
        "self_contact_share_spheres": float(np.mean(spheres)),
        "self_contact_share_planner": float(np.mean(planner)),
        "self_contact_share_meshes": float(np.mean(meshes)),
        "self_contact_missed_by_spheres": int(np.sum(np.array(meshes) & ~np.array(spheres))),
        "self_contact_missed_by_planner": int(np.sum(np.array(meshes) & ~np.array(planner))),
    }


if __name__ == "__main__":
    main()
