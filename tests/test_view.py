"""Rerun streaming and PyBullet playback: the service's recording read back, the safety monitor."""

import socket
import time
import urllib.request

import numpy as np
import pytest

from neuroplan.clients import PlannerClient
from neuroplan.service.cspace.grid import Grid
from neuroplan.service.view.live_view import LiveView, ViewSettings

from .support.rrd import assert_laid_out, column, entities, rows_with
from .support.scenarios import SEED_GOAL as GOAL
from .support.scenarios import SMALL_SPHERE as BALL
from .support.service_proc import free_port, service_output, start_service, stop, wait_alive

pytestmark = pytest.mark.slow  # runs the service (or the demo) as a process

PORT = 17620
ENDPOINT = f"tcp/127.0.0.1:{PORT}"
SHELF = {
    "shape": "box",
    "center": [-0.3, -0.7, 0.8],
    "half_extents": [0.2, 0.1, 0.05],
    "quat": [0, 0, 0.3826834, 0.9238795],
}


def test_service_recording_reads_back(tmp_path):
    rrd = tmp_path / "serve.rrd"
    proc = start_service(
        tmp_path, PORT, extra=["--rerun-save", str(rrd)], settings={"playback_speed": 3.0}
    )
    try:
        wait_alive(proc, ENDPOINT)
        with PlannerClient(connect=[ENDPOINT], timeout=5.0) as c:
            paths = c.subscribe("path")
            c.report_state([0.0, 0.0, 0.0])
            c.set_world({"ball": BALL, "shelf": SHELF})
            c.set_goal(GOAL)
            last = paths.wait(lambda m: m["converged"], timeout=60)
            world = c.world()
            occupied, version = c.cspace()
    finally:
        assert stop(proc) == 0, service_output(proc)
    assert "recording to" in service_output(proc)
    ents = entities(rrd)
    for name in (
        "/world/arm/link2",
        "/cspace/occupied",
        "/cspace/path",
        "/joints/q3",
        "/world/end_effector_path",
        "/metrics/first_valid_ms",
        "/metrics/world_version",
        "/metrics/mu",
        "/cspace/log_activity_slice",
        "/world/obstacles/ball",
    ):
        assert name in ents, name
    # the last path in the recording is the last one published, in degrees
    strips = [
        s
        for _, row in rows_with(ents["/cspace/path"], "LineStrips3D:strips", "wall_time")
        for s in row
    ]
    np.testing.assert_allclose(np.array(strips[-1]), np.degrees(last["waypoints"]), atol=1e-3)
    # one time-to-first-valid-path per change (world version, goal), not one per improvement
    firsts = column(ents["/metrics/first_valid_ms"], "Scalars:scalars")
    changes = {
        (version, tuple(np.round(strip[-1], 6)))
        for version, row in rows_with(ents["/cspace/path"], "LineStrips3D:strips", "world_version")
        for strip in row
    }
    assert len(firsts) == len(changes) >= 1 and len(strips) > len(changes)  # improvements too
    # the occupancy logged for the world version the path was planned for
    occ_rows = rows_with(ents["/cspace/occupied"], "Points3D:positions", "world_version")
    assert occ_rows[-1][0] == version == world["world_version"]
    assert len(occ_rows[-1][1]) == int(occupied.sum())
    # obstacles as the world holds them
    centres = column(ents["/world/obstacles/ball"], "Ellipsoids3D:centers")
    np.testing.assert_allclose(np.array(centres[-1]).reshape(3), BALL["center"], atol=1e-6)
    quats = column(ents["/world/obstacles/shelf"], "Boxes3D:quaternions")
    np.testing.assert_allclose(np.array(quats[-1]).reshape(4), SHELF["quat"], atol=1e-6)
    # the arm moves over playback time and ends where the path ends (PyBullet's poses)
    moves = rows_with(ents["/world/arm/flange"], "Transform3D:translation", "playback")
    xyz = np.array([np.array(r[1]).reshape(3) for r in moves])
    assert len(xyz) > 10 and np.ptp(xyz, axis=0).max() > 0.3
    from neuroplan.service.robot.chain import build_chain
    from neuroplan.service.robot.urdf import load_robot

    chain = build_chain(load_robot("puma560"))
    np.testing.assert_allclose(
        xyz[-1], chain.link_frames(np.array(GOAL))["flange"][:3, 3], atol=1e-4
    )
    # the joints follow the arm on the same timeline, ending at the goal
    q3 = rows_with(ents["/joints/q3"], "Scalars:scalars", "playback")
    assert len(q3) == len(moves)
    np.testing.assert_allclose(np.array(q3[-1][1]).reshape(-1)[0], np.degrees(GOAL[2]), atol=1e-3)
    assert_laid_out(rrd)


