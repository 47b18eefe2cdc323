"""benchmarks/bench_to_steady.py: the reference's time to the steady speed is read off its run correctly."""

import sys
from pathlib import Path

import numpy as np
import pytest

sys.path.insert(0, str(Path(__file__).resolve().parents[1] / "benchmarks"))

import bench_to_steady as bts  # noqa: E402

F_HZ = 100.0
N_MEASURE = 4


def positions(speed_of_t, n_periods):
    """Output position at every period end of a run whose speed is ``speed_of_t`` (integrated exactly
    enough: 200 sub-samples a period)."""
    t = np.linspace(0.0, n_periods / F_HZ, 200 * n_periods + 1)
    v = speed_of_t(t)
    x = np.concatenate([[0.0], np.cumsum(0.5 * (v[1:] + v[:-1]) * np.diff(t))])
    return x[::200]


def test_relaxation_settles_where_its_window_enters_the_tolerance():
    """A speed relaxing as v_inf (1 + a exp(-t / tau)): the window ending at period j has a relative error
    a tau f (1 - q^m) q^(j-m) / m (q = exp(-1 / (tau f))), which first falls below tol at a known j."""
    v_inf, a, tau, tol = 2e-3, 0.3, 0.08, 1e-3
    pos = positions(lambda t: v_inf * (1.0 + a * np.exp(-t / tau)), 200)
    q = np.exp(-1.0 / (tau * F_HZ))
    j = np.arange(N_MEASURE, 201)
    err = a * tau * F_HZ * (1.0 - q ** N_MEASURE) * q ** (j - N_MEASURE) / N_MEASURE
    expected = int(j[np.argmax(err <= tol)])
    assert bts.settle_periods(pos, F_HZ, N_MEASURE, v_inf, tol) == expected


def test_a_late_excursion_moves_the_answer_past_it():
    """Every window after the answer must stay within the tolerance, not just the first one."""
    v_inf, tol = 2e-3, 1e-3
    bump = lambda t: v_inf * (1.0 + 0.05 * ((t > 0.60) & (t < 0.62)))  # noqa: E731
    pos = positions(bump, 100)
    k = bts.settle_periods(pos, F_HZ, N_MEASURE, v_inf, tol)
    assert k == 62 + N_MEASURE  # the first window that ends past the bump and holds none of it


def test_a_run_that_never_gets_there_says_so():
    pos = positions(lambda t: 2e-3 * (1.0 + 0.01 + 0.0 * t), 50)
    assert bts.settle_periods(pos, F_HZ, N_MEASURE, 2e-3, 1e-3) is None
    assert bts.settle_periods(pos, F_HZ, N_MEASURE, 2e-3, 0.02) == N_MEASURE


@pytest.mark.parametrize("argv", [["--setting", "RK45"], ["--setting", "RK45:x"], ["--setting", ":1e-4"],
                                  ["--setting", "RK45:-1"], ["--batch", "3"], ["--repeats", "0"], ["--taus", "0"],
                                  ["--measure-periods", "3"]])
def test_bench_refuses_bad_arguments(argv):
    with pytest.raises(SystemExit):
        bts.parse(argv)
