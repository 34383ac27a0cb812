"""Small simulated sessions shared by the simulate tests (module-scoped: each is made once)."""
import pytest

from headmon.simulate import simulate


@pytest.fixture(scope="session")
def skate():
    return simulate("skate", seed=3, laps=3)


@pytest.fixture(scope="session")
def acts():
    return simulate("activities", seed=4, subjects=2)


@pytest.fixture(scope="session")
def cal():
    return simulate("calibration", seed=5, part="combined")


@pytest.fixture(scope="session")
def dizzy():
    return simulate("dizzyfix", seed=6)


@pytest.fixture(scope="session")
def static():
    return simulate("static", seed=7, duration=300)
