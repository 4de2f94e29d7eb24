"""``neuroplan demo`` end to end, as a user runs it, with every output file checked."""

import json
import subprocess
import sys

import numpy as np
import pytest
from PIL import Image

from neuroplan.clients.scenarios import pick_and_place, seed_scenario
from neuroplan.service.cspace.held import parse_attached
from neuroplan.service.view.bullet_world import BulletWorld

from .support.rrd import assert_laid_out, column, entities

pytestmark = pytest.mark.slow  # runs the service (or the demo) as a process


@pytest.fixture(scope="module")
def demo(tmp_path_factory):
    """One run of ``neuroplan demo`` as a user types it, shared by the checks below."""
    out = tmp_path_factory.mktemp("demo") / "out"
    proc = subprocess.run(
        [sys.executable, "-m", "neuroplan.service.cli", "demo", "--out", str(out)],
        capture_output=True,
        text=True,
        timeout=900,
    )
    assert proc.returncode == 0, proc.stdout + proc.stderr
    return out, proc


def test_demo_writes_figures_and_a_complete_summary(demo, puma):
    out, proc = demo
    assert "moving obstacle: reached the goal" in proc.stdout
    for name in ("fig2_joint_trajectories.png", "fig3_arm_poses.png", "fig5_pick_and_place.png"):
        image = np.asarray(Image.open(out / name).convert("L"), dtype=float)
        assert image.shape[0] > 200 and image.std() > 10, f"{name} looks blank"
    summary = json.loads((out / "summary.json").read_text())
    assert [r["scenario"] for r in summary["runs"]] == ["seed-free", "seed"]
    for run in summary["runs"]:
        assert run["reached"] and run["pybullet_contacts"] == 0
        assert run["iterations_to_valid"] <= run["iterations_to_converge"]
    assert summary["moving_obstacle"]["reached"]
    assert summary["moving_obstacle"]["pybullet_contacts"] == 0
    carried = summary["pick_and_place"]
    assert carried["reached"] and carried["pybullet_contacts"] == 0
    assert carried["bare_path_box_contacts"] > 0  # the bare arm's path would hit with the box
    # independent re-check of the written obstacle path
    sc = seed_scenario()
    with BulletWorld(puma) as bullet:
        for k, v in sc.obstacles.items():
            bullet.put(k, v)
        path = np.radians(np.array(summary["runs"][1]["waypoints_deg"]))
        assert bullet.path_contacts(path) == 0
    # and of the held path, the box on the flange
    pp = pick_and_place()
    with BulletWorld(puma) as bullet:
        for k, v in pp.obstacles.items():
            bullet.put(k, v)
        bullet.attach(parse_attached(pp.object_id, pp.held))
        held_path = np.radians(np.array(carried["waypoints_deg"]))
        assert bullet.path_contacts(held_path) == 0
        np.testing.assert_allclose(held_path[[0, -1]], [pp.pick, pp.place], atol=1e-4)


def test_demo_recording_reads_back(demo):
    out, _ = demo
    summary = json.loads((out / "summary.json").read_text())
    ents = entities(out / summary["files"]["recording"])
    for name in (
        "/world/arm/link2",
        "/cspace/occupied",
        "/cspace/path",
        "/joints/q1",
        "/world/end_effector_path",
        "/metrics/first_valid_iterations",
        "/world/obstacles/plane",
        "/cspace/log_activity_slice",
        "/world/arm/flange/held/box",
    ):
        assert name in ents, name
    assert_laid_out(out / summary["files"]["recording"])
    # the arm moves over playback time
    translations = np.array(column(ents["/world/arm/link3"], "Transform3D:translation"))
    assert len(translations) > 50 and np.ptp(translations, axis=0).max() > 0.3
    # the obstacle path in the recording is the one the demo reports
    strips = [s for row in column(ents["/cspace/path"], "LineStrips3D:strips") for s in row]
    want = np.array(summary["runs"][1]["waypoints_deg"])
    assert any(
        len(s) == len(want) and np.allclose(np.array(s), want, atol=1e-2)  # float32
        for s in strips
    )
    # obstacles as the world holds them
    wall = seed_scenario().obstacles["open_box_ylo"]
    centres = column(ents["/world/obstacles/open_box_ylo"], "Boxes3D:centers")
    np.testing.assert_allclose(np.array(centres[0]).reshape(3), wall["center"], atol=1e-6)
