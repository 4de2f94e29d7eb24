"""Starting Taichi once per process, with the arch as a setting."""

from __future__ import annotations

import os
from pathlib import Path

import taichi as ti

_started: str | None = None


def default_cache_dir() -> Path:
    return Path(os.environ.get("NEUROPLAN_TAICHI_CACHE",
                               Path.home() / ".cache" / "neuroplan" / "taichi"))


def init(arch: str = "cpu", threads: int | None = None, debug: bool = False) -> str:
    """Start Taichi on ``arch`` (cpu, cuda, vulkan, ...); later calls are no-ops.

    The offline cache keeps compiled kernels across processes: a fresh service starts in about
    2 s instead of 7 s (design.md section 5).
    """
    global _started
    if _started is not None:
        return _started
    arch_obj = getattr(ti, arch, None)
    if arch_obj is None:
        raise ValueError(f"unknown Taichi arch {arch!r}")
    kwargs = {}
    if threads:
        kwargs["cpu_max_num_threads"] = threads
    cache = default_cache_dir()
    cache.mkdir(parents=True, exist_ok=True)
    ti.init(arch=arch_obj, default_fp=ti.f64, default_ip=ti.i32, offline_cache=True,
            offline_cache_file_path=str(cache), debug=debug, log_level=ti.ERROR, **kwargs)
    _started = arch
    return arch


def started() -> str | None:
    return _started
