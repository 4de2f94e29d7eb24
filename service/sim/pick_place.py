"""The demo's pick and place: the arm grasps a box, carries it past a post only the box would
hit, and lets go of it on another table; the same problem planned bare shows what holding it
changes. In process, on the demo's planner, checked in PyBullet with the box on the flange."""

from __future__ import annotations

import time
from collections.abc import Callable
from typing import TYPE_CHECKING

import numpy as np

from neuroplan.clients.scenarios import pick_and_place
from neuroplan.service.cspace.held import parse_attached, placed

# looking at the post from outside the arm's reach, the tables to either side
EYE, TARGET = (2.4, 0.0, 0.9), (0.4, -0.1, 0.4)

if TYPE_CHECKING:
    from neuroplan.service.planning.planner import Planner
    from neuroplan.service.view.bullet_world import BulletWorld
    from neuroplan.service.view.rerun_log import RerunView


def run_pick_and_place(
    planner: Planner,
    bullet: BulletWorld,
    view: RerunView,
    t0: float,
    progress: Callable[[str], None],
) -> tuple[dict, list, float]:
    """The scenario's summary, PyBullet's frames along the held path (for a figure) and where
    its playback ends on the recording's timeline."""
    sc = pick_and_place()
    held = parse_attached(sc.object_id, sc.held)
    for k in list(bullet.bodies):
        bullet.remove(k)
    for k, o in sc.obstacles.items():
        bullet.put(k, o)
    progress(
        "pick and place: a 10 x 10 x 40 cm box hangs from the flange; a post stands in its way "
        "but below the arm's"
    )
    planner.set_world(dict(sc.obstacles))  # the bare arm: the box is ignored
    planner.set_goal(sc.place)
    bare = planner.plan(sc.pick, until="converged")
    bullet.attach(held)
    bare_hits = bullet.path_contacts(bare.waypoints)
    planner.set_world({**sc.obstacles, sc.object_id: sc.at_pick})  # the box on its table
    t = time.perf_counter()
    planner.hold((held,), dict(sc.obstacles))  # grasped: it leaves the world
    hold_ms = (time.perf_counter() - t) * 1e3
    view.obstacles(planner.cspace.obstacles, planner.world_version)
    view.held({k: a.to_message() for k, a in planner.attached.items()}, planner.world_version)
    planner.set_goal(sc.place)
    result = planner.plan(sc.pick, until="converged")
    contacts = bullet.path_contacts(result.waypoints)
    view.path(
        result.waypoints, planner.world_version, result.iterations, result.timings["evolve"] * 1e3
    )
    timing = planner.trajectory(result.waypoints)
    end, _ = view.play_trajectory(timing.to_message(), t0, bullet)
    picks = np.linspace(0, len(result.waypoints) - 1, 5).round().astype(int)
    frames = [
        (
            f"{np.degrees(q).round(0).astype(int).tolist()} deg",
            bullet.render(q, eye=EYE, target=TARGET),
        )
        for q in result.waypoints[picks]
    ]
    put_back = placed(held, planner.chain.link_frames(np.array(sc.place))[held.link])
    planner.hold((), {**planner.cspace.obstacles, sc.object_id: put_back})  # let go
    bullet.detach(sc.object_id)
    bullet.put(sc.object_id, put_back)
    view.obstacles(planner.cspace.obstacles, planner.world_version)
    view.held({}, planner.world_version)
    out = {
        "reached": result.reached,
        "pybullet_contacts": contacts,  # arm or box, along the held path
        "bare_path_box_contacts": bare_hits,  # the bare arm's path, the box on the flange
        "hold_ms": hold_ms,
        "evolve_ms": result.timings["evolve"] * 1e3,
        "length_rad": result.length,
        "bare_length_rad": bare.length,
        "placed_at": [round(v, 4) for v in put_back["center"]],
        "waypoints_deg": np.degrees(result.waypoints).round(3).tolist(),
    }
    progress(
        f"pick and place: bare path drives the box into something in {bare_hits} sampled "
        f"configurations; holding it: {'path found' if result.reached else 'NO PATH'}, "
        f"length {result.length:.2f} rad against {bare.length:.2f}, PyBullet contacts "
        f"{contacts}; box placed at {out['placed_at']}"
    )
    return out, frames, end
