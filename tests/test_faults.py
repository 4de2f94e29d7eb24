"""The service under load, killed, and without its router: it stays up and loses nothing."""

import json
import signal
import threading
import time

import numpy as np
import pytest

from neuroplan.clients import OutcomeTimeout, PlannerClient, PlannerUnavailable
from neuroplan.service.robot.chain import build_chain
from neuroplan.service.robot.geometry import quat_matrix
from neuroplan.service.robot.urdf import load_robot
from neuroplan.service.view.bullet_world import BulletWorld

from .support.load import burst
from .support.scenarios import SEED_GOAL as GOAL
from .support.scenarios import SMALL_SPHERE
from .support.service_proc import (
    free_port,
    service_output,
    start_router,
    start_service,
    stop,
    wait_alive,
)

pytestmark = pytest.mark.slow  # runs the service (or the demo) as a process


def test_burst_of_updates_from_several_publishers(tmp_path):
    """3 publisher processes x 2000 obstacle puts/s for 10 s (``benchmarks/bench_load.py``
    measures the same at 64^3): responsive, bounded, and the last writes all applied."""
    port = free_port()
    endpoint = f"tcp/127.0.0.1:{port}"
    proc = start_service(tmp_path, port)
    try:
        wait_alive(proc, endpoint)
        row = burst(endpoint, proc.pid, publishers=3, rate=2000, seconds=10)
        print(f"\nload: {row}")
        assert row["sent_per_s"] > 1000, "the publishers did not produce a burst"
        assert row["status_messages"] > 5 and row["status_gap_max_ms"] < 3000  # responsive
        assert row["rss_growth_mib"] < 200
        assert row["path_reaches_goal"]  # burst() raised if the world missed a last write
        assert proc.poll() is None
    finally:
        assert stop(proc) == 0, service_output(proc)


def test_kill_9_during_updates_loses_no_published_version(tmp_path):
    port = free_port()
    endpoint = f"tcp/127.0.0.1:{port}"
    state_dir = tmp_path / "state"
    proc = start_service(tmp_path, port, extra=["--state-dir", str(state_dir)])
    wait_alive(proc, endpoint)
    seen = []  # (world_version, obstacles) the service answered before it died
    published = []  # world versions it published on status
    written: dict[str, list[int]] = {}
    acknowledged: list[int] = []  # world versions of the writes the service accepted
    stop_writing = threading.Event()
    with PlannerClient(connect=[endpoint], timeout=2) as c:
        c.on("status", lambda m: published.append(m["world_version"]))

        def write():
            k = 0
            while not stop_writing.is_set():
                oid = f"o{k % 5}"
                written.setdefault(oid, []).append(k)  # produced, whatever becomes of it
                try:
                    outcome = c.put_obstacle(
                        oid,
                        {
                            "shape": "sphere",
                            "center": [0.6, -0.6, 1.3],
                            "radius": 0.01 + 0.0001 * k,
                        },
                    )
                except (PlannerUnavailable, OutcomeTimeout):  # gone: no outcome for this one
                    return
                acknowledged.append(outcome["world_version"])
                k += 1
                time.sleep(0.004)

        writer = threading.Thread(target=write)
        writer.start()
        c.set_goal([0.5, 0.2, 0.1], goal_id="kept")
        t0 = time.time()
        while time.time() - t0 < 3.0:
            w = c.world()
            seen.append((w["world_version"], w["obstacles"]))
            time.sleep(0.05)
        proc.send_signal(signal.SIGKILL)  # mid-stream
        proc.wait(timeout=10)
        stop_writing.set()
        writer.join()
    last_version, last_world = seen[-1]
    top = max([last_version, *published, *acknowledged])
    again = start_service(tmp_path, port, extra=["--state-dir", str(state_dir)])
    try:
        wait_alive(again, endpoint)
        with PlannerClient(connect=[endpoint], timeout=5) as c:
            w = c.world()
            goal = c.plan([0.0, 0.0, 0.0], timeout=10)
        assert w["world_version"] >= top  # nothing acknowledged, answered or published is lost
        if w["world_version"] == last_version:
            assert w["obstacles"] == last_world
        for oid, o in w["obstacles"].items():  # a state the writer really produced
            k = round((o["radius"] - 0.01) / 0.0001)
            assert k in written[oid]
            before = last_world.get(oid)
            assert before is None or o["radius"] >= before["radius"]  # never older
        assert np.allclose(goal["waypoints"][-1], [0.5, 0.2, 0.1])  # the goal survived too
        assert "restored world" in service_output(again)
        print(
            f"\ncrash: last answered v{last_version}, last published v{top}, restored "
            f"v{w['world_version']} with {len(w['obstacles'])} obstacles"
        )
    finally:
        assert stop(again) == 0, service_output(again)


