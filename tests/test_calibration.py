"""The built-in prototype reproduces the measured behaviour within the accepted bands."""

import numpy as np
import pytest

from jaxworm import targets


@pytest.fixture(scope="module")
def measured(prototype):
    return targets.check(prototype)


@pytest.mark.parametrize("name", list(targets.TARGETS))
def test_target_in_band(measured, name):
    lo, hi, _ = targets.TARGETS[name]
    assert lo <= measured[name] <= hi, f"{name}: {measured[name]:.4g} outside {lo:g}..{hi:g}"


def test_speed_rises_then_falls_with_frequency(prototype):
    """At a fixed load speed rises roughly linearly at low frequency, peaks, then falls (Fig. 10c)."""
    from jaxworm.simulate import RunConfig, operating_grid

    freqs = np.array([40.0, 60.0, 80.0, 140.0, 260.0])
    res = operating_grid(prototype, [500.0], freqs, config=RunConfig(settle_s=0.1, n_measure=4))
    v = res["speed_m_per_s"][0]
    assert np.all(v > 0)
    # near-proportional at low frequency: speed per hertz (the step) within 25% from 40 to 80 Hz
    step = v[:3] / freqs[:3]
    assert step.max() / step.min() < 1.25
    assert v[3] > v[2] and v[3] > v[4]
