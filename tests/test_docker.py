"""The Docker image and compose demo, as far as they can be checked without a Docker engine:
the files parse and reference what exists, and the same topology runs as processes on loopback."""

import json
import os
import re
import shlex
import subprocess
import sys
import time
from pathlib import Path

import pytest
import yaml

from neuroplan.clients import PlannerClient
from neuroplan.service.cli import build_parser

from .support.service_proc import free_port, service_output, start_router, stop

pytestmark = pytest.mark.slow  # runs the service (or the demo) as a process

ROOT = Path(__file__).resolve().parent.parent
DOCKER = ROOT / "docker"


def compose() -> dict:
    return yaml.safe_load((DOCKER / "compose.yaml").read_text())


def dockerfile() -> list[tuple[str, str]]:
    """(instruction, arguments) with continuation lines joined."""
    text = re.sub(r"\\\n", " ", (DOCKER / "Dockerfile").read_text())
    out = []
    for line in text.splitlines():
        line = line.strip()
        if line and not line.startswith("#"):
            word, _, rest = line.partition(" ")
            out.append((word.upper(), rest.strip()))
    return out


def healthcheck() -> list[str]:
    """The HEALTHCHECK command (exec form: a JSON array)."""
    health = next(a for w, a in dockerfile() if w == "HEALTHCHECK")
    return json.loads(health.split("CMD", 1)[1].strip())


def substitute(value: str, env: dict | None = None) -> str:
    """Compose's ${VAR:-default}."""
    env = os.environ if env is None else env
    return re.sub(r"\$\{(\w+):-([^}]*)\}", lambda m: env.get(m[1], m[2]), str(value))


def _parse_cli(argv: list[str], env: dict) -> None:
    """The command parses with our own CLI, with the container's environment applied."""
    old = dict(os.environ)
    os.environ.update(env)
    try:
        build_parser().parse_args(argv)
    finally:
        os.environ.clear()
        os.environ.update(old)


def test_compose_parses_and_references_existing_files():
    c = compose()
    services = c["services"]
    assert set(services) == {"zenoh", "planner", "scenario"}
    assert services["zenoh"]["image"].startswith("eclipse/zenoh:")
    build = services["planner"]["build"]
    assert (DOCKER / build["context"] / build["dockerfile"]).resolve() == DOCKER / "Dockerfile"
    for name, svc in services.items():
        for volume in svc.get("volumes", []):
            host = volume.split(":")[0]
            assert (DOCKER / host).exists(), f"{name}: {host} does not exist"
        if svc.get("command", [None])[0] == "neuroplan":
            env = {k: substitute(v) for k, v in svc.get("environment", {}).items()}
            _parse_cli(svc["command"][1:], env)
            assert svc["image"] == services["planner"]["image"]
    assert services["scenario"]["depends_on"]["planner"]["condition"] == "service_healthy"
    # the ports the header documents are the ones published
    published = {substitute(p).split(":")[1] for s in services.values() for p in s.get("ports", [])}
    assert published == {"7447", "9090", "9876"}
    header = (DOCKER / "compose.yaml").read_text().split("name:")[0]
    assert all(p in header for p in published)


def test_dockerfile_installs_as_the_readme_does_and_runs_unprivileged():
    steps = dockerfile()
    for word, args in steps:
        if word == "COPY" and not args.startswith("--from="):  # --from: another stage's files
            for src in args.split()[:-1]:
                assert (ROOT / src).exists(), src
    stages = [i for i, (w, _) in enumerate(steps) if w == "FROM"]
    final = steps[stages[-1] :]
    # Taichi links libX11 even headless; the slim base lacks it (the build failed without it)
    assert any(w == "RUN" and "libx11-6" in a for w, a in final)
    assert not any("[test]" in a for _, a in steps)  # no test extras in the image
    runs = [args for word, args in steps if word == "RUN"]
    install = next(r for r in runs if "pip install" in r)
    readme = (ROOT / "README.md").read_text()
    demo_cmd = next(
        line for line in readme.splitlines() if "neuroplan demo" in line and "pip install" in line
    )
    readme_install = shlex.split(demo_cmd.split("pip install", 1)[1].split("&&")[0])
    docker_install = shlex.split(install.split("pip install", 1)[1].split("&&")[0])
    assert "-e" in readme_install and "-e" not in docker_install  # the image is not editable
    assert [a for a in docker_install if not a.startswith("-")] == [
        a for a in readme_install if not a.startswith("-")
    ]
    users = [i for i, (w, _) in enumerate(steps) if w == "USER"]
    assert users and steps[users[-1]][1] not in ("root", "0")
    assert users[-1] > steps.index(("RUN", install))
    # the cache, as the user
    assert any("warm_up(Planner(" in r for r in runs[runs.index(install) :])
    cmd = healthcheck()
    assert cmd[0] == "neuroplan"
    _parse_cli(cmd[1:], {})
    cmd = json.loads(next(a for w, a in steps if w == "CMD"))
    _parse_cli(cmd[1:], {})


