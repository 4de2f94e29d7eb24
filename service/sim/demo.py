"""``neuroplan demo``: the seed scenario without and with obstacles, end to end in one process."""

from __future__ import annotations

import json
import logging
import time
from dataclasses import dataclass
from pathlib import Path
from typing import TYPE_CHECKING

import numpy as np

from neuroplan.clients.scenarios import Scenario, seed_scenario
from neuroplan.service.cspace.grid import DEFAULT_CELLS
from neuroplan.service.planning.warm_up import warm_up
from neuroplan.service.robot.urdf import DEFAULT_ROBOT
from neuroplan.service.sim.pick_place import run_pick_and_place

if TYPE_CHECKING:
    from neuroplan.service.planning.result import PlanResult
    from neuroplan.service.planning.trajectory import Trajectory

log = logging.getLogger(__name__)


def _progress(msg: str) -> None:
    print(f"[demo] {msg}", flush=True)


def run_demo(
    out_dir: str | Path = "neuroplan-demo", cells: int = DEFAULT_CELLS, arch: str = "cpu"
) -> int:
    from neuroplan.service import Planner
    from neuroplan.service.view.bullet_world import BulletWorld
    from neuroplan.service.view.figures import pose_sequence
    from neuroplan.service.view.rerun_log import RerunView

    out = Path(out_dir)
    out.mkdir(parents=True, exist_ok=True)
    t_start = time.perf_counter()
    _progress(
        f"starting Taichi ({arch}) and the PUMA 560 planner on a {cells}^3 grid "
        "(first run compiles kernels, later runs use the offline cache)"
    )
    planner = Planner(DEFAULT_ROBOT, cells=cells, arch=arch)
    # Compiling is not planning: every kernel the runs use is compiled (or loaded from the
    # offline cache) before anything is timed.
    compile_s = warm_up(planner)
    _progress(f"kernels ready in {compile_s:.1f} s")
    recording = out / "neuroplan-demo.rrd"
    view = RerunView(
        planner.chain,
        planner.grid,
        save=str(recording),
        grid_index=planner.carried.grid_index.tolist(),
    )
    playback_t = 0.0
    runs: list[Run] = []
    with BulletWorld(planner.chain, own=planner.own) as bullet:
        for with_obstacles in (False, True):
            run = _static_run(planner, bullet, view, seed_scenario(with_obstacles), playback_t)
            playback_t = run.playback_end + 1.0
            runs.append(run)
        frames = _poses_along(bullet, runs[1].result.waypoints)
        moving = _moving_obstacle(planner, bullet, view, playback_t)
        carried, carry_frames, _ = run_pick_and_place(
            planner, bullet, view, view.cursor + 1.0, _progress
        )
    view.close()
    files = {**_figures(out, planner, runs, frames), "recording": recording.name}
    files["fig5"] = pose_sequence(carry_frames, out / "fig5_pick_and_place.png").name
    summary = {
        "robot": DEFAULT_ROBOT,
        "grid": list(planner.grid.cells),
        "seconds": time.perf_counter() - t_start,
        "kernels_ready_s": compile_s,  # compiling or loading kernels, before any timing
        "runs": [r.summary for r in runs],
        "moving_obstacle": moving,
        "pick_and_place": carried,
        "files": files,
    }
    (out / "summary.json").write_text(json.dumps(summary, indent=2))
    planner.close()
    _print_table([r.summary for r in runs])
    figures = ", ".join(str(out / files[f]) for f in ("fig2", "fig3", "fig4", "fig5"))
    _progress(f"wrote {figures} and {out / 'summary.json'} in {summary['seconds']:.1f} s")
    _progress(f"open the recording with: rerun {recording}")
    _progress(
        f"or serve it to a browser: rerun --serve-web {recording}  "
        "(then open http://localhost:9090)"
    )
    ok = (
        all(r.summary["reached"] and r.summary["pybullet_contacts"] == 0 for r in runs)
        and moving["reached"]
        and moving["pybullet_contacts"] == 0
        and carried["reached"]
        and carried["pybullet_contacts"] == 0
    )
    return 0 if ok else 1


@dataclass
class Run:
    """One static scenario: the planner's result, its trajectory, and the summary's row."""

    result: PlanResult
    timing: Trajectory
    summary: dict
    playback_end: float  # where its playback ends on the recording's timeline


