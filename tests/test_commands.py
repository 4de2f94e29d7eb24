"""Every command gets an answer: outcomes of writes, the CLI's exit codes and messages, plan
queries without side effects, reachability that comes back by itself, wildcard queries. All
against the real service process."""

import json
import math
import subprocess
import sys
import time

import numpy as np
import pytest
import zenoh

from neuroplan.clients import PlannerClient, PlannerError
from neuroplan.clients import protocol as proto
from neuroplan.service.cli import build_parser
from neuroplan.service.cspace.grid import Grid
from neuroplan.service.cspace.obstacles import parse_obstacle
from neuroplan.service.planning.sphere_model import SphereModel
from neuroplan.service.robot.chain import build_chain
from neuroplan.service.robot.urdf import load_robot

from .support.scenarios import SEED_GOAL, SMALL_SPHERE
from .support.service_proc import free_port, start_service, stop, wait_alive

pytestmark = pytest.mark.slow  # runs the service as a process

PORT = free_port()
ENDPOINT = f"tcp/127.0.0.1:{PORT}"
KEYS = proto.Keys()
OTHER_GOAL = [math.radians(-60), math.radians(60), math.radians(30)]


@pytest.fixture(scope="module")
def service(tmp_path_factory):
    # a low rate limit per key, so a quick second write to one key is coalesced
    proc = start_service(
        tmp_path_factory.mktemp("cmd"),
        PORT,
        settings={
            "limits": {"rate_hz": 4},
            "joint_limits": {"joint1": {"velocity": 1.0, "acceleration": 1.5}},
        },
    )
    wait_alive(proc, ENDPOINT)
    yield proc
    stop(proc)


@pytest.fixture
def client(service):
    with PlannerClient(connect=[ENDPOINT], timeout=5.0) as c:
        c.set_world({})
        c.clear_goal()
        c.report_state([0.0, 0.0, 0.0])
        yield c


def cli(*args: str, timeout: float = 60) -> subprocess.CompletedProcess:
    return subprocess.run(
        [sys.executable, "-m", "neuroplan.service.cli", "--log-level", "ERROR", *args],
        capture_output=True,
        text=True,
        timeout=timeout,
    )


def test_writes_are_acknowledged_with_their_outcome(client):
    ok = client.put_obstacle("ball", SMALL_SPHERE)
    assert ok["outcome"] == "accepted" and ok["key"] == KEYS.obstacle("ball")
    assert ok["ref"].startswith(str(client.session.zid()) + "/")
    assert client.world()["world_version"] == ok["world_version"]
    with pytest.raises(PlannerError) as err:
        client.remove_obstacle("nosuch")
    assert err.value.code == "unknown_obstacle"
    with pytest.raises(PlannerError) as err:
        client.set_goal([10.0, 0.0, 0.0])
    assert err.value.code == "out_of_range"


def test_a_plain_zenoh_write_gets_an_outcome_echoing_its_ref(service):
    conf = zenoh.Config()
    conf.insert_json5("mode", '"peer"')
    conf.insert_json5("scouting/multicast/enabled", "false")
    conf.insert_json5("connect/endpoints", json.dumps([ENDPOINT]))
    got: list[dict] = []
    with zenoh.open(conf) as s:
        sub = s.declare_subscriber(
            KEYS.outcomes, lambda m: got.append(json.loads(m.payload.to_bytes()))
        )
        time.sleep(1.0)  # the declarations meet
        s.put(KEYS.obstacle("raw"), json.dumps(SMALL_SPHERE), attachment=b"tool-7/0")
        s.put(KEYS.obstacle("raw2"), json.dumps({"shape": "sphere"}), attachment=b"tool-7/1")
        deadline = time.monotonic() + 10
        while len([m for m in got if str(m["ref"]).startswith("tool-7/")]) < 2:
            assert time.monotonic() < deadline, got
            time.sleep(0.05)
        sub.undeclare()
    mine = {m["ref"]: m for m in got if str(m["ref"]).startswith("tool-7/")}
    assert mine["tool-7/0"]["outcome"] == "accepted", got
    assert mine["tool-7/1"]["outcome"] == "rejected" and mine["tool-7/1"]["code"] == "invalid"
    assert mine["tool-7/1"]["detail"] == "center: missing"