def _container_env(service: str, router: str, **over) -> dict:
    env = {k: substitute(v) for k, v in compose()["services"][service]["environment"].items()}
    env["NEUROPLAN_CONNECT"] = router  # tcp/zenoh:7447 in compose
    env.update(over)
    return {
        **os.environ,
        **{k: v for k, v in env.items() if v != ""},
        **{k: "" for k, v in env.items() if v == ""},
    }


def _health(env: dict) -> int:
    cmd = healthcheck()
    return subprocess.run(
        [sys.executable, "-m", "neuroplan.service.cli", *cmd[1:]],
        env=env,
        capture_output=True,
        timeout=60,
    ).returncode


def test_compose_topology_on_loopback(tmp_path):
    """Router (the compose router config), service in client mode, the scenario client; a
    watcher connected to the router sees the paths."""
    port = free_port()
    router = f"tcp/127.0.0.1:{port}"
    zenohd = start_router(tmp_path, router)
    planner = scenario = None
    try:
        env = _container_env(
            "planner",
            router,
            NEUROPLAN_RERUN_WEB_PORT=str(free_port()),
            NEUROPLAN_RERUN_GRPC_PORT=str(free_port()),
        )
        assert _health(env) != 0  # no service yet: unhealthy
        plog = open(tmp_path / "planner.log", "w+")  # noqa: SIM115
        planner = subprocess.Popen(
            [
                sys.executable,
                "-m",
                "neuroplan.service.cli",
                *compose()["services"]["planner"]["command"][1:],
            ],
            env=env,
            stdout=plog,
            stderr=subprocess.STDOUT,
            text=True,
        )
        planner.log = plog
        deadline = time.time() + 180
        while _health(env) != 0:
            assert planner.poll() is None, service_output(planner)
            assert time.time() < deadline, "service never became healthy"
            time.sleep(1.0)
        out = service_output(planner)
        assert "Rerun web viewer at http://localhost:" in out
        with PlannerClient(connect=[router]) as watcher:
            paths = watcher.subscribe("path")
            cmd = compose()["services"]["scenario"]["command"][1:]
            scenario = subprocess.run(
                [
                    sys.executable,
                    "-m",
                    "neuroplan.service.cli",
                    *cmd,
                    "--cycles",
                    "1",
                    "--dt",
                    "0.05",
                ],
                env=_container_env("scenario", router),
                capture_output=True,
                text=True,
                timeout=300,
            )
            assert scenario.returncode == 0, scenario.stdout + scenario.stderr
            assert scenario.stdout.count("reached the goal") == 2, scenario.stdout
            seen = paths.next(timeout=5)  # the watcher got the service's paths via the router
            assert seen["waypoints"]
    finally:
        if planner is not None:
            assert stop(planner) == 0, service_output(planner)
        stop(zenohd)


@pytest.mark.parametrize(
    "flag, env, value",
    [
        ("mode", {"NEUROPLAN_MODE": "client"}, "client"),
        ("rerun_serve", {"NEUROPLAN_RERUN_SERVE": "1"}, True),
        ("rerun_web_port", {"NEUROPLAN_RERUN_WEB_PORT": "9191"}, 9191),
    ],
)
def test_environment_sets_serve_defaults_and_flags_win(flag, env, value):
    old = dict(os.environ)
    os.environ.update(env)
    try:
        assert getattr(build_parser().parse_args(["serve"]), flag) == value
        assert build_parser().parse_args(["serve", "--mode", "router"]).mode == "router"
    finally:
        os.environ.clear()
        os.environ.update(old)