def _path_through(obstacle_centre_q):
    return np.array(
        [np.array(obstacle_centre_q) - 0.5, obstacle_centre_q, np.array(obstacle_centre_q) + 0.5]
    )


def test_playback_monitor_reports_contacts_and_no_playback_turns_it_off(tmp_path, puma):
    grid = Grid.for_chain(puma, 16)
    q_mid = np.array([0.3, 0.4, 0.2])
    hand = puma.link_frames(q_mid)["flange"][:3, 3]
    ball = {"shape": "sphere", "center": hand.tolist(), "radius": 0.1}
    found = []
    view = LiveView(
        puma, grid, ViewSettings(save=str(tmp_path / "a.rrd"), speed=2.0), on_contact=found.append
    )
    view.world(1, {"ball": ball}, {}, np.zeros(grid.cells, bool))
    view.path(
        {
            "seq": 7,
            "world_version": 1,
            "waypoints": _path_through(q_mid).tolist(),
            "iterations": 3,
            "planned_ms": 1.0,
        }
    )
    clear = np.array([[0.0, -0.5, 0.0], [0.0, -0.4, 0.0]])  # far from the ball
    view.path(
        {
            "seq": 8,
            "world_version": 1,
            "waypoints": clear.tolist(),
            "iterations": 3,
            "planned_ms": 1.0,
        }
    )
    view.close()
    # seq 7 was superseded by seq 8 before the worker reached it, or was played: either way
    # the monitor never reports the clear path
    assert not [c for c in found if c.seq == 8]
    assert all(c.obstacles == ["ball"] for c in found)

    found.clear()
    view = LiveView(
        puma, grid, ViewSettings(save=str(tmp_path / "b.rrd"), speed=2.0), on_contact=found.append
    )
    view.world(1, {"ball": ball}, {}, np.zeros(grid.cells, bool))
    view.path(
        {
            "seq": 9,
            "world_version": 1,
            "waypoints": _path_through(q_mid).tolist(),
            "iterations": 3,
            "planned_ms": 1.0,
        }
    )
    view.close()
    assert len(found) == 1 and found[0].seq == 9 and found[0].obstacles == ["ball"]
    assert np.linalg.norm(np.array(found[0].q) - q_mid) < 0.5

    view = LiveView(
        puma,
        grid,
        ViewSettings(save=str(tmp_path / "c.rrd"), playback=False),
        on_contact=found.append,
    )
    view.world(1, {"ball": ball}, {}, np.zeros(grid.cells, bool))
    view.path(
        {
            "seq": 10,
            "world_version": 1,
            "waypoints": _path_through(q_mid).tolist(),
            "iterations": 3,
            "planned_ms": 1.0,
        }
    )
    view.close()
    assert len(found) == 1  # nothing new
    ents = entities(tmp_path / "c.rrd")
    assert "/cspace/path" in ents
    assert not rows_with(ents.get("/world/arm/link2", []), "Transform3D:translation", "playback")


def test_serve_hosts_the_web_viewer_and_grpc(puma):
    grid = Grid.for_chain(puma, 16)
    web, grpc = free_port(), free_port()
    view = LiveView(
        puma, grid, ViewSettings(serve=True, web_port=web, grpc_port=grpc, playback=False)
    )
    try:
        assert view.viewer_url.startswith(f"http://localhost:{web}/")
        assert f":{grpc}" in view.grpc_uri
        deadline = time.time() + 20
        while True:
            try:
                page = urllib.request.urlopen(f"http://127.0.0.1:{web}/", timeout=2).read()
                break
            except OSError:
                assert time.time() < deadline, "web viewer did not answer"
                time.sleep(0.2)
        assert b"<html" in page.lower() or b"<!doctype" in page.lower()
        with socket.create_connection(("127.0.0.1", grpc), timeout=2):
            pass
    finally:
        view.close()