def test_router_restart_and_clients_that_vanish(tmp_path):
    router = f"tcp/127.0.0.1:{free_port()}"
    zenohd = start_router(tmp_path, router)
    proc = start_service(
        tmp_path, None, extra=["--mode", "client", "--connect", router], listen=False
    )
    try:
        wait_alive(proc, router)
        with PlannerClient(connect=[router], timeout=5) as c:
            paths = c.subscribe("path")
            c.report_state([0.0, 0.0, 0.0])
            c.set_goal(GOAL)
            paths.wait(lambda m: m["converged"], timeout=60)
        # a client that asks and leaves before the answer
        with PlannerClient(connect=[router], timeout=5) as gone:
            gone.session.get(
                "neuroplan/puma560/plan",
                payload=json.dumps({"start": [0.1, 0.0, 0.0]}).encode(),
                handler=lambda reply: None,
            )
        stop(zenohd)  # the router goes away ...
        time.sleep(2.0)
        assert proc.poll() is None
        zenohd = start_router(tmp_path, router)  # ... and comes back on the same endpoint
        with PlannerClient(connect=[router], timeout=5) as c:
            deadline = time.time() + 60
            while not c.alive(timeout=1.0):
                assert time.time() < deadline, service_output(proc)
            paths = c.subscribe("path")
            version = c.world()["world_version"]
            c.put_obstacle("after", SMALL_SPHERE)
            p = paths.wait(lambda m: m["world_version"] > version, timeout=60)
            assert np.allclose(p["waypoints"][-1], GOAL)
        out = service_output(proc)
        assert "lost the Zenoh router" in out and out.count("connected to a Zenoh router") >= 2, out
    finally:
        assert stop(proc) == 0, service_output(proc)
        stop(zenohd)


def test_what_the_arm_holds_survives_a_restart(tmp_path):
    """Attached over Zenoh, kept by ``--state-dir`` across a stop, placed after the restart."""
    port = free_port()
    endpoint = f"tcp/127.0.0.1:{port}"
    state_dir = str(tmp_path / "state")
    box = {"shape": "box", "center": [0.21, 0.0, 0.0], "half_extents": [0.2, 0.05, 0.05]}
    proc = start_service(tmp_path, port, extra=["--state-dir", state_dir])
    try:
        wait_alive(proc, endpoint)
        with PlannerClient(connect=[endpoint], timeout=10) as c:
            c.put_obstacle("box", {**box, "center": [0.8, -0.15, 0.4]})
            outcome = c.attach("box", "flange", box)
            held = c.world()
    finally:
        assert stop(proc) == 0, service_output(proc)
    assert "box" not in held["obstacles"] and held["attached"]["box"]["link"] == "flange"
    again = start_service(tmp_path, port, extra=["--state-dir", state_dir])
    try:
        wait_alive(again, endpoint)
        with PlannerClient(connect=[endpoint], timeout=10) as c:
            back = c.world()
            c.report_state([0.0, 0.0, 0.0])
            c.detach("box")
            placed = c.world()["obstacles"]["box"]
    finally:
        assert stop(again) == 0, service_output(again)
    assert back["attached"] == held["attached"]
    assert back["world_version"] == held["world_version"] == outcome["world_version"]
    with BulletWorld(build_chain(load_robot("puma560"))) as bullet:  # PyBullet's flange at zero
        bullet.set_configuration(np.zeros(3))
        pos, orn = bullet.link_pose("flange")
    want = np.array(pos) + quat_matrix(orn) @ np.array(box["center"])
    assert np.linalg.norm(np.array(placed["center"]) - want) < 0.01
