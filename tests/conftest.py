import socket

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


@pytest.fixture
def free_port() -> int:
    """A TCP port on 127.0.0.1 that nothing listens on."""
    with socket.socket() as s:
        s.bind(("127.0.0.1", 0))
        return s.getsockname()[1]
