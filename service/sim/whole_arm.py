"""``neuroplan demo --arm``: the KUKA iiwa from ``pybullet_data`` with all seven joints moving,
its wrist turning between a grasp on one side of a post and one on the other.

Three joints lie on the grid; the other four are carried and turn, along a certified motion,
where the path starts. Writes a Rerun recording, the arm's poses (PyBullet renders) and every
joint's angle along the path and its trajectory, and prints a summary.
"""

from __future__ import annotations

import json
import time
from pathlib import Path

import numpy as np

from neuroplan.service.planning.warm_up import warm_up

JOINTS = [f"lbr_iiwa_joint_{i}" for i in range(1, 8)]
WORLD = {
    "floor": {"shape": "plane", "point": [0.0, 0.0, -0.01], "normal": [0.0, 0.0, 1.0]},
    "table": {"shape": "box", "center": [0.6, 0.0, 0.2], "half_extents": [0.2, 0.5, 0.2]},
    "post": {"shape": "capsule", "p0": [0.55, 0.0, 0.4], "p1": [0.55, 0.0, 1.0], "radius": 0.05},
}
# Two grasps above the table, either side of the post, the wrist turned -84, -75 and 89
# degrees between them (joints 5, 6, 7).
START = [-0.228, 0.896, 1.352, -1.301, 0.527, 1.09, -2.847]
GOAL = [-1.455, 0.165, 1.046, -1.799, -0.942, -0.223, -1.299]
CAMERA = {"eye": (1.7, -1.3, 1.4), "target": (0.3, 0.0, 0.5)}


def _progress(msg: str) -> None:
    print(f"[demo --arm] {msg}", flush=True)


def run_whole_arm_demo(out_dir: str | Path, cells: int, arch: str) -> int:
    import pybullet_data

    from neuroplan.service import Planner
    from neuroplan.service.robot.chain import build_chain
    from neuroplan.service.robot.urdf import load_robot
    from neuroplan.service.view.bullet_world import BulletWorld

    out = Path(out_dir)
    out.mkdir(parents=True, exist_ok=True)
    t0 = time.perf_counter()
    chain = build_chain(
        load_robot(Path(pybullet_data.getDataPath()) / "kuka_iiwa/model.urdf"), planned=JOINTS
    )
    _progress(f"the KUKA iiwa, all seven joints, on a {cells}^3 grid (Taichi {arch})")
    with Planner(chain=chain, cells=cells, arch=arch) as p, BulletWorld(chain, own=p.own) as bullet:
        _progress(
            f"grid joints {', '.join(p.carried.grid_joints)}; carried "
            f"{', '.join(p.carried.carried_joints)}; kernels ready in {warm_up(p):.1f} s"
        )
        p.set_world(WORLD)
        for k, o in WORLD.items():
            bullet.put(k, o)
        start, goal = np.array(START), np.array(GOAL)
        t_plan = time.perf_counter()
        p.set_goal(goal)
        result = p.plan(start, until="converged")
        plan_s = time.perf_counter() - t_plan
        timing = p.trajectory(result.waypoints)
        contacts = bullet.path_contacts(result.waypoints, step=np.radians(0.25))
        files = {
            **_figures(out, p, bullet, result.waypoints, timing),
            "recording": _record(out / "whole-arm.rrd", p, result, timing, plan_s),
        }
        summary = {
            "robot": chain.robot.name,
            "grid_joints": list(p.carried.grid_joints),
            "carried_joints": list(p.carried.carried_joints),
            "reached": result.reached,
            "exact_ends": bool(
                np.array_equal(result.waypoints[0], start)
                and np.array_equal(result.waypoints[-1], goal)
            ),
            "waypoints": len(result.waypoints),
            "plan_s": plan_s,
            "trajectory_s": timing.duration,
            "pybullet_contacts": contacts,
            "seconds": time.perf_counter() - t0,
            "files": files,
        }
    (out / "whole_arm_summary.json").write_text(json.dumps(summary, indent=2))
    _progress(
        f"{'path found' if result.reached else 'NO PATH'}: {summary['waypoints']} waypoints over "
        f"all seven joints in {plan_s:.2f} s, a {timing.duration:.1f} s trajectory, PyBullet "
        f"contacts (obstacles and self, every 0.25 degrees) {contacts}"
    )
    _progress(f"wrote {', '.join(str(out / f) for f in files.values())}")
    return 0 if result.reached and contacts == 0 and summary["exact_ends"] else 1


def _record(path: Path, p, result, timing, plan_s: float) -> str:
    """The world, the cells, the path and the arm playing its trajectory, to a recording."""
    from neuroplan.service.view.rerun_log import RerunView

    view = RerunView(p.chain, p.grid, save=str(path), grid_index=p.carried.grid_index.tolist())
    view.obstacles(p.cspace.obstacles, p.world_version)
    view.cspace(p.occupied, p.world_version)
    view.path(result.waypoints, p.world_version, result.iterations, plan_s * 1e3)
    view.play_trajectory(timing.to_message(), 0.0)
    view.close()
    return path.name


def _figures(out: Path, p, bullet, waypoints: np.ndarray, timing) -> dict[str, str]:
    """Poses along the trajectory, the joints along the path, the trajectory's timing."""
    from neuroplan.service.view.figures import joint_trajectories, pose_sequence, trajectory_timing

    picks = np.linspace(0, len(timing.q) - 1, 6).round().astype(int)
    frames = [(f"t = {timing.t[i]:.1f} s", bullet.render(timing.q[i], **CAMERA)) for i in picks]
    names = tuple(f"q{k}" for k in range(1, 8))
    return {
        "poses": pose_sequence(frames, out / "whole_arm_poses.png").name,
        "joints": joint_trajectories(
            [("all seven joints along the path", waypoints)],
            out / "whole_arm_joints.png",
            joint_names=names,
        ).name,
        "trajectory": trajectory_timing(
            timing,
            p.joint_limits.velocity,
            out / "whole_arm_trajectory.png",
            names,
            title="the whole arm's trajectory",
        ).name,
    }