def test_a_write_superseded_before_it_was_applied_is_coalesced(client):
    outcomes = client.subscribe("outcomes")
    first = client.put_obstacle("busy", SMALL_SPHERE)  # taken now: the key's rate period starts
    assert client.put_obstacle("busy", {**SMALL_SPHERE, "radius": 0.06}, wait=False) is None
    last = client.put_obstacle("busy", {**SMALL_SPHERE, "radius": 0.07})
    assert first["outcome"] == last["outcome"] == "accepted"
    mine = str(client.session.zid()) + "/"
    seen = []
    while len(seen) < 3:
        m = outcomes.next(timeout=10)
        if m["key"] == KEYS.obstacle("busy") and str(m["ref"]).startswith(mine):
            seen.append(m)
    middle = int(first["ref"].rsplit("/", 1)[1]) + 1  # the fire-and-forget write's number
    assert {m["ref"]: m["outcome"] for m in seen}[f"{mine}{middle}"] == "coalesced"
    assert client.world()["obstacles"]["busy"]["radius"] == 0.07


@pytest.mark.parametrize(
    "args, code",
    [
        (["goal", "170", "-45", "80"], "out_of_range"),  # degrees without --deg
        (["goal", "--deg", "200", "0", "0"], "out_of_range"),
        (["obstacle", "put", "x", '{"shape": "sphere", "center": [0, 0, 1]}'], "invalid"),
        (["obstacle", "rm", "nosuch"], "unknown_obstacle"),
        (["state", "--deg", "0", "0", "500"], "out_of_range"),
    ],
)
def test_the_cli_exits_1_with_the_services_reason(service, args, code):
    out = cli(*args, "--connect", ENDPOINT)
    assert out.returncode == 1, out
    assert f"rejected: {code}:" in out.stderr and "Traceback" not in out.stderr
    assert len(out.stderr.strip().splitlines()) == 1


def test_the_cli_exits_0_only_when_accepted(service):
    out = cli("goal", "--deg", "170", "-45", "80", "--id", "cli", "--connect", ENDPOINT)
    assert out.returncode == 0 and out.stdout.startswith("accepted: neuroplan/puma560/goal")


@pytest.mark.parametrize(
    "args, names",
    [
        (["obstacle", "put", "x", "{not json"], "not valid JSON"),
        (["obstacle", "put", "x"], "the obstacle: missing"),
        (["world", "--file", "/nonexistent/world.json"], "/nonexistent/world.json"),
        (["watch", "--streams", "paths"], "'paths'"),
        (["goal"], "--clear"),
        (["--foo"], "--foo"),
        (["plan", "--start", "0", "0", "zero"], "'zero'"),
    ],
)
def test_malformed_arguments_exit_2_naming_them(args, names):
    out = cli(*args)
    assert out.returncode == 2, out
    assert names in out.stderr and "Traceback" not in out.stderr
    assert len(out.stderr.strip().splitlines()) == 1


def test_no_service_exits_4_within_the_timeout():
    nobody = f"tcp/127.0.0.1:{free_port()}"
    for args in (["watch", "--count", "1"], ["goal", "0", "0", "0"], ["world"]):
        t0 = time.monotonic()
        out = cli(*args, "--connect", nobody, "--timeout", "2")
        assert out.returncode == 4, out
        assert "no neuroplan service" in out.stderr and "Traceback" not in out.stderr
        assert time.monotonic() - t0 < 30


def test_every_option_has_help():
    parser = build_parser()
    sub = next(a for a in parser._actions if a.dest == "command")
    for name, p in [("neuroplan", parser), *sub.choices.items()]:
        for action in p._actions:
            if action.dest != "help":
                assert action.help, f"{name} {action.option_strings or action.dest}: no help"
    assert "`" not in parser.format_help()


def test_a_plan_query_to_its_own_goal_leaves_the_live_goal_alone(client):
    paths = client.subscribe("path")
    client.set_goal(SEED_GOAL, goal_id="pick-1")
    paths.wait(lambda m: m["goal_id"] == "pick-1" and m["converged"], timeout=60)
    time.sleep(1.0)  # idle: a query's planned_ms must not count this
    t0 = time.perf_counter()
    r = client.plan([0.1, 0.0, 0.0], goal=OTHER_GOAL, timeout=10)
    wall_ms = (time.perf_counter() - t0) * 1e3
    np.testing.assert_allclose(r["waypoints"][-1], OTHER_GOAL)
    assert r["goal_id"] is None and r["planned_ms"] <= wall_ms
    live = client.plan([0.0, 0.1, 0.0], timeout=10)  # the live goal, from the live field
    np.testing.assert_allclose(live["waypoints"][-1], SEED_GOAL)
    assert live["goal_id"] == "pick-1" and live["seq"] != r["seq"]
    client.report_state([0.05, 0.0, 0.0])
    p = paths.wait(lambda m: m["start"] == [0.05, 0.0, 0.0], timeout=30)
    assert p["goal_id"] == "pick-1" and np.allclose(p["goal"], SEED_GOAL)


