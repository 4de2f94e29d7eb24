"""The command line as a new user meets it, against real service processes: the robot served
is the one asked for, commands find the service, waits end, late answers are no failures, and
errors name the typo."""

from __future__ import annotations

import json
import subprocess
import sys
import time
from pathlib import Path

import numpy as np
import pybullet_data
import pytest

from .support.service_proc import free_port, service_output, start_service, stop, wait_alive

pytestmark = pytest.mark.slow  # runs the service as a process

PUMA_PORT, PLANAR_PORT = free_port(), free_port()
PUMA, PLANAR = f"tcp/127.0.0.1:{PUMA_PORT}", f"tcp/127.0.0.1:{PLANAR_PORT}"
# Once a client has connected to both, the two services (peers) find each other by gossip and
# every later client sees both: the tests after that name their robot.
AT_PUMA = ("--robot", "puma560", "--connect", PUMA)
EXIT_USAGE, EXIT_REJECTED, EXIT_UNAVAILABLE, EXIT_TIMEOUT = 2, 1, 4, 5


def neuroplan(*args: str, stdin: str | None = None, timeout: float = 120):
    return subprocess.run(
        [sys.executable, "-m", "neuroplan.service.cli", "--log-level", "ERROR", *args],
        capture_output=True,
        text=True,
        input=stdin,
        timeout=timeout,
    )


def serve_without_config(tmp_path: Path, port: int, robot: str) -> subprocess.Popen:
    """``neuroplan serve --robot ROBOT`` with nothing else, as the README's user runs it."""
    log = open(tmp_path / f"serve-{port}.log", "w+")  # noqa: SIM115
    proc = subprocess.Popen(
        [
            sys.executable,
            "-m",
            "neuroplan.service.cli",
            "serve",
            "--robot",
            robot,
            "--listen",
            f"tcp/127.0.0.1:{port}",
        ],
        stdout=log,
        stderr=subprocess.STDOUT,
        text=True,
    )
    proc.log = log
    return proc


@pytest.fixture(scope="module")
def puma(tmp_path_factory):
    # the README's grid, 64^3, where a world of hundreds of obstacles takes a while to apply
    proc = start_service(tmp_path_factory.mktemp("cli-puma"), PUMA_PORT, settings={"cells": 64})
    wait_alive(proc, PUMA)
    yield proc
    stop(proc)


@pytest.fixture(scope="module")
def planar(tmp_path_factory):
    proc = serve_without_config(tmp_path_factory.mktemp("cli-planar"), PLANAR_PORT, "planar2")
    wait_alive(proc, PLANAR, robot="planar2")
    yield proc
    stop(proc)


def test_serve_without_a_config_serves_the_robot_asked_for(planar, tmp_path):
    out = neuroplan("config", "--json", "--connect", PLANAR)
    assert out.returncode == 0, out.stderr
    cfg = json.loads(out.stdout)
    assert cfg["robot"] == "planar2" and len(cfg["joints"]) == 2 and len(cfg["cells"]) == 2
    assert "as puma560" not in service_output(planar)
    urdf = Path(pybullet_data.getDataPath()) / "kuka_iiwa" / "model.urdf"
    port = free_port()
    proc = serve_without_config(tmp_path, port, str(urdf))
    try:
        wait_alive(proc, f"tcp/127.0.0.1:{port}", robot="lbr_iiwa")
        out = neuroplan("config", "--json", "--connect", f"tcp/127.0.0.1:{port}")
        assert out.returncode == 0, out.stderr
        cfg = json.loads(out.stdout)
        assert cfg["robot"] == "lbr_iiwa" and cfg["joints"][0] == "lbr_iiwa_joint_1"
    finally:
        assert stop(proc) == 0, service_output(proc)


def test_commands_find_the_only_service_and_name_the_ones_found(planar):
    out = neuroplan("goal", "0.5", "0.3", "--connect", PLANAR)
    assert out.returncode == 0, out.stderr
    assert out.stdout.startswith("accepted: neuroplan/planar2/goal")
    wrong = neuroplan("goal", "0.5", "0.3", "--robot", "puma560", "--connect", PLANAR)
    assert wrong.returncode == EXIT_UNAVAILABLE
    assert "no neuroplan service subscribes to neuroplan/puma560/goal" in wrong.stderr
    assert "services found: planar2 (use --robot planar2)" in wrong.stderr
    none = neuroplan("world", "--connect", f"tcp/127.0.0.1:{free_port()}", "--timeout", "1")
    assert none.returncode == EXIT_UNAVAILABLE
    assert "no neuroplan service answers (waited 1 s)" in none.stderr


