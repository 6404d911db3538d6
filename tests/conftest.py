import numpy as np
import pytest

from smofdi.models import HSVModel


@pytest.fixture(scope="session")
def model():
    return HSVModel.default()


@pytest.fixture(scope="session")
def trim_point(model):
    return model.trim()


@pytest.fixture(scope="session")
def linear(model, trim_point):
    return model.linearize(trim_point)


@pytest.fixture
def rng():
    return np.random.default_rng(20221003)


@pytest.fixture(scope="session")
def loop():
    from smofdi.closed_loop import closed_loop

    return closed_loop()


@pytest.fixture(scope="session")
def simulator(loop):
    return loop.simulator()