def test_paths_carry_a_trajectory_within_the_configured_limits(client):
    limits = client.config()["joint_limits"]
    assert limits["joint1"] == {"velocity": 1.0, "acceleration": 1.5}  # configured
    assert limits["joint2"] == {"velocity": 2.0, "acceleration": 2.0}  # URDF, default
    paths = client.subscribe("path")
    client.set_goal(SEED_GOAL, goal_id="timed")
    p = paths.wait(lambda m: m["goal_id"] == "timed", timeout=60)
    tr = p["trajectory"]
    t, q, qd = np.array(tr["t"]), np.array(tr["q"]), np.array(tr["qd"])
    assert t[0] == 0 and np.isclose(p["duration"], t[-1]) and len(t) == len(q) == len(qd)
    np.testing.assert_allclose(q[0], p["start"])
    np.testing.assert_allclose(q[-1], SEED_GOAL)
    assert not qd[0].any() and not qd[-1].any()
    vmax = np.array([limits[f"joint{k + 1}"]["velocity"] for k in range(3)])
    assert np.all(np.abs(qd) <= vmax * (1 + 1e-6))
    assert np.abs(qd[:, 0]).max() > 0.5  # it does move joint 1 fast


def test_an_obstacle_on_the_arm_is_named_and_planning_resumes_when_it_goes(client):
    chain = build_chain(load_robot("puma560"))
    hand = chain.link_frames(np.zeros(3))["flange"][:3, 3]
    on_arm = {"shape": "sphere", "center": hand.tolist(), "radius": 0.1}
    events, status, paths = (client.subscribe(s) for s in ("events", "status", "path"))
    client.set_goal(SEED_GOAL, goal_id="g")
    paths.wait(lambda m: m["goal_id"] == "g", timeout=60)
    put = client.put_obstacle("on-arm", on_arm)
    e = events.wait(lambda m: m["code"] == "start_in_collision", timeout=30)
    assert e["key"] == KEYS.obstacle("on-arm") and f"world v{put['world_version']}" in e["detail"]
    s = status.wait(lambda m: m["state"] == "unreachable", timeout=30)
    assert s["reason"]["code"] == "start_in_collision"
    gone = client.remove_obstacle("on-arm")  # the state is not sent again
    p = paths.wait(lambda m: m["world_version"] == gone["world_version"], timeout=60)
    assert p["start"] == [0.0, 0.0, 0.0] and p["goal_id"] == "g"


def test_a_start_in_an_occupied_cell_is_planned_from_exactly_over_the_protocol(client):
    """The service joins a collision-free start or state that its cells refused before: the
    plan answer and the published path both begin at the exact configuration."""
    block = {"shape": "box", "center": [0.45, 0.25, 0.75], "half_extents": [0.06, 0.06, 0.25]}
    client.put_obstacle("block", block)
    occupied, _ = client.cspace()
    chain = build_chain(load_robot("puma560"))
    grid = Grid.for_chain(chain, occupied.shape)
    model = SphereModel(chain, {"block": parse_obstacle(block)})
    rng = np.random.default_rng(24)
    while True:
        q = rng.uniform(grid.lower, grid.upper)
        if occupied[grid.cell_of(q)] and model.contact(q) is None:
            break
    paths = client.subscribe("path")
    client.set_goal(SEED_GOAL, goal_id="exact")
    r = client.plan(q.tolist(), timeout=20)
    assert r["waypoints"][0] == q.tolist() and r["start"] == q.tolist()
    np.testing.assert_allclose(r["waypoints"][-1], SEED_GOAL)
    client.report_state(q.tolist())
    p = paths.wait(lambda m: m["start"] == q.tolist(), timeout=30)
    assert p["waypoints"][0] == q.tolist() and p["goal_id"] == "exact"


def test_a_get_on_the_robots_wildcard_gets_one_answer_per_queryable(client):
    with zenoh.open(_plain_config()) as s:
        time.sleep(1.0)
        replies = list(s.get(f"neuroplan/{proto.DEFAULT_ROBOT}/**", timeout=5))
    ok = {str(r.ok.key_expr): json.loads(r.ok.payload.to_bytes()) for r in replies if r.ok}
    errors = [json.loads(r.err.payload.to_bytes()) for r in replies if r.err]
    assert set(ok) == {KEYS.world, KEYS.config, KEYS.cspace}
    assert ok[KEYS.config]["robot"] == proto.DEFAULT_ROBOT
    assert [e["code"] for e in errors] == ["invalid"] and "plan" in errors[0]["detail"]


def _plain_config() -> zenoh.Config:
    conf = zenoh.Config()
    conf.insert_json5("mode", '"peer"')
    conf.insert_json5("scouting/multicast/enabled", "false")
    conf.insert_json5("connect/endpoints", json.dumps([ENDPOINT]))
    return conf