def test_several_services_are_named_when_no_robot_is_given(planar, puma):
    out = neuroplan("world", "--connect", PLANAR, "--connect", PUMA)
    assert out.returncode == EXIT_USAGE, out.stderr
    assert "several neuroplan services answer (planar2, puma560): choose one" in out.stderr
    assert "Traceback" not in out.stderr


def test_config_shows_what_a_user_needs_to_send_joint_values(planar):
    out = neuroplan("config", "--deg", "--robot", "planar2", "--connect", PLANAR)
    assert out.returncode == 0, out.stderr
    lines = out.stdout.splitlines()
    assert lines[0].startswith("robot planar2 (protocol 1), grid 64 x 64")
    assert "joints, in the order every q is given (deg" in lines[1]
    assert lines[2].startswith("  joint1: ") and "velocity" in lines[2]
    assert lines[2].endswith("on the grid")
    assert "clearance from obstacles: 10 mm where a path can keep it, 2 mm at the least" in lines


def test_watch_ends_after_its_timeout_without_messages(puma):
    t0 = time.monotonic()
    out = neuroplan(
        "watch", "--streams", "events", "outcomes", "--count", "1", "--timeout", "3", *AT_PUMA
    )
    assert out.returncode == EXIT_TIMEOUT, out.stderr
    assert "no message on events, outcomes for 3 s (0 received)" in out.stderr
    assert time.monotonic() - t0 < 60


def test_a_late_outcome_is_no_failure_and_a_cloud_goes_by_file(puma, tmp_path):
    """A world of 300 obstacles takes the 64^3 service several times the 0.1 s the command
    waits to rasterize: it says the write may still apply (exit 5, not 'no service'), and
    the world shows it applied. A 20,000-point camera frame goes by file and is accepted."""
    rng = np.random.default_rng(3)
    crowd = {
        f"b{i}": {"shape": "sphere", "center": c.round(3).tolist(), "radius": 0.03}
        for i, c in enumerate(rng.uniform([-1.0, -1.0, 0.2], [1.0, 1.0, 1.4], (300, 3)))
    }
    path = tmp_path / "crowd.json"
    path.write_text(json.dumps({"obstacles": crowd}))
    before = json.loads(neuroplan("world", "--json", *AT_PUMA).stdout)["world_version"]
    out = neuroplan("world", "--file", str(path), "--timeout", "0.1", *AT_PUMA)
    assert out.returncode == EXIT_TIMEOUT, out.stderr
    assert "it may still apply it" in out.stderr and "no neuroplan service" not in out.stderr
    deadline = time.monotonic() + 60
    while True:
        # the loop is busy rasterizing meanwhile (queries wait for it): a long timeout
        world = json.loads(neuroplan("world", "--json", "--timeout", "60", *AT_PUMA).stdout)
        if "b299" in world["obstacles"] or time.monotonic() > deadline:
            break
        time.sleep(0.5)
    assert len(world["obstacles"]) == 300 and world["world_version"] > before
    n = 20_000  # a depth camera's view of a wall 0.8 m in front of the arm
    wall = np.column_stack([np.full(n, 0.8), rng.uniform(-0.4, 0.4, n), rng.uniform(0.2, 1, n)])
    cloud = tmp_path / "cloud.json"
    cloud.write_text(
        json.dumps({"shape": "points", "points": wall.round(4).tolist(), "radius": 0.01})
    )
    out = neuroplan("obstacle", "put", "cloud", "--file", str(cloud), "--timeout", "30", *AT_PUMA)
    assert out.returncode == 0 and out.stdout.startswith("accepted:"), out.stderr
    assert neuroplan("world", "--file", str(_empty_world(tmp_path)), *AT_PUMA).returncode == 0


def _empty_world(tmp_path):
    path = tmp_path / "empty.json"
    path.write_text(json.dumps({"obstacles": {}}))
    return path