def test_view_process_does_not_outlive_a_killed_service(tmp_path):
    """kill -9 of the service must not leave its view process holding the Rerun ports."""
    import psutil

    port, web, grpc = free_port(), free_port(), free_port()
    ports = ["--rerun-serve", "--rerun-web-port", str(web), "--rerun-grpc-port", str(grpc)]
    proc = start_service(tmp_path, port, extra=ports)
    wait_alive(proc, f"tcp/127.0.0.1:{port}")
    _wait_for_line(proc, "Rerun web viewer at")  # the view process is up
    children = psutil.Process(proc.pid).children(recursive=True)
    assert children
    proc.kill()
    proc.wait(timeout=10)
    _, alive = psutil.wait_procs(children, timeout=10)
    assert not alive, [c.cmdline() for c in alive]
    again = start_service(tmp_path, port, extra=ports)  # the same ports are free again
    try:
        wait_alive(again, f"tcp/127.0.0.1:{port}")
        _wait_for_line(again, "Rerun web viewer at")
    finally:
        assert stop(again) == 0, service_output(again)


def _wait_for_line(proc, text: str, timeout: float = 60.0) -> None:
    """The view opens after the Zenoh session is up, so alive comes first."""
    deadline = time.time() + timeout
    while text not in service_output(proc):
        assert proc.poll() is None and time.time() < deadline, service_output(proc)
        time.sleep(0.1)


def test_the_playback_monitor_and_the_recording_follow_a_held_object(tmp_path, puma):
    """A ball where the held box's far end passes, clear of the bare arm: the monitor reports
    the box touching it, and the recording holds the box under its link."""
    grid = Grid.for_chain(puma, 16)
    q_mid = np.array([0.3, 0.4, 0.2])
    T = puma.link_frames(q_mid)["flange"]
    ball = {
        "shape": "sphere",
        "center": (T[:3, :3] @ [0, 0, 0.35] + T[:3, 3]).tolist(),
        "radius": 0.03,
    }
    held = {
        "link": "flange",
        "shape": "box",
        "center": [0, 0, 0.2],
        "half_extents": [0.05, 0.05, 0.2],
    }
    found = []
    rrd = tmp_path / "held.rrd"
    view = LiveView(puma, grid, ViewSettings(save=str(rrd), speed=2.0), on_contact=found.append)
    view.world(1, {"ball": ball}, {"box": held}, np.zeros(grid.cells, bool))
    path = {"seq": 3, "world_version": 1, "iterations": 3, "planned_ms": 1.0}
    view.path({**path, "waypoints": _path_through(q_mid).tolist()})
    view.close()
    assert found and all(c.obstacles == ["attached/box"] for c in found)
    assert "/world/arm/flange/held/box" in entities(rrd)


def test_a_pose_goal_shows_its_target_and_the_solution_reached(tmp_path, puma):
    grid = Grid.for_chain(puma, 16)
    q = np.array([0.3, 0.4, 0.2])
    target = puma.link_frames(q)["flange"][:3, 3]
    request = {
        "pose": {"link": "flange", "position": target.tolist(), "quat": [0, 0, 0, 1]},
        "tolerance": {"position": 0.005, "angle": 0.05},
    }
    rrd = tmp_path / "pose.rrd"
    view = LiveView(puma, grid, ViewSettings(save=str(rrd), playback=False))
    view.world(1, {}, {}, np.zeros(grid.cells, bool))
    path = {"seq": 1, "world_version": 1, "iterations": 3, "planned_ms": 1.0}
    view.path(
        {
            **path,
            "waypoints": [[0.0, 0.0, 0.0], q.tolist()],
            "goal": q.tolist(),
            "goal_pose": request,
        }
    )
    view.close()
    ents = entities(rrd)
    points = column(ents["/world/goal_pose/target"], "Points3D:positions")
    np.testing.assert_allclose(np.array(points[-1]).reshape(-1, 3)[0], target, atol=1e-5)
    reached = column(ents["/world/goal_pose/reached"], "Points3D:positions")
    np.testing.assert_allclose(np.array(reached[-1]).reshape(-1, 3)[0], target, atol=1e-5)
    assert "/world/goal_pose/target_axes" in ents
