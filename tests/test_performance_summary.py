"""The performance summary and figure of a speed-load curve with loads that gave no usable run."""

import math
import warnings

import numpy as np
import pandas as pd

from jaxworm.plots import curves
from jaxworm.studies import performance

LOADS = np.array([100.0, 300.0, 500.0, 700.0, 900.0])


def test_no_usable_load_gives_no_peak_and_no_stall_load():
    s = performance.summary(LOADS, np.full(LOADS.size, np.nan), 0.82)
    assert all(math.isnan(s[k]) for k in ("rated_load_N", "peak_power_W", "peak_power_density_W_per_kg",
                                          "stall_load_N"))


def test_loads_without_a_usable_run_are_left_out_of_the_peak():
    speeds = np.array([3e-3, 2.5e-3, np.nan, 1e-3, 0.0])  # 500 N gave no usable run
    rated, power = performance.peak_power(LOADS, speeds)
    # the best load is 300 N (0.75 W); its neighbours among the loads with a speed are 100 and 700 N
    # (0.3 and 0.7 W), and the parabola through the three peaks at 416.7 N
    x, y = np.array([100.0, 300.0, 700.0]), np.array([0.3, 0.75, 0.7])
    a, b, c = np.polyfit(x, y, 2)
    assert rated == np.float64(-b / (2 * a)) and np.isclose(power, np.polyval([a, b, c], -b / (2 * a)))
    assert math.isfinite(performance.stall_load(LOADS, speeds))


def test_a_figure_is_drawn_when_no_load_moves(tmp_path):
    df = pd.DataFrame({"direction": ["push"] * LOADS.size, "load_N": LOADS, "speed_mm_s": np.nan,
                       "power_W": np.nan, "status": ["nan"] * LOADS.size})
    assert curves.performance(df, tmp_path / "p.png").stat().st_size > 0


def test_a_repeated_load_is_not_fitted_through():
    """Three points with two at one load define no parabola (numpy warns that the fit is rank deficient):
    the best load's own power is returned, and nothing is fitted."""
    with warnings.catch_warnings():
        warnings.simplefilter("error")
        rated, power = performance.peak_power([300.0, 500.0, 500.0], [2e-3, 2.2e-3, 2.1e-3])
    assert (rated, power) == (500.0, 500.0 * 2.2e-3)
