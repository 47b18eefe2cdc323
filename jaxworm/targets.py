"""The prototype's calibration targets and how the model is measured against them.

Targets (paper sections 2 and 4, with the accepted bands of the project): total mass, peak speed over
frequency at 500 N, load of peak power, stall load, peak frequency at 500 N and the per-period
slip-back of the 135 Hz transient at the rated load (Fig. 10a). ``scripts/calibrate_prototype.py``
prints them beside the model's values and searches the calibrated parameters; the test suite checks
the bands.
"""

from __future__ import annotations

import itertools

import jax
import numpy as np

from . import integrator, performance
from .model import derive
from .observables import STATUS_NAMES
from .simulate import RunConfig, peak_over_frequency

#: Loads (N) of the check: 50 N apart around rated and stall loads.
LOADS_N = np.r_[200.0, 300.0, 400.0, np.arange(450.0, 901.0, 50.0), 1000.0]
FREQUENCIES_HZ = np.arange(40.0, 301.0, 20.0)
CONFIG = RunConfig()

TARGETS = {
    "total mass (kg)": (0.82 * 0.98, 0.82 * 1.02, 0.82),
    "peak speed at 500 N (mm/s)": (1.6, 2.9, 2.2),
    "load of peak power (N)": (400.0, 600.0, 500.0),
    "stall load (N)": (650.0, 850.0, 750.0),
    "peak frequency at 500 N (Hz)": (100.0, 200.0, 150.0),
    "slip-back per period at 135 Hz, 500 N (um)": (0.1, np.inf, None),
}

#: The last stage of the search (earlier stages, coarser and wider, settled the stroke slope at
#: 1.2e-3 /Hz -- weakly identified between 0.3e-3 and 1.8e-3 -- and showed that a full-speed motor
#: jacks light loads and puts peak power below 400 N).
SEARCH = {
    "husm_free_speed_rpm": (85.0, 102.0, 120.0),
    "bond_layer_stiffness_N_per_m": (3e7, 4e7, 5e7),
}


def measure(designs: list) -> list[dict]:
    """Targets of every candidate design from one batched peak-over-frequency run."""
    n_d, n_l = len(designs), LOADS_N.size
    batch = jax.tree_util.tree_map(lambda *xs: np.repeat(np.asarray(xs, float), n_l), *designs)
    loads = np.tile(LOADS_N, n_d)
    res = peak_over_frequency(batch, 1.0, loads, FREQUENCIES_HZ, CONFIG, chunk_size=512)
    out = []
    for i in range(n_d):
        sl = slice(i * n_l, (i + 1) * n_l)
        speed = res["speed_m_per_s"][sl]
        mass = res["mass_kg"][sl][0]
        summ = performance.summary(LOADS_N, speed, mass)
        i500 = int(np.argmin(np.abs(LOADS_N - 500.0)))
        out.append({
            "total mass (kg)": mass,
            "peak speed at 500 N (mm/s)": 1e3 * speed[i500],
            "load of peak power (N)": summ["rated_load_N"],
            "stall load (N)": summ["stall_load_N"],
            "peak frequency at 500 N (Hz)": res["best_frequency_Hz"][sl][i500],
            "power density at 500 N (W/kg)": res["power_density_W_per_kg"][sl][i500],
            "statuses": set(STATUS_NAMES[c] for c in res["status"][sl]),
        })
    return out


def slip_back_um(design, load_N=500.0, frequency_Hz=135.0, periods=20) -> float:
    """Median over the last periods of the screw's drop within each period (Fig. 10a), um."""
    m = derive(design, "push")
    dt = float(integrator.default_time_step(m))
    n = integrator.steps_per_period(frequency_Hz, dt)
    _, states = integrator.trajectory(m, load_N, frequency_Hz, n_periods=periods, steps_per_period=n)
    y = np.asarray(states.y_s1).reshape(periods, n)[-6:]
    drops = [np.max(np.maximum.accumulate(row) - row) for row in y]
    return 1e6 * float(np.median(drops))


def candidates(base) -> tuple[list[str], list[tuple], list]:
    """Every combination of :data:`SEARCH` applied to ``base``: (names, value tuples, designs)."""
    names = list(SEARCH)
    combos = list(itertools.product(*SEARCH.values()))
    return names, combos, [base.replace(**dict(zip(names, c))) for c in combos]


def check(design) -> dict:
    """Every target of ``design``, the slip-back included."""
    row = measure([design])[0]
    row["slip-back per period at 135 Hz, 500 N (um)"] = slip_back_um(design)
    return row


def score(row: dict) -> float:
    s = 0.0
    for key, (lo, hi, centre) in TARGETS.items():
        if centre is None or key not in row:
            continue
        value = row[key]
        if not np.isfinite(value):
            return np.inf
        s += ((value - centre) / (hi - lo)) ** 2
    return s


def table(row: dict) -> list[tuple[str, str, str, str]]:
    lines = []
    for key, (lo, hi, _) in TARGETS.items():
        value = row[key]
        band = f"{lo:g} .. {hi:g}" if np.isfinite(hi) else f">= {lo:g}"
        ok = "yes" if lo <= value <= hi else "NO"
        lines.append((key, band, f"{value:.3g}", ok))
    return lines
