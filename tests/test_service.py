"""The service as a separate process, driven over real Zenoh sessions on loopback."""

import json
import math
import subprocess
import sys
import time

import numpy as np
import psutil
import pytest

from neuroplan.clients import PlannerClient, PlannerError, PlannerUnavailable

from .support.scenarios import SEED_GOAL as GOAL
from .support.scenarios import SMALL_SPHERE as SMALL
from .support.service_proc import free_port, service_output, start_service, stop, wait_alive

pytestmark = pytest.mark.slow  # runs the service (or the demo) as a process

PORT = free_port()
ENDPOINT = f"tcp/127.0.0.1:{PORT}"


@pytest.fixture(scope="module")
def service(tmp_path_factory):
    proc = start_service(tmp_path_factory.mktemp("svc"), PORT)
    wait_alive(proc, ENDPOINT)
    yield proc
    stop(proc)


@pytest.fixture
def client(service):
    with PlannerClient(connect=[ENDPOINT], timeout=5.0) as c:
        c.set_world({})
        c.clear_goal()
        c.report_state([0.0, 0.0, 0.0])
        time.sleep(0.2)
        yield c


def test_config_world_cspace_queries(client):
    cfg = client.config()
    assert cfg["robot"] == "puma560" and cfg["protocol"] == 1
    assert cfg["joints"] == ["joint1", "joint2", "joint3"] and cfg["cells"] == [16, 16, 16]
    assert "<robot" in cfg["urdf"] and len(cfg["lower"]) == 3
    v0 = client.world()["world_version"]
    client.put_obstacle("ball", SMALL)
    w = client.world()  # a query sees the writes sent before it
    assert w["world_version"] == v0 + 1 and w["obstacles"]["ball"]["shape"] == "sphere"
    occ, version = client.cspace()
    assert occ.shape == (16, 16, 16) and version == v0 + 1 and 0 < occ.mean() < 1
    client.remove_obstacle("ball")  # DELETE
    w = client.world()
    assert "ball" not in w["obstacles"] and w["world_version"] == v0 + 2
    assert client.cspace()[0].sum() == 0


def test_a_fresh_client_is_heard_at_once_and_in_the_order_it_wrote(service):
    """What every CLI command does: open a session, write, leave. A Zenoh put from a session
    that has not yet learnt the service's subscriptions goes nowhere, and the service's
    callbacks must not reorder one client's messages (a world PUT supersedes waiting
    obstacle writes, so an obstacle written after it must arrive after it)."""
    for k in range(25):
        radius = 0.01 + 0.001 * k
        with PlannerClient(connect=[ENDPOINT], timeout=5.0) as c:
            c.set_world({"w": {**SMALL, "radius": radius}})
            c.put_obstacle("after", {**SMALL, "center": [0.6, 0.6, 1.3]})
            c.remove_obstacle("w")
            c.put_obstacle("w2", {**SMALL, "radius": radius})
            assert c.world()["obstacles"] == {
                "after": {**SMALL, "center": [0.6, 0.6, 1.3]},
                "w2": {**SMALL, "radius": radius},
            }, k


def test_goal_state_path_and_status_streams(client):
    paths, status = client.subscribe("path"), client.subscribe("status")
    client.set_goal(GOAL, goal_id="g1")
    p = paths.wait(lambda m: m["goal_id"] == "g1" and m["converged"], timeout=60)
    assert p["start"] == [0.0, 0.0, 0.0]
    np.testing.assert_allclose(p["waypoints"][0], [0, 0, 0])
    np.testing.assert_allclose(p["waypoints"][-1], GOAL)
    for k in ("seq", "world_version", "goal", "length", "iterations", "planned_ms"):
        assert k in p
    status.wait(lambda m: m["state"] == "converged", timeout=10)
    client.clear_goal()
    status.wait(lambda m: m["state"] == "no_goal", timeout=10)


def test_a_live_pose_goal_is_followed(client, puma):
    """A pose goal PUT while the arm plans to joint values: the paths end where the flange
    is at the pose (PyBullet's forward kinematics), then follow a second pose."""
    from neuroplan.service.view.bullet_world import BulletWorld

    paths = client.subscribe("path")
    client.set_goal(GOAL, goal_id="joints")
    targets = [
        puma.link_frames(np.array(q))["flange"][:3, 3] for q in ([1.0, -0.4, 0.6], [-0.8, 0.3, 0.2])
    ]
    for k, target in enumerate(targets):
        client.set_goal_pose("flange", target, goal_id=f"pose{k}")
        p = paths.wait(lambda m, k=k: m["goal_id"] == f"pose{k}" and m["converged"], timeout=60)
        assert p["goal_pose"]["pose"]["link"] == "flange"
        with BulletWorld(puma) as bullet:
            bullet.set_configuration(np.array(p["waypoints"][-1]))
            reached = np.array(bullet.link_pose("flange")[0])
        assert np.linalg.norm(reached - target) <= 0.005


def test_goal_change_while_planning_ends_on_the_new_goal(client):
    paths = client.subscribe("path")
    other = [math.radians(-60), math.radians(60), math.radians(30)]
    client.set_goal(GOAL, goal_id="a")
    client.set_goal(other, goal_id="b")
    p = paths.wait(lambda m: m["converged"] and m["goal_id"] == "b", timeout=60)
    np.testing.assert_allclose(p["goal"], other)


