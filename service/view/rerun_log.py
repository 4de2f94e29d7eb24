"""What the planner does, as a Rerun recording: workspace, configuration space, field, paths.

Every entity path is named here, once. Large logs (the occupancy) are written only when the
world changes; the arm's link transforms go on the ``playback`` timeline, field metrics on
``iteration``, path samples on ``waypoint``, and every log carries Rerun's wall-clock time.
"""

from __future__ import annotations

import time
from collections.abc import Sequence

import numpy as np
import rerun as rr

from neuroplan.service.cspace.grid import Grid
from neuroplan.service.cspace.obstacles import parse_obstacle
from neuroplan.service.robot.chain import PlanningChain
from neuroplan.service.robot.geometry import Box, Capsule, Cylinder, Sphere

OBSTACLES = "world/obstacles"
ARM = "world/arm"
EE_PATH = "world/end_effector_path"
GOAL_POSE = "world/goal_pose"  # a pose goal: the target and where the chosen solution puts it
OCCUPIED = "cspace/occupied"
JOINT_PATH = "cspace/path"
ACTIVITY = "cspace/log_activity_slice"
JOINTS = tuple(f"joints/q{k}" for k in range(1, 8))
# Per change of the world or the goal, its first valid path: how long it took (from the change's
# arrival) and the field's iteration count then. Later paths of the same change only improve it.
METRIC_ITERATIONS = "metrics/first_valid_iterations"
METRIC_REPLAN_MS = "metrics/first_valid_ms"
METRIC_WORLD_VERSION = "metrics/world_version"
METRIC_FIELD_ITERATION = "metrics/field_iteration"
METRIC_MU = "metrics/mu"
ACTIVITY_Q1 = "metrics/activity_slice_q1_deg"
WALL_TIME = "wall_time"
PLAYBACK = "playback"  # seconds of arm motion along the paths, one after another

OBSTACLE_COLOR = (220, 70, 60, 160)
HELD_COLOR = (240, 175, 50, 255)


