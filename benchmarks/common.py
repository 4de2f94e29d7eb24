"""Timing, tables and JSON output shared by the benchmarks."""

from __future__ import annotations

import ctypes
import ctypes.util
import json
import platform
import statistics
import time
from collections.abc import Callable
from pathlib import Path

RESULTS = Path(__file__).resolve().parent / "results"

# glibc's mallopt parameters and the largest mmap threshold it accepts on 64-bit
_M_TRIM_THRESHOLD, _M_MMAP_THRESHOLD = -1, -3
_MMAP_THRESHOLD_MAX = 32 * 1024 * 1024


def keep_freed_memory() -> bool:
    """Keep freed heap memory in the process (glibc): NumPy's baseline then stops paying page
    faults for its temporaries. By default glibc hands large freed blocks back to the kernel
    and its threshold for doing so moves with what else the process allocated, so NumPy's
    64^3 iteration took 5.9 ms in one run and 11.6 ms in the next, with ~1,600 page faults
    per iteration in the slow mode against 120-250 with this (measured). Applies to blocks up to
    32 MiB (a 128^3 float64 array is 16 MiB). False where it cannot be set (not glibc)."""
    name = ctypes.util.find_library("c")
    if platform.system() != "Linux" or name is None:
        return False
    libc = ctypes.CDLL(name)
    if not hasattr(libc, "mallopt"):
        return False
    return bool(libc.mallopt(_M_MMAP_THRESHOLD, _MMAP_THRESHOLD_MAX)) and bool(
        libc.mallopt(_M_TRIM_THRESHOLD, 2 * _MMAP_THRESHOLD_MAX)
    )


def median_time(fn: Callable[[], object], repeats: int = 5, warmup: int = 1) -> float:
    """Median wall time of fn() in seconds (after warm-up calls that compile kernels)."""
    for _ in range(warmup):
        fn()
    times = []
    for _ in range(repeats):
        t0 = time.perf_counter()
        fn()
        times.append(time.perf_counter() - t0)
    return statistics.median(times)


def print_table(title: str, rows: list[dict]) -> None:
    print(f"\n## {title}")
    if not rows:
        return
    keys = list(dict.fromkeys(k for r in rows for k in r))
    fmt = {k: max(len(k), *(len(_cell(r.get(k, ""))) for r in rows)) for k in keys}
    print("  ".join(k.rjust(fmt[k]) for k in keys))
    for r in rows:
        print("  ".join(_cell(r.get(k, "")).rjust(fmt[k]) for k in keys))


def _cell(v) -> str:
    if isinstance(v, float):
        return f"{v:.4g}"
    return str(v)


def write_json(name: str, payload: dict) -> Path:
    RESULTS.mkdir(exist_ok=True)
    payload = {
        "machine": platform.platform(),
        "python": platform.python_version(),
        "when": time.strftime("%Y-%m-%dT%H:%M:%S"),
        **payload,
    }
    path = RESULTS / f"{name}.json"
    path.write_text(json.dumps(payload, indent=2))
    print(f"\nwrote {path}")
    return path
