"""The one peak search: each point's best drive frequency, the paper's speed at a load (section 4).

The speed of a design at a load peaks in drive frequency: above some frequency the motors and
couplers cannot turn the nuts in time, the screw slips back under load and the speed falls. The
actuator's speed at that load is the peak (paper, section 4). :func:`peak_over_frequency` finds it for
every (design, direction, load) of a batch: each point's search (:mod:`jaxworm.engine.search`: a climb
over a coarse grid to a bracket, then Brent's steps inside it until the bracket is narrower than
``tol`` in ln f) runs in one lane of the engine's queue, each run starting where the point's last one
ended (:func:`jaxworm.engine.batch.run_items`). The speed reported is the best run's, at its frequency.
"""

from __future__ import annotations

from collections.abc import Callable

import numpy as np

from jaxworm.physics.design import Design

from . import observables
from .batch import DEFAULT_BATCH, run_items

# The coarse frequency grid (Hz) of the climb, DEFAULT_GRID_HZ, is geometric (x 1.43 per step), because a
# design's speed peak is about as wide as a fixed fraction of its frequency; it spans the best frequencies
# of the designs in the paper's factor ranges (~60 Hz for a 2 x stator to ~250 Hz for a thin coupler
# wire), and the search reports a peak at an end of it as the end (the range searched).
# DEFAULT_REFINE_POINTS is the most runs refining the bracket after the climb. Both are plain numbers in
# jaxworm.engine.defaults, which the command line's help quotes without starting jax.
from .defaults import DEFAULT_GRID_HZ as DEFAULT_GRID_HZ
from .defaults import DEFAULT_REFINE_POINTS as DEFAULT_REFINE_POINTS

#: Width in ln f below which the bracket is refined no more: the best run then lies within 3 % of the
#: peak's frequency, where a peak as sharp as the sharpest measured (speed falling by 3.3 % at 10 %
#: off its frequency, results/engine/peak_search.md) loses less than 0.3 %.
DEFAULT_TOL = 0.03
#: Relative speed the parabola through the bracket must still promise above the best run for the
#: search to make another run (well below the search's accuracy goal of 0.3 %).
DEFAULT_GAIN_TOL = 2e-4


def usable(speed, status):
    """Speeds that may compete for the peak (status ok or not_steady), else -inf."""
    return np.where(observables.usable_status(np.asarray(status)) & np.isfinite(speed), speed, -np.inf)


def peak_over_frequency(designs: Design, push, load_N, grid=DEFAULT_GRID_HZ, config=None, *,
                        refine_points: int = DEFAULT_REFINE_POINTS, tol: float = DEFAULT_TOL,
                        gain_tol: float = DEFAULT_GAIN_TOL, settling=None,
                        batch: int = DEFAULT_BATCH, progress: Callable[[int, int], None] | None = None,
                        hung=None) -> dict:
    """Best drive frequency and its speed for each of ``n`` points (designs[i], push[i], load_N[i]).

    ``grid`` is the coarse grid of the climb (sorted here), ``refine_points`` the most runs after it,
    ``tol`` the bracket's width (ln f) and ``gain_tol`` the relative gain the bracket still promises at
    which they stop (:mod:`jaxworm.engine.search`); ``hung`` how each load is applied (0 a constant force, 1 a
    hung mass: :func:`jaxworm.engine.batch.run_items`). Returns
    arrays of shape (n,): ``best_frequency_Hz``, ``speed_m_per_s``, ``steadiness``, ``status``, ``mass_kg``,
    ``power_W``, ``power_density_W_per_kg``, ``load_N``, ``steps`` (steps simulated for the point, all its
    runs together), ``runs`` (its runs) and the runs in the order they were made,
    ``log_frequency_Hz`` and ``log_speed_m_per_s`` (n, runs at most). Where no frequency gave a usable
    run, the worst status seen is reported with no speed and no frequency.
    """
    grid = np.sort(np.asarray(grid, float))
    if grid.size < 1 or np.any(grid <= 0) or np.any(~np.isfinite(grid)):
        raise ValueError("the frequency grid needs frequencies > 0 Hz")
    if refine_points < 0 or not tol > 0 or not gain_tol >= 0:
        raise ValueError("refine_points must be >= 0, tol > 0 and gain_tol >= 0")
    load = np.atleast_1d(np.asarray(load_N, float))
    push = np.broadcast_to(np.asarray(push, float), load.shape)
    n = load.size
    res = run_items(designs, push, load, np.broadcast_to(grid, (n, grid.size)), grid.size, config, tol=tol,
                    gain_tol=gain_tol, max_refine=int(refine_points), settling=settling, batch=batch, progress=progress,
                    hung=hung)
    out = {"best_frequency_Hz": res["frequency_Hz"]}
    for key in ("speed_m_per_s", "steadiness", "status", "mass_kg", "runs", "log_frequency_Hz", "log_speed_m_per_s",
                "log_status", "log_steps", "log_accel_periods", "dt_s", "accel_periods"):
        out[key] = res[key]
    none = ~np.isfinite(out["best_frequency_Hz"])
    out["speed_m_per_s"] = np.where(none, np.nan, out["speed_m_per_s"])
    out["steps"] = res["n_steps"]
    out["load_N"] = load
    out["power_W"] = load * out["speed_m_per_s"]
    out["power_density_W_per_kg"] = out["power_W"] / out["mass_kg"]
    return out