def test_errors_name_the_typo_and_the_closest_known_word(puma, tmp_path):
    cases = {
        '{"shape": "sphere", "centre": [0.5, 0, 1], "radius": 0.1}': (
            "centre: unknown field for a sphere (did you mean 'center'?)"
        ),
        '{"shape": "sphere", "center": [0.5, 0, 1], "raduis": 0.1}': (
            "raduis: unknown field for a sphere (did you mean 'radius'?)"
        ),
        '{"shape": "sphre", "center": [0.5, 0, 1], "radius": 0.1}': (
            "unknown shape 'sphre' (did you mean 'sphere'?)"
        ),
    }
    for body, message in cases.items():
        out = neuroplan("obstacle", "put", "b", body, *AT_PUMA)
        assert out.returncode == EXIT_REJECTED, out.stderr
        assert message in out.stderr, out.stderr
    ball = {"shape": "sphere", "center": [0.5, 0, 1], "radius": 0.1}
    for content, message in (
        ({"obstacle": {"b": ball}}, "found 'obstacle' (did you mean 'obstacles'?)"),
        ({"b": ball}, "found 'b'"),
    ):
        f = tmp_path / "world.json"
        f.write_text(json.dumps(content))
        out = neuroplan("world", "--file", str(f), *AT_PUMA)
        assert out.returncode == EXIT_USAGE, out.stderr
        assert 'expected {"obstacles": {id: obstacle, ...}}' in out.stderr and message in out.stderr
    out = neuroplan("goal", "170", "-45", "80", *AT_PUMA)
    assert out.returncode == EXIT_REJECTED
    assert (
        "out_of_range" in out.stderr and "(these values look like degrees: add --deg)" in out.stderr
    )
    ok = neuroplan("goal", "--deg", "170", "-45", "80", *AT_PUMA)
    assert ok.returncode == 0, ok.stderr


def test_attach_and_detach_from_the_command_line(puma):
    held = '{"shape": "box", "center": [0.21, 0, 0], "half_extents": [0.2, 0.05, 0.05]}'
    assert neuroplan("state", "0", "0", "0", *AT_PUMA).returncode == 0
    out = neuroplan("attach", "box", "--link", "flange", held, "--allow", "link6", *AT_PUMA)
    assert out.returncode == 0 and "accepted: neuroplan/puma560/attached/box" in out.stdout, out
    world = json.loads(neuroplan("world", "--json", *AT_PUMA).stdout)
    assert world["attached"]["box"]["link"] == "flange" and "box" not in world["obstacles"]
    assert world["attached"]["box"]["allowed_contacts"] == ["link6"]
    assert "box: box held by flange" in neuroplan("world", *AT_PUMA).stdout
    wrong = neuroplan("attach", "box", "--link", "hand", held, *AT_PUMA)
    assert wrong.returncode == EXIT_REJECTED and "unknown_link" in wrong.stderr, wrong.stderr
    assert neuroplan("detach", "box", *AT_PUMA).returncode == 0
    world = json.loads(neuroplan("world", "--json", *AT_PUMA).stdout)
    assert not world["attached"] and world["obstacles"]["box"]["shape"] == "box"
    again = neuroplan("detach", "box", *AT_PUMA)
    assert again.returncode == EXIT_REJECTED and "unknown_attached" in again.stderr
    assert neuroplan("obstacle", "rm", "box", *AT_PUMA).returncode == 0


def test_pose_goals_from_the_command_line(puma):
    out = neuroplan("goal", "--pose", "flange", "0.3", "-0.4", "0.9", "--id", "p", *AT_PUMA)
    assert out.returncode == 0 and "accepted: neuroplan/puma560/goal" in out.stdout, out
    far = neuroplan("goal", "--pose", "flange", "3", "0", "0.5", *AT_PUMA)
    assert far.returncode == EXIT_REJECTED and "no_solution" in far.stderr, far.stderr
    bad = neuroplan("goal", "--pose", "flange", "0.3", "0.4", *AT_PUMA)
    assert bad.returncode == EXIT_USAGE and "LINK X Y Z" in bad.stderr
    path = neuroplan(
        "plan",
        "--start",
        "0",
        "0",
        "0",
        "--goal-pose",
        "flange",
        "0.3",
        "-0.4",
        "0.9",
        "--json",
        "--timeout",
        "60",
        *AT_PUMA,
    )
    assert path.returncode == 0, path.stderr
    msg = json.loads(path.stdout)
    assert msg["goal_pose"]["pose"]["position"] == [0.3, -0.4, 0.9]
    assert neuroplan("goal", "--clear", *AT_PUMA).returncode == 0
