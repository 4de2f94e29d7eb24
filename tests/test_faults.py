"""The service under load, killed, and without its router: it stays up and loses nothing."""

import json
import math
import signal
import subprocess
import sys
import threading
import time
from pathlib import Path

import numpy as np
import psutil
from neuroplan.clients import PlannerClient

from .service_proc import free_port, service_output, start_router, start_service, stop, wait_alive

GOAL = [math.radians(170), math.radians(-45), math.radians(80)]



PUBLISHER = Path(__file__).resolve().parent.parent / "benchmarks" / "load_publisher.py"


def _publishers(endpoint, n, seconds, rate):
    return [subprocess.Popen([sys.executable, str(PUBLISHER), endpoint, f"pub{i}", str(seconds),
                              str(rate)], stdout=subprocess.PIPE, text=True) for i in range(n)]


def _same_world(got: dict, want: dict) -> bool:
    return set(got) == set(want) and all(
        np.allclose(got[k]["center"], want[k]["center"]) and
        math.isclose(got[k]["radius"], want[k]["radius"]) for k in want)


def test_burst_of_updates_from_several_publishers(tmp_path):
    port = free_port()
    endpoint = f"tcp/127.0.0.1:{port}"
    proc = start_service(tmp_path, port)
    try:
        wait_alive(proc, endpoint)
        with PlannerClient(connect=[endpoint], timeout=10) as c:
            c.report_state([0.0, 0.0, 0.0])
            c.set_goal(GOAL)
            status_at: list[float] = []
            c.on("status", lambda m: status_at.append(time.monotonic()))
            rss = [psutil.Process(proc.pid).memory_info().rss]
            pubs = _publishers(endpoint, n=3, seconds=10, rate=2000)
            t0 = time.monotonic()
            while any(p.poll() is None for p in pubs):
                rss.append(psutil.Process(proc.pid).memory_info().rss)
                time.sleep(0.5)
            t_end = time.monotonic()
            results = [json.loads(p.stdout.read()) for p in pubs]
            sent = sum(r["sent"] for r in results)
            rate = sent / max(r["seconds"] for r in results)
            want = {k: v for r in results for k, v in r["last"].items()}
            deadline = time.time() + 30
            while not _same_world(c.world()["obstacles"], want):
                assert time.time() < deadline, "the world never reached the last writes"
                time.sleep(0.2)
            settled = time.monotonic() - t_end
            version = c.world()["world_version"]
            paths = c.subscribe("path")
            c.report_state([0.01, 0.0, 0.0])  # a fresh request for the settled world
            p = paths.wait(lambda m: m["world_version"] == version, timeout=30)
            assert np.allclose(p["waypoints"][-1], GOAL)
        in_burst = [t for t in status_at if t0 + 1 <= t <= t_end]
        gaps = np.diff(in_burst)
        growth_mb = (max(rss) - rss[0]) / 2**20
        print(f"\nload: {sent} updates from 3 publishers, {rate:.0f}/s for 10 s; status every "
              f"{np.median(gaps) * 1e3:.0f} ms (max gap {gaps.max() * 1e3:.0f} ms); RSS growth "
              f"{growth_mb:.1f} MiB; world equal to the last writes {settled:.2f} s after the "
              f"burst; a path for world v{version} followed")
        assert rate > 1000, "the publishers did not produce a burst"
        assert len(in_burst) > 5 and gaps.max() < 3.0  # responsive during the burst
        assert growth_mb < 200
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
    stop_writing = threading.Event()
    with PlannerClient(connect=[endpoint], timeout=2) as c:
        c.on("status", lambda m: published.append(m["world_version"]))

        def write():
            k = 0
            while not stop_writing.is_set():
                oid = f"o{k % 5}"
                c.put_obstacle(oid, {"shape": "sphere", "center": [0.6, -0.6, 1.3],
                                     "radius": 0.01 + 0.0001 * k})
                written.setdefault(oid, []).append(k)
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
    top = max([last_version, *published])
    again = start_service(tmp_path, port, extra=["--state-dir", str(state_dir)])
    try:
        wait_alive(again, endpoint)
        with PlannerClient(connect=[endpoint], timeout=5) as c:
            w = c.world()
            goal = c.plan([0.0, 0.0, 0.0], timeout=10)
        assert w["world_version"] >= top
        if w["world_version"] == last_version:
            assert w["obstacles"] == last_world
        for oid, o in w["obstacles"].items():  # a state the writer really produced
            k = round((o["radius"] - 0.01) / 0.0001)
            assert k in written[oid]
            before = last_world.get(oid)
            assert before is None or o["radius"] >= before["radius"]  # never older
        assert np.allclose(goal["waypoints"][-1], [0.5, 0.2, 0.1])  # the goal survived too
        assert "restored world" in service_output(again)
        print(f"\ncrash: last answered v{last_version}, last published v{top}, restored "
              f"v{w['world_version']} with {len(w['obstacles'])} obstacles")
    finally:
        assert stop(again) == 0, service_output(again)


def test_router_restart_and_clients_that_vanish(tmp_path):
    router = f"tcp/127.0.0.1:{free_port()}"
    zenohd = start_router(tmp_path, router)
    proc = start_service(tmp_path, None, extra=["--mode", "client", "--connect", router],
                         listen=False)
    try:
        wait_alive(proc, router)
        with PlannerClient(connect=[router], timeout=5) as c:
            paths = c.subscribe("path")
            c.report_state([0.0, 0.0, 0.0])
            c.set_goal(GOAL)
            paths.wait(lambda m: m["converged"], timeout=60)
        # a client that asks and leaves before the answer
        with PlannerClient(connect=[router], timeout=5) as gone:
            gone.session.get("neuroplan/puma560/plan",
                             payload=json.dumps({"start": [0.1, 0.0, 0.0]}).encode(),
                             handler=lambda reply: None)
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
            c.put_obstacle("after", {"shape": "sphere", "center": [0.6, -0.6, 1.3],
                                     "radius": 0.05})
            p = paths.wait(lambda m: m["world_version"] > version, timeout=60)
            assert np.allclose(p["waypoints"][-1], GOAL)
        out = service_output(proc)
        assert "lost the Zenoh router" in out and out.count("connected to a Zenoh router") >= 2, out
    finally:
        assert stop(proc) == 0, service_output(proc)
        stop(zenohd)