def test_plan_query_live_and_other_goal(client):
    client.set_goal(GOAL)
    r = client.plan([0.0, 0.0, 0.0], timeout=10)
    np.testing.assert_allclose(r["waypoints"][-1], GOAL)
    other = [math.radians(-60), math.radians(60), math.radians(30)]
    r = client.plan([0.1, 0.0, 0.0], goal=other, timeout=10)
    np.testing.assert_allclose(r["waypoints"][-1], other)
    np.testing.assert_allclose(r["waypoints"][0], [0.1, 0.0, 0.0])
    with pytest.raises(PlannerError) as err:
        client.plan([9.0, 0.0, 0.0])
    assert err.value.code == "out_of_range"


BAD_INPUTS = [
    ("obstacles/x", b"\x00\xffnot json"),
    ("obstacles/x", b'{"shape": "torus"}'),
    ("obstacles/x", b'{"shape": "sphere", "center": [0, 0, NaN], "radius": 1}'),
    ("obstacles/x", b'{"shape": "box", "center": [0, 0, 0], "half_extents": [1, -1, 1]}'),
    ("goal", b'{"q": [1, 2]}'),
    ("goal", b'{"q": [100, 0, 0]}'),
    ("state", b'{"q": "zero"}'),
    ("world", b'{"obstacles": {"a": {"shape": "sphere", "center": [0, 0, 0]}}}'),
    ("world", b"[]"),
]


@pytest.mark.parametrize("suffix, payload", BAD_INPUTS)
def test_rejected_inputs_produce_events_and_change_nothing(client, suffix, payload):
    client.put_obstacle("keep", SMALL)
    time.sleep(0.3)
    before = client.world()
    events = client.subscribe("events")
    key = f"neuroplan/puma560/{suffix}"
    client.session.put(key, payload)
    e = events.next(timeout=5)
    assert e["key"] == key and e["code"] in ("invalid", "out_of_range", "too_large")
    assert e["detail"]
    assert client.world() == before
    client.session.delete("neuroplan/puma560/obstacles/never-there")
    e = events.next(timeout=5)
    assert e["code"] == "unknown_obstacle"
    assert client.world() == before


def test_a_plain_zenoh_program_drives_a_plan(service, tmp_path):
    script = tmp_path / "driver.py"
    script.write_text(f"""
import json, math, queue, zenoh
conf = zenoh.Config()
conf.insert_json5("mode", '"peer"')
conf.insert_json5("scouting/multicast/enabled", "false")
conf.insert_json5("connect/endpoints", '["{ENDPOINT}"]')
s = zenoh.open(conf)
q = queue.Queue()
sub = s.declare_subscriber("neuroplan/puma560/path", lambda x: q.put(x.payload.to_bytes()))
s.put("neuroplan/puma560/world", json.dumps({{"obstacles": {{}}}}))
s.put("neuroplan/puma560/state", json.dumps({{"q": [0.0, 0.0, 0.0]}}))
s.put("neuroplan/puma560/goal", json.dumps({{"q": {GOAL}, "id": "plain"}}))
while True:
    m = json.loads(q.get(timeout=30))
    if m["goal_id"] == "plain" and m["converged"]:
        print(json.dumps(m))
        break
sub.undeclare()
s.close()
""")
    out = subprocess.run([sys.executable, str(script)], capture_output=True, text=True, timeout=60)
    assert out.returncode == 0, out.stderr
    msg = json.loads(out.stdout.strip().splitlines()[-1])
    np.testing.assert_allclose(msg["waypoints"][-1], GOAL)


def test_idle_after_convergence_uses_almost_no_cpu(client, service):
    status = client.subscribe("status")
    client.set_goal(GOAL)
    status.wait(lambda m: m["state"] == "converged", timeout=60)
    proc = psutil.Process(service.pid)
    proc.cpu_percent(None)
    time.sleep(2.0)
    assert proc.cpu_percent(None) < 10.0


def test_port_taken_fails_with_a_distinct_code_and_sigterm_exits_zero(service, tmp_path):
    taken = start_service(tmp_path, PORT)
    assert taken.wait(timeout=120) == 2
    assert "cannot open the Zenoh session" in service_output(taken)
    other = start_service(tmp_path, PORT + 1)
    wait_alive(other, f"tcp/127.0.0.1:{PORT + 1}")
    assert stop(other) == 0


def test_no_service_is_a_clear_error():
    with PlannerClient(connect=["tcp/127.0.0.1:17999"], timeout=1.0) as c:
        with pytest.raises(PlannerUnavailable, match="no neuroplan service answers"):
            c.config()
        with pytest.raises(PlannerUnavailable, match="no neuroplan service subscribes"):
            c.set_goal([0.0, 0.0, 0.0])  # not dropped silently


def test_sigterm_during_start_up_stops_cleanly(tmp_path):
    """docker stop or Ctrl-C while kernels compile: exit 0 once start-up is done, not a kill."""
    from .support.service_proc import free_port

    proc = start_service(tmp_path, free_port())
    deadline = time.time() + 60
    while "compiling kernels" not in service_output(proc):
        assert proc.poll() is None and time.time() < deadline, service_output(proc)
        time.sleep(0.05)
    assert stop(proc, timeout=120) == 0, service_output(proc)
    assert "stopped" in service_output(proc)
