import pytest

from neuroplan.service.robot.chain import build_chain
from neuroplan.service.robot.urdf import load_robot


@pytest.fixture(scope="session")
def puma():
    return build_chain(load_robot("puma560"))


@pytest.fixture(scope="session")
def planar():
    return build_chain(load_robot("planar2"))
