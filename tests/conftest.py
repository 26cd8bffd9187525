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


@pytest.fixture(scope="module")
def ex():
    """The fixture experiment: one world, renderer and catalogue per test module."""
    from sim.experiment import Experiment

    e = Experiment()
    yield e
    e.close()


@pytest.fixture(scope="module")
def start(ex):
    """The experiment's start pose for seed 0: 10-20 cm and 10-20 degrees from the goal."""
    q0, dmm, ddeg = ex.start_pose(np.random.default_rng(0))
    assert 100 <= dmm <= 200 and 10 <= ddeg <= 20
    return q0


@pytest.fixture(scope="module")
def believed(ex):
    """A believed calibration at the default errors (seed 0)."""
    from sim.calibration import CalibrationError

    return CalibrationError.sample(0).believed(ex.truth)


@pytest.fixture
def rng():
    return np.random.default_rng(12345)


@pytest.fixture
def free_port() -> int:
    """A TCP port on 127.0.0.1 that nothing listens on."""
    with socket.socket() as s:
        s.bind(("127.0.0.1", 0))
        return s.getsockname()[1]
