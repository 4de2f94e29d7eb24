import os

import pytest

from neuroplan.kernels.runtime import QUICK_COMPILE_ENV
from neuroplan.service.robot.chain import build_chain
from neuroplan.service.robot.urdf import load_robot

# The suite's kernels (its own and every service process it starts) compile with fewer of
# Taichi's optimizations: its many grids compile in a fifth of the time, and it checks what
# kernels compute, not how fast (the benchmarks run them fully optimized).
os.environ.setdefault(QUICK_COMPILE_ENV, "1")


@pytest.fixture(scope="session")
def puma():
    return build_chain(load_robot("puma560"))


@pytest.fixture(scope="session")
def planar():
    return build_chain(load_robot("planar2"))


@pytest.fixture
def covering_cache(tmp_path_factory, monkeypatch):
    """Coverings and self-collision pairs cached in the session's temporary directory, not the
    user's: computed once for the whole suite, never from an earlier run."""
    monkeypatch.setenv("NEUROPLAN_CACHE_DIR", str(tmp_path_factory.getbasetemp() / "coverings"))
