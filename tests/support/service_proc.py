"""Running the real service as a separate process, as the tests that are about the process do."""

from __future__ import annotations

import json
import signal
import socket
import subprocess
import sys
import time
from pathlib import Path

from neuroplan.clients import PlannerClient


def start_service(
    tmp_path: Path,
    port: int | None,
    extra=(),
    settings: dict | None = None,
    listen: bool = True,
    cwd: Path | None = None,
) -> subprocess.Popen:
    cfg = tmp_path / f"planner-{time.monotonic_ns()}.json"
    cfg.write_text(json.dumps({"cells": 16, "plan_timeout_s": 3.0, **(settings or {})}))
    log = open(tmp_path / f"service-{port}-{time.monotonic_ns()}.log", "w+")  # noqa: SIM115
    where = ["--listen", f"tcp/127.0.0.1:{port}"] if listen and port else []
    proc = subprocess.Popen(
        [
            sys.executable,
            "-m",
            "neuroplan.service.cli",
            "--log-level",
            "INFO",
            "serve",
            *where,
            "--config",
            str(cfg),
            *extra,
        ],
        stdout=log,
        stderr=subprocess.STDOUT,
        text=True,
        cwd=cwd,
    )
    proc.log = log
    return proc


def service_output(proc) -> str:
    proc.log.flush()
    proc.log.seek(0)
    return proc.log.read()


def wait_alive(proc, endpoint: str, timeout: float = 120.0, **client_kw) -> None:
    with PlannerClient(connect=[endpoint], **client_kw) as probe:
        deadline = time.time() + timeout
        while not probe.alive(timeout=0.5):
            assert proc.poll() is None, service_output(proc)
            assert time.time() < deadline, "service did not come up"
            time.sleep(0.3)


def stop(proc, timeout: float = 30.0) -> int:
    if proc.poll() is None:
        proc.send_signal(signal.SIGTERM)
    return proc.wait(timeout=timeout)


def free_port() -> int:
    with socket.socket() as s:
        s.bind(("127.0.0.1", 0))
        return s.getsockname()[1]


def start_router(tmp_path: Path, endpoint: str) -> subprocess.Popen:
    """A Zenoh router process with the compose demo's router config on ``endpoint``."""
    root = Path(__file__).resolve().parents[2]
    log = open(tmp_path / f"router-{time.monotonic_ns()}.log", "w+")  # noqa: SIM115
    proc = subprocess.Popen(
        [
            sys.executable,
            str(root / "tests" / "support" / "zenoh_router.py"),
            str(root / "docker" / "zenoh-router.json5"),
            endpoint,
        ],
        stdout=log,
        stderr=subprocess.STDOUT,
        text=True,
    )
    proc.log = log
    deadline = time.time() + 30
    while "router ready" not in service_output(proc):
        assert proc.poll() is None and time.time() < deadline, service_output(proc)
        time.sleep(0.1)
    return proc
