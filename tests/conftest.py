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