def _static_run(planner, bullet, view, sc: Scenario, playback_t: float) -> Run:
    """Plan one seed scenario to convergence, check it in PyBullet, log it to Rerun."""
    t0 = time.perf_counter()
    change = planner.set_world(sc.obstacles)
    raster_s = time.perf_counter() - t0
    planner.set_goal(sc.goal)
    result = planner.plan(sc.start, until="converged")
    for k in list(bullet.bodies):
        bullet.remove(k)
    for k, v in sc.obstacles.items():
        bullet.put(k, v)
    contacts = bullet.path_contacts(result.waypoints)
    view.obstacles(planner.cspace.obstacles, planner.world_version)
    view.cspace(planner.occupied, planner.world_version)
    view.path(  # planned to convergence: its iterations and time, from the change
        result.waypoints, planner.world_version, result.iterations, result.timings["evolve"] * 1e3
    )
    head = int(result.cells[-1][0])
    view.activity_slice(planner.field.encoded_slice(head), planner.floor, result.iterations, head)
    timing = planner.trajectory(result.waypoints)
    playback_end, _ = view.play_trajectory(timing.to_message(), playback_t)
    row = {
        "scenario": sc.name,
        "obstacles": len(sc.obstacles),
        "occupied_fraction": float(planner.occupied.mean()),
        "rasterize_ms": raster_s * 1e3,
        "changed_cells": int(change.occupied.size + change.freed.size),
        "reached": result.reached,
        "path_cells": len(result.cells),
        "path_length_rad": result.length,
        "iterations_to_valid": result.iterations_to_valid,
        "iterations_to_converge": result.iterations,
        "converged": result.converged,
        "evolve_ms": result.timings["evolve"] * 1e3,
        "pybullet_contacts": contacts,
        "waypoints_deg": np.degrees(result.waypoints).round(3).tolist(),
        "trajectory_s": timing.duration,
        "trajectory_samples": len(timing.t),
    }
    _progress(
        f"{sc.name}: {'path found' if result.reached else 'NO PATH'} with "
        f"{row['path_cells']} cells, length {result.length:.3f} rad, valid after "
        f"{result.iterations_to_valid} iterations, converged after "
        f"{result.iterations} ({row['evolve_ms']:.0f} ms), PyBullet contacts {contacts}"
    )
    return Run(result, timing, row, playback_end)


def _poses_along(bullet, path: np.ndarray, n: int = 6) -> list[tuple[str, np.ndarray]]:
    """Fig. 3's frames: n poses along the path, rendered by PyBullet, titled in degrees."""
    picks = np.linspace(0, len(path) - 1, n).round().astype(int)
    return [
        (f"{np.degrees(path[i]).round(0).astype(int).tolist()} deg", bullet.render(path[i]))
        for i in picks
    ]


def _figures(out: Path, planner, runs: list[Run], frames) -> dict[str, str]:
    """The paper's Fig. 2 and 3, and the obstacle path's timing (fig4); their file names."""
    from neuroplan.service.view.figures import joint_trajectories, pose_sequence, trajectory_timing

    fig2 = joint_trajectories(
        [
            ("(a) without obstacles", runs[0].result.waypoints),
            ("(b) with the open box and the plane", runs[1].result.waypoints),
        ],
        out / "fig2_joint_trajectories.png",
    )
    fig3 = pose_sequence(frames, out / "fig3_arm_poses.png")
    fig4 = trajectory_timing(
        runs[1].timing, planner.joint_limits.velocity, out / "fig4_trajectory.png"
    )
    return {"fig2": fig2.name, "fig3": fig3.name, "fig4": fig4.name}


def _moving_obstacle(planner, bullet, view, t0: float) -> dict:
    """The seed's dynamic claim: a sphere crosses the way while the arm moves; the planner
    replans (warm) from the arm's configuration every 0.1 s step."""
    from neuroplan.clients.scenarios import seed_crossing
    from neuroplan.service.sim.arm import follow

    sc = seed_scenario(False)
    planner.set_world({})
    for k in list(bullet.bodies):
        bullet.remove(k)
    _progress(
        "moving obstacle: a 8 cm sphere crosses the arm's way while it follows each new "
        "path's trajectory, replanning every 0.1 s"
    )
    track = seed_crossing()
    last = {"version": -1}

    def record(step, path):
        view.at(playback=t0 + step.t)
        view.arm_pose(step.q)
        if step.world_version != last["version"]:
            last["version"] = step.world_version
            view.obstacles(planner.cspace.obstacles, step.world_version)
            view.path(path, step.world_version, step.iterations or 0, step.replan_ms)

    result = follow(planner, sc.start, sc.goal, track, bullet=bullet, dt=0.1, on_step=record)
    replan = [s.replan_ms for s in result.steps[1:]]
    out = {
        "reached": result.reached,
        "steps": len(result.steps),
        "pybullet_contacts": result.collisions,
        "held_steps": sum(s.held for s in result.steps),
        "world_versions": len({s.world_version for s in result.steps}),
        "replan_ms_median": float(np.median(replan)) if replan else 0.0,
        "replan_ms_max": float(np.max(replan)) if replan else 0.0,
        "trajectory_deg": np.degrees(result.trajectory).round(3).tolist(),
    }
    _progress(
        f"moving obstacle: {'reached the goal' if result.reached else 'DID NOT REACH'} "
        f"in {out['steps']} steps, {out['pybullet_contacts']} contacts, replanning "
        f"median {out['replan_ms_median']:.1f} ms, max {out['replan_ms_max']:.1f} ms"
    )
    return out


def _print_table(rows: list[dict]) -> None:
    cols = [
        ("scenario", "scenario", "{}"),
        ("obstacles", "obst", "{}"),
        ("path_cells", "cells", "{}"),
        ("path_length_rad", "length", "{:.3f}"),
        ("iterations_to_valid", "it.valid", "{}"),
        ("iterations_to_converge", "it.conv", "{}"),
        ("evolve_ms", "ms", "{:.0f}"),
        ("pybullet_contacts", "contacts", "{}"),
    ]
    print("  ".join(f"{h:>10}" for _, h, _ in cols))
    for r in rows:
        print("  ".join(f"{fmt.format(r[k]):>10}" for k, _, fmt in cols))
