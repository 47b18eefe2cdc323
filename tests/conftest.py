"""Shared fixtures: short runs keep the suite fast on two cores."""

import pytest

import jaxworm
from jaxworm.simulate import RunConfig


@pytest.fixture(scope="session")
def prototype():
    return jaxworm.PROTOTYPE


@pytest.fixture(scope="session")
def quick():
    """A short run: 40 ms of settling, speed over 4 periods."""
    return RunConfig(settle_s=0.04, n_measure=4)
