"""``neuroplan demo`` end to end, as a user runs it, with every output file checked."""

import json
import subprocess
import sys

import numpy as np
from PIL import Image

from neuroplan.clients.scenarios import seed_scenario
from neuroplan.service.bullet import BulletWorld


def test_demo_writes_figures_and_a_complete_summary(tmp_path, puma):
    out = tmp_path / "demo"
    proc = subprocess.run([sys.executable, "-m", "neuroplan.clients.cli", "demo", "--out",
                           str(out)], capture_output=True, text=True, timeout=900)
    assert proc.returncode == 0, proc.stdout + proc.stderr
    assert "moving obstacle: reached the goal" in proc.stdout
    for name in ("fig2_joint_trajectories.png", "fig3_arm_poses.png"):
        image = np.asarray(Image.open(out / name).convert("L"), dtype=float)
        assert image.shape[0] > 200 and image.std() > 10, f"{name} looks blank"
    summary = json.loads((out / "summary.json").read_text())
    assert [r["scenario"] for r in summary["runs"]] == ["seed-free", "seed"]
    for run in summary["runs"]:
        assert run["reached"] and run["pybullet_contacts"] == 0
        assert run["iterations_to_valid"] <= run["iterations_to_converge"]
    assert summary["moving_obstacle"]["reached"]
    assert summary["moving_obstacle"]["pybullet_contacts"] == 0
    # independent re-check of the written obstacle path
    sc = seed_scenario()
    with BulletWorld(puma) as bullet:
        for k, v in sc.obstacles.items():
            bullet.put(k, v)
        path = np.radians(np.array(summary["runs"][1]["waypoints_deg"]))
        assert bullet.path_contacts(path) == 0
