"""Starting Taichi once per process, with the arch as a setting."""

from __future__ import annotations

import os
from pathlib import Path

import taichi as ti

from neuroplan.kernels.source_excerpts import memoize_source_excerpts

HOST_ARCHS = ("cpu", "x64", "arm64")  # "cpu" is Taichi's name for whichever the host is
# The archs the field may ask Taichi for. Not opengl or gles: Taichi 1.7.4 crashes the process
# (SIGSEGV) starting either on a machine without them, as it does for its "gpu" list (measured).
# Not metal: the field is float64 throughout, which Metal does not have.
ARCHS = (*HOST_ARCHS, "cuda", "vulkan", "amdgpu")
# Where Taichi 1.7.4 has pointer SNodes (the sparse layout); its SPIR-V backends (vulkan) have
# dense ones only.
SPARSE_ARCHS = (*HOST_ARCHS, "cuda")

_started: str | None = None


class ArchUnavailable(ValueError):
    """An arch this process cannot run on: not one the field can use, without its device
    here, or not the one Taichi already runs on."""


# Set (to 1) where kernels must compile fast more than they must run fast: Taichi's own IR
# optimizations off cuts a kernel's compile time about five times, for kernels that run a
# little slower (docs/performance.md). The test suite sets it; the service never does.
QUICK_COMPILE_ENV = "NEUROPLAN_TAICHI_QUICK_COMPILE"


def default_cache_dir() -> Path:
    return Path(
        os.environ.get("NEUROPLAN_TAICHI_CACHE", Path.home() / ".cache" / "neuroplan" / "taichi")
    )


def init(arch: str | None = None, threads: int | None = None, debug: bool = False) -> str:
    """Start Taichi on ``arch`` (cpu, cuda, vulkan, ...; None: whatever runs already, else
    cpu) and return the arch it runs on. Later calls check that they ask for that arch.

    Taichi itself falls back to the CPU when a GPU arch has no device, with a warning below
    the log level we run it at: a service asked for cuda would then run on the CPU with the
    GPU's schedule, slower and labelled cuda. That is an error here instead.

    The offline cache keeps compiled kernels across processes, so a later process starts
    without compiling them again.
    """
    global _started
    if arch is not None and arch not in ARCHS:
        raise ArchUnavailable(f"unknown or unsupported arch {arch!r}; one of {', '.join(ARCHS)}")
    if _started is not None:
        if arch is not None and not _same_arch(arch, _started):
            raise ArchUnavailable(
                f"Taichi already runs on {_started} in this process; arch "
                f"{arch!r} needs a process of its own"
            )
        return _started
    arch = arch or "cpu"
    arch_obj = getattr(ti, arch)
    kwargs = {}
    if threads:
        kwargs["cpu_max_num_threads"] = threads
    if os.environ.get(QUICK_COMPILE_ENV) == "1":
        kwargs["advanced_optimization"] = False
    cache = default_cache_dir()
    cache.mkdir(parents=True, exist_ok=True)
    memoize_source_excerpts()
    ti.init(
        arch=arch_obj,
        default_fp=ti.f64,
        default_ip=ti.i32,
        offline_cache=True,
        offline_cache_file_path=str(cache),
        debug=debug,
        log_level=ti.ERROR,
        **kwargs,
    )
    actual = ti.cfg.arch.name
    if arch not in HOST_ARCHS and actual in HOST_ARCHS:
        ti.reset()  # leaves the process free to start on the CPU when asked to
        raise ArchUnavailable(
            f"arch {arch!r} is not available on this machine (Taichi found "
            f"no device for it and would run on the CPU, {actual}); use "
            f"'cpu'"
        )
    _started = actual
    return actual


def _same_arch(asked: str, running: str) -> bool:
    return asked == running or (asked in HOST_ARCHS and running in HOST_ARCHS)


def on_host() -> bool:
    """Whether Taichi runs (or, not started yet, will by default run) on the CPU."""
    return _started is None or _started in HOST_ARCHS


def started() -> str | None:
    """The arch Taichi runs on ("x64", "arm64", "cuda", ...), None before init."""
    return _started


class OwnTree:
    """Fields declared inside ``with OwnTree() as tree:`` form one SNode tree of their own,
    which ``tree.destroy()`` frees. Taichi 1.7 holds at most 128 SNode trees per process (the
    129th segfaults) and gives fields declared on ``ti.root`` no way back, so a process that
    builds planners of many shapes must free the fields it no longer uses."""

    def __enter__(self) -> OwnTree:
        from taichi.lang import impl

        impl.get_runtime().materialize()  # what ti.root holds so far becomes a tree of its own
        self._tree = None
        return self

    def __exit__(self, *exc) -> None:
        from taichi._snode.fields_builder import FieldsBuilder
        from taichi.lang import impl

        builder = impl._root_fb
        if exc[0] is None and not builder.empty:
            self._tree = builder.finalize(raise_warning=False)
            impl._root_fb = FieldsBuilder()

    def destroy(self) -> None:
        if self._tree is not None:
            self._tree.destroy()
            self._tree = None