class RerunView:
    def __init__(
        self,
        chain: PlanningChain,
        grid: Grid,
        save: str | None = None,
        app: str = "neuroplan",
        sinks: Sequence = (),
        grid_index: Sequence[int] | None = None,
    ):
        """``chain``: every joint a path moves; ``grid_index``: which of them the grid's
        axes are (the configuration-space view shows those)."""
        from neuroplan.service.view.blueprint import layout

        self.chain, self.grid = chain, grid
        self.grid_index = np.arange(chain.dof) if grid_index is None else np.array(grid_index)
        self.rec = rr.RecordingStream(app)
        if sinks:
            self.rec.set_sinks(*sinks)
        elif save:
            self.rec.save(save)
        self.cursor = 0.0  # playback seconds reached so far
        self._change: tuple | None = None  # (world version, goal) of the last path
        self._held_paths: set[str] = set()  # entities of the objects the arm holds
        reach = float(np.linalg.norm(chain.sphere_centers(np.zeros(chain.dof)), axis=1).max())
        self.rec.send_blueprint(layout(reach))
        self._static_arm()

    def close(self) -> None:
        """Flush and finish the sinks (a file gets its footer, a gRPC server stops)."""
        self.rec.flush()
        self.rec.disconnect()

    # ------------------------------------------------------------------ workspace
    def _static_arm(self) -> None:
        for i, col in enumerate(self.chain.robot.collisions):
            path = f"{ARM}/{col.link}/geometry_{i}"
            T = col.origin
            self.rec.log(path, rr.Transform3D(translation=T[:3, 3], mat3x3=T[:3, :3]), static=True)
            shape = col.shape
            arch: rr.Capsules3D | rr.Ellipsoids3D | rr.Boxes3D
            if isinstance(shape, (Cylinder, Capsule)):
                arch = rr.Capsules3D(
                    lengths=[shape.length],
                    radii=[shape.radius],
                    translations=[[0, 0, -shape.length / 2]],
                )
            elif isinstance(shape, Sphere):
                arch = rr.Ellipsoids3D(half_sizes=[[shape.radius] * 3])
            elif isinstance(shape, Box):
                arch = rr.Boxes3D(half_sizes=[[s / 2 for s in shape.size]])
            else:
                continue
            self.rec.log(path, arch, static=True)

    def at(self, cursor: bool = True, **times) -> None:
        """Log on exactly these timelines, plus wall-clock time (set_time is sticky), and, with
        ``cursor``, at the playback time the arm has reached: the world, the configuration
        space and the metrics show on the playback timeline where they happened."""
        self.rec.reset_time()
        self.rec.set_time(WALL_TIME, timestamp=time.time())
        if cursor and PLAYBACK not in times:
            times[PLAYBACK] = self.cursor
        for name, value in times.items():
            if name == PLAYBACK:
                self.rec.set_time(name, duration=value)
            else:
                self.rec.set_time(name, sequence=value)

    def arm_pose(self, q: np.ndarray) -> dict[str, np.ndarray]:
        frames = self.chain.link_frames(q)
        for link, T in frames.items():
            self.rec.log(f"{ARM}/{link}", rr.Transform3D(translation=T[:3, 3], mat3x3=T[:3, :3]))
        return frames

    def link_poses(self, poses: dict[str, tuple[np.ndarray, np.ndarray]]) -> None:
        """Link frames as PyBullet has them (position, quaternion x, y, z, w)."""
        for link, (pos, quat) in poses.items():
            self.rec.log(
                f"{ARM}/{link}",
                rr.Transform3D(translation=pos, quaternion=rr.Quaternion(xyzw=quat)),
            )

    def obstacles(self, obstacles: dict, version: int) -> None:
        self.at(world_version=version)
        self.rec.log(OBSTACLES, rr.Clear(recursive=True))
        for oid, o in obstacles.items():
            m = o.to_message() if hasattr(o, "to_message") else o
            self._shape(f"{OBSTACLES}/{oid}", m, OBSTACLE_COLOR)

    def held(self, attached: dict[str, dict], version: int) -> None:
        """What the arm holds, each under its link's entity: in the link's frame, it moves
        with the arm wherever the link's pose is logged."""
        self.at(world_version=version)
        for path in self._held_paths - {f"{ARM}/{m['link']}/held/{k}" for k, m in attached.items()}:
            self.rec.log(path, rr.Clear(recursive=True))
        self._held_paths = set()
        for oid, m in attached.items():
            path = f"{ARM}/{m['link']}/held/{oid}"
            self._shape(path, m, HELD_COLOR)
            self._held_paths.add(path)

    def _shape(self, path: str, m: dict, color) -> None:
        """One obstacle message's geometry at ``path``."""
        if m["shape"] == "box":
            self.rec.log(
                path,
                rr.Boxes3D(
                    centers=[m["center"]],
                    half_sizes=[m["half_extents"]],
                    quaternions=[m["quat"]],
                    colors=[color],
                ),
            )
        elif m["shape"] == "sphere":
            self.rec.log(
                path,
                rr.Ellipsoids3D(
                    centers=[m["center"]],
                    half_sizes=[[m["radius"]] * 3],
                    colors=[color],
                ),
            )
        elif m["shape"] == "capsule":
            p0, p1 = np.array(m["p0"]), np.array(m["p1"])
            self.rec.log(path, rr.LineStrips3D([[p0, p1]], radii=[m["radius"]], colors=[color]))
        elif m["shape"] == "points":
            self.rec.log(path, rr.Points3D(m["points"], radii=[m["radius"]], colors=[color]))
        elif m["shape"] == "voxels":  # the occupied voxels as boxes
            centres = parse_obstacle(m, max_points=1 << 62).primitives[:, 1:4]
            half = [[m["resolution"] / 2] * 3]
            self.rec.log(path, rr.Boxes3D(centers=centres, half_sizes=half * len(centres)))
        elif m["shape"] == "plane":  # a 2 m square patch of the plane
            n = np.array(m["normal"])
            u = np.cross(n, [0, 0, 1] if abs(n[2]) < 0.9 else [1, 0, 0])
            u /= np.linalg.norm(u)
            v = np.cross(n, u)
            c = np.array(m["point"])
            corners = [c + a * u + b * v for a, b in ((-1, -1), (1, -1), (1, 1), (-1, 1), (-1, -1))]
            self.rec.log(path, rr.LineStrips3D([corners], colors=[color]))

    # ------------------------------------------------------------------ configuration space
    def cspace(self, occupied: np.ndarray, version: int) -> None:
        """Occupied cell centres in degrees (only on world changes: it is the big one)."""
        self.at(world_version=version)
        cells = np.argwhere(occupied)
        self.rec.log(
            OCCUPIED,
            rr.Points3D(
                np.degrees(self.grid.centre(cells)), radii=[0.8], colors=[(120, 120, 140, 60)]
            ),
        )

    def activity_slice(self, s: np.ndarray, floor: float, iteration: int, q1_index: int) -> None:
        """log10 of the activity on the q1 slice (encoded state ``s``, q2 x q3) through the path
        head: an image, since the activity spans thousands of decades."""
        self.at(iteration=iteration)
        q1 = self.grid.lower[0] + (q1_index + 0.5) * self.grid.widths[0]
        self.rec.log(ACTIVITY_Q1, rr.Scalars([float(np.degrees(q1))]))
        with np.errstate(invalid="ignore"):
            log10 = np.where(s > 0, (s + floor) / np.log(10), np.nan)
        self.rec.log(
            ACTIVITY,
            rr.Tensor(
                np.nan_to_num(log10, nan=np.nanmin(log10) if np.isfinite(log10).any() else 0.0),
                dim_names=["q2", "q3"],
            ),
        )

    # ------------------------------------------------------------------ paths
    def path(
        self, waypoints: np.ndarray, world_version: int, iterations: int, planned_ms: float
    ) -> None:
        """A path, in C-space and as the end effector's; ``iterations`` and ``planned_ms``
        (since its change arrived) go to the metrics for the first path of each change only."""
        self.at(world_version=world_version, iteration=iterations)
        self.rec.log(
            JOINT_PATH,
            rr.LineStrips3D(
                [np.degrees(np.asarray(waypoints)[:, self.grid_index])],
                radii=[0.6],
                colors=[(40, 160, 255)],
            ),
        )
        tip = self.chain.tip
        ee = np.array([self.chain.link_frames(q)[tip][:3, 3] for q in waypoints])
        self.rec.log(EE_PATH, rr.LineStrips3D([ee], radii=[0.006], colors=[(40, 160, 255)]))
        change = (world_version, tuple(np.round(waypoints[-1], 9)))
        if change != self._change:
            self._change = change
            self.rec.log(METRIC_ITERATIONS, rr.Scalars([float(iterations)]))
            self.rec.log(METRIC_REPLAN_MS, rr.Scalars([float(planned_ms)]))
        self.rec.log(METRIC_WORLD_VERSION, rr.Scalars([float(world_version)]))
        for k, q in enumerate(waypoints):  # the seed's Fig. 2, on its own timeline
            self.at(cursor=False, waypoint=k)
            for name, v in zip(JOINTS, np.degrees(q), strict=False):
                self.rec.log(name, rr.Scalars([float(v)]))

    def goal_pose(self, request: dict, solution: np.ndarray, world_version: int) -> None:
        """A pose goal: its target (a point, with its frame's axes when it has an
        orientation) and the link where the path's end, the solution chosen, puts it."""
        from neuroplan.service.robot.geometry import quat_matrix

        self.at(world_version=world_version)
        pose = request["pose"]
        target = np.asarray(pose["position"], dtype=float)
        reached = self.chain.link_frames(np.asarray(solution))[pose["link"]]
        self.rec.log(
            f"{GOAL_POSE}/target", rr.Points3D([target], radii=[0.015], colors=[(250, 60, 200)])
        )
        if "quat" in pose:
            axes = quat_matrix(pose["quat"]).T * 0.1
            rgb = [(230, 40, 40), (40, 200, 40), (40, 80, 230)]
            self.rec.log(
                f"{GOAL_POSE}/target_axes",
                rr.Arrows3D(origins=[target] * 3, vectors=axes, colors=rgb),
            )
        label = f"solution {np.degrees(solution).round(1).tolist()} deg"
        self.rec.log(
            f"{GOAL_POSE}/reached",
            rr.Points3D([reached[:3, 3]], radii=[0.01], colors=[(40, 160, 255)], labels=[label]),
        )

    def status(self, status: dict) -> None:
        """The planner's field iteration count and mu, on wall-clock time only."""
        self.at()
        self.rec.log(METRIC_FIELD_ITERATION, rr.Scalars([float(status["iteration"])]))
        self.rec.log(METRIC_MU, rr.Scalars([float(status["mu"])]))

    def play_trajectory(self, timing: dict, t0: float, bullet=None) -> tuple[float, list]:
        """The arm along a trajectory message in time (its samples), from ``t0`` on the
        playback timeline; returns the end time and, per sample in contact, (seconds into the
        trajectory, obstacle ids)."""
        contacts = []
        for t, q in zip(timing["t"], timing["q"], strict=True):
            hits = self.frame(t0 + t, np.asarray(q), bullet)
            if hits:
                contacts.append((t, hits))
        return t0 + float(timing["t"][-1]), contacts

    def frame(self, t: float, q: np.ndarray, bullet=None) -> list[str]:
        """The arm at ``q``, ``t`` seconds into the playback timeline: its joints and link
        poses (PyBullet's, with a BulletWorld, which also checks the pose for contact: the
        obstacle ids it touches)."""
        self.cursor = max(self.cursor, t)
        self.at(playback=t)
        for name, v in zip(JOINTS, np.degrees(q), strict=False):
            self.rec.log(name, rr.Scalars([float(v)]))
        if bullet is None:
            self.arm_pose(q)
            return []
        hits = bullet.contacts(q)  # poses the PyBullet arm at q
        self.link_poses(bullet.link_poses())
        return [oid for oid, _ in hits]
