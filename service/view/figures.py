"""PNG figures (matplotlib, no display needed)."""

from __future__ import annotations

from pathlib import Path

import matplotlib

matplotlib.use("Agg")
import matplotlib.pyplot as plt
import numpy as np


def joint_trajectories(
    panels: list[tuple[str, np.ndarray]], path: Path, joint_names=("θ1", "θ2", "θ3")
) -> Path:
    """The seed's Fig. 2: each joint's angle (degrees) along the path, one panel per run."""
    fig, axes = plt.subplots(
        1, len(panels), figsize=(5.5 * len(panels), 4), sharey=True, squeeze=False
    )
    for ax, (title, waypoints) in zip(axes[0], panels, strict=True):
        deg = np.degrees(waypoints)
        seg = np.linalg.norm(np.diff(waypoints, axis=0), axis=1)
        s = np.concatenate([[0.0], np.cumsum(seg)])
        for k in range(deg.shape[1]):
            ax.plot(s, deg[:, k], marker=".", markersize=3, label=joint_names[k])
        ax.set_title(title)
        ax.set_xlabel("path length in joint space (rad)")
        ax.grid(alpha=0.3)
    axes[0][0].set_ylabel("joint angle (deg)")
    axes[0][0].legend()
    fig.tight_layout()
    fig.savefig(path, dpi=120)
    plt.close(fig)
    return path


def pose_sequence(frames: list[tuple[str, np.ndarray]], path: Path) -> Path:
    """The seed's Fig. 3: the arm at successive configurations along the path."""
    fig, axes = plt.subplots(1, len(frames), figsize=(2.6 * len(frames), 2.4), squeeze=False)
    for ax, (title, image) in zip(axes[0], frames, strict=True):
        ax.imshow(image)
        ax.set_title(title, fontsize=8)
        ax.axis("off")
    fig.tight_layout()
    fig.savefig(path, dpi=120)
    plt.close(fig)
    return path


def trajectory_timing(
    trajectory,
    velocity_limits: np.ndarray,
    path: Path,
    joint_names=("θ1", "θ2", "θ3"),
    title: str = "trajectory along the obstacle path",
) -> Path:
    """Joint positions and velocities over time along one trajectory, the velocity limits
    drawn: what a controller is asked to follow."""
    fig, (pos, vel) = plt.subplots(2, 1, figsize=(8, 5.5), sharex=True)
    colours = plt.rcParams["axes.prop_cycle"].by_key()["color"]
    for k in range(trajectory.q.shape[1]):
        c = colours[k % len(colours)]
        pos.plot(trajectory.t, np.degrees(trajectory.q[:, k]), color=c, label=joint_names[k])
        vel.plot(trajectory.t, trajectory.qd[:, k], color=c, label=joint_names[k])
        for sign in (-1, 1):
            vel.axhline(sign * velocity_limits[k], color=c, linestyle="--", linewidth=0.8)
    pos.set_ylabel("joint angle (deg)")
    vel.set_ylabel("joint velocity (rad/s)\n(dashed: limits)")
    vel.set_xlabel("time (s)")
    pos.set_title(f"{title}: {trajectory.duration:.2f} s")
    pos.legend(loc="best")
    for ax in (pos, vel):
        ax.grid(alpha=0.3)
    fig.tight_layout()
    fig.savefig(path, dpi=120)
    plt.close(fig)
    return path
