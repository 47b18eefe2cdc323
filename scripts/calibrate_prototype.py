"""Calibrate the prototype's [est.] parameters against the measured behaviour, and check the result.

    python scripts/calibrate_prototype.py            # check: each target beside the model's value
    python scripts/calibrate_prototype.py --search   # grid search of the calibrated parameters
    python scripts/calibrate_prototype.py --markdown results/calibration.md

Targets (paper sections 2 and 4, accepted bands of the project's issue tracker):
total mass, peak speed over frequency at 500 N, load of peak power, stall load, peak frequency at
500 N, and the per-period slip-back of the 135 Hz transient at the rated load (Fig. 10a).

Calibrated parameters (all [est.] in jaxworm/design.py): ``husm_drive_level`` and ``husm_speed_level``
(the motors' operating stall torque and free speed relative to the paper's full-drive laws: they set
how fast the nuts follow, hence the peak frequency, the flat light-load speed and so the rated load),
``bond_layer_stiffness_N_per_m`` (the compliance that sets the stall load) and
``stack_stroke_slope_per_Hz`` (the fall of stroke with frequency, Fig. 6c). The search
is one batched run over every candidate; ``--search`` prints the best values, which are then written
into the defaults of jaxworm/design.py by hand (so the prototype stays a readable constant).
"""

from __future__ import annotations

import argparse
import itertools
import sys
import time

import numpy as np

import jaxworm
from jaxworm import integrator, performance
from jaxworm.simulate import RunConfig, broadcast_design, peak_over_frequency

LOADS_N = np.arange(200.0, 1001.0, 50.0)
FREQUENCIES_HZ = np.arange(40.0, 301.0, 20.0)
CONFIG = RunConfig(settle_s=0.15, n_measure=8)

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
    "husm_drive_level": (0.3, 0.45, 0.6),
    "husm_speed_level": (0.06, 0.08, 0.12),
    "bond_layer_stiffness_N_per_m": (3e7, 4e7, 5e7),
}


def measure(designs: list) -> list[dict]:
    """Targets of every candidate design from one batched peak-over-frequency run."""
    n_d, n_l = len(designs), LOADS_N.size
    import jax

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
            "statuses": set(jaxworm.STATUS_NAMES[c] for c in res["status"][sl]),
        })
    return out


def slip_back_um(design, load_N=500.0, frequency_Hz=135.0, periods=20) -> float:
    """Median over the last periods of the screw's drop within each period (Fig. 10a), um."""
    m = jaxworm.derive(design, "push")
    dt = float(integrator.default_time_step(m))
    n = integrator.steps_per_period(frequency_Hz, dt)
    _, states = integrator.trajectory(m, load_N, frequency_Hz, n_periods=periods, steps_per_period=n)
    y = np.asarray(states.y_s1).reshape(periods, n)[-6:]
    drops = [np.max(np.maximum.accumulate(row) - row) for row in y]
    return 1e6 * float(np.median(drops))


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


def main(argv=None) -> int:
    parser = argparse.ArgumentParser(description=__doc__.split("\n")[0])
    parser.add_argument("--search", action="store_true", help="grid-search the calibrated parameters")
    parser.add_argument("--markdown", metavar="FILE", help="also write the check table as Markdown")
    args = parser.parse_args(argv)

    if args.search:
        names = list(SEARCH)
        combos = list(itertools.product(*SEARCH.values()))
        designs = [jaxworm.PROTOTYPE.replace(**dict(zip(names, c))) for c in combos]
        t0 = time.perf_counter()
        rows = measure(designs)
        print(f"{len(designs)} candidates in {time.perf_counter() - t0:.0f} s")
        ranked = sorted(zip(map(score, rows), combos, rows), key=lambda r: r[0])
        for sc, combo, row in ranked[:8]:
            vals = ", ".join(f"{n}={v:g}" for n, v in zip(names, combo))
            print(f"score {sc:7.3f}  {vals}  v500={row['peak speed at 500 N (mm/s)']:.2f} "
                  f"rated={row['load of peak power (N)']:.0f} stall={row['stall load (N)']:.0f} "
                  f"f500={row['peak frequency at 500 N (Hz)']:.0f}")
        return 0

    t0 = time.perf_counter()
    row = measure([jaxworm.PROTOTYPE])[0]
    row["slip-back per period at 135 Hz, 500 N (um)"] = slip_back_um(jaxworm.PROTOTYPE)
    lines = table(row)
    width = max(len(k) for k, *_ in lines)
    print(f"{'target':<{width}}  {'accepted':>14}  {'model':>8}  in band")
    for key, band, value, ok in lines:
        print(f"{key:<{width}}  {band:>14}  {value:>8}  {ok}")
    print(f"power density at 500 N: {row['power density at 500 N (W/kg)']:.3f} W/kg (paper: 1.34 W/kg)")
    print(f"statuses: {sorted(row['statuses'])}; {time.perf_counter() - t0:.0f} s")
    if args.markdown:
        with open(args.markdown, "w") as fh:
            fh.write("| target | accepted band | model | in band |\n| --- | --- | --- | --- |\n")
            for key, band, value, ok in lines:
                fh.write(f"| {key} | {band} | {value} | {ok} |\n")
    return 0 if all(ok == "yes" for *_, ok in lines) else 1


if __name__ == "__main__":
    sys.exit(main())
