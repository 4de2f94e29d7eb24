"""The arch setting: Taichi runs where it was asked to, or the process says why it cannot.

Taichi falls back to the CPU when a GPU arch has no device, and says so only in a warning we
do not show. Taichi starts once per process: the cases that start it run in processes of
their own.
"""

import json
import subprocess
import sys

import pytest

from neuroplan.kernels import runtime

from .support.service_proc import free_port


def _python(code: str) -> subprocess.CompletedProcess:
    return subprocess.run([sys.executable, "-c", code], capture_output=True, text=True, timeout=120)


def test_a_gpu_arch_runs_there_or_fails_clearly():
    code = """
import taichi as ti
from neuroplan.kernels import runtime
try:
    got = runtime.init("cuda")
except runtime.ArchUnavailable as exc:
    print("refused:", exc)
    assert runtime.started() is None
    got = runtime.init()  # the process can still start on the CPU
    assert got in ("x64", "arm64"), got
    try:
        runtime.init("cuda")
    except runtime.ArchUnavailable as exc:
        print("then:", exc)
# what the field's schedule follows is where Taichi really runs
assert runtime.started() == ti.cfg.arch.name == got, got
print("runs on", got)
"""
    out = _python(code)
    assert out.returncode == 0, out.stderr[-2000:]
    if "runs on cuda" not in out.stdout:  # no GPU here: refused, with the reason
        assert "refused: arch 'cuda' is not available on this machine" in out.stdout
        assert (
            "then: Taichi already runs on x64 in this process" in out.stdout
            or "then: Taichi already runs on arm64" in out.stdout
        )


@pytest.mark.parametrize("arch", ["opengl", "gles", "gpu", "metal", "x86"])
def test_archs_taichi_cannot_start_safely_are_refused_before_it_starts(arch):
    with pytest.raises(runtime.ArchUnavailable, match=f"unsupported arch '{arch}'; one of cpu"):
        runtime.init(arch)


def test_service_and_demo_report_an_unavailable_arch(tmp_path):
    probe = _python("""
from neuroplan.kernels import runtime
try:
    print(runtime.init("cuda"))
except runtime.ArchUnavailable:
    pass
""")
    if "cuda" in probe.stdout:
        pytest.skip("this machine has a CUDA device")
    cfg = tmp_path / "planner.json"
    cfg.write_text(json.dumps({"arch": "cuda", "cells": 16}))
    serve = subprocess.run(
        [
            sys.executable,
            "-m",
            "neuroplan.service.cli",
            "serve",
            "--config",
            str(cfg),
            "--listen",
            f"tcp/127.0.0.1:{free_port()}",
        ],
        capture_output=True,
        text=True,
        timeout=120,
    )
    assert serve.returncode == 3, serve.stderr[-2000:]  # EXIT_CONFIG, before any session
    assert "bad configuration: arch 'cuda' is not available on this machine" in serve.stderr
    demo = subprocess.run(
        [
            sys.executable,
            "-m",
            "neuroplan.service.cli",
            "demo",
            "--arch",
            "opengl",
            "--out",
            str(tmp_path / "demo"),
        ],
        capture_output=True,
        text=True,
        timeout=120,
    )
    assert demo.returncode == 1
    assert "neuroplan demo: unknown or unsupported arch 'opengl'" in demo.stderr
    assert "Traceback" not in demo.stderr


def test_the_sparse_layout_is_refused_where_taichi_has_no_pointer_snodes(monkeypatch):
    """Vulkan has no device here: the check is all there is to test, so Taichi's state is
    stood in for (before any field is allocated, which is where it must fail)."""
    from neuroplan.kernels.field import ActivityField

    runtime.init()
    monkeypatch.setattr(runtime, "_started", "vulkan")
    with pytest.raises(ValueError, match=r"sparse layout needs pointer SNodes.* not vulkan"):
        ActivityField((8, 8, 8), layout="sparse")
    monkeypatch.setattr(runtime, "_started", "cuda")
    assert ActivityField((4, 4), layout="sparse", schedule="host").layout == "sparse"
