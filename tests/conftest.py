import numpy as np
import pytest

from sim.catalogue import load_catalogue
from sim.render import Renderer
from sim.world import World


@pytest.fixture(scope="session")
def catalogue():
    return load_catalogue()


@pytest.fixture(scope="module")
def world():
    return World()


@pytest.fixture(scope="module")
def renderer(world):
    r = Renderer(world.model)
    yield r
    r.close()


@pytest.fixture
def rng():
    return np.random.default_rng(12345)
