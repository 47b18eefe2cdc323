"""The speed's error from the time step: the study's points at their best frequencies, at fractions of
each design's critical step.

    python scripts/check_time_step.py [--study results/study] [--out results/engine]

Every point of a nine-figure study with a speed (its design, direction, load and best frequency, read
from ``--study``) is run from a cold steady start (the sweeps' settings, with a ten times tighter
wind-up tolerance, so that what differs between runs is the step) at each multiple of its own
critical step in ``--steps`` (default 0.15, 0.3, 0.6, 0.9, 1.0). The error of a run is its relative
difference from the run at the smallest multiple, on the points where both are ``ok`` above 0.1 mm/s;
the scheme is first order, so that reference itself carries about a sixth of the error at 0.9. Writes
``time_step.csv`` (every run) and ``time_step.md`` (per multiple: steps, points ``ok``, median, 90th
and 99th percentile and largest error).
"""

from __future__ import annotations

import argparse
import dataclasses
import sys
import time
from pathlib import Path

import numpy as np

sys.path.insert(0, str(Path(__file__).resolve().parent))

FLOOR_M_PER_S = 1e-4


def main(argv=None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--study", type=Path, default=Path("results/study"))
    ap.add_argument("--out", type=Path, default=Path("results/engine"))
    ap.add_argument("--steps", type=float, nargs="+", default=[0.15, 0.3, 0.6, 0.9, 1.0],
                    help="multiples of each design's critical step (at most 1)")
    args = ap.parse_args(argv)
    if not all(0.0 < k <= 1.0 for k in args.steps):
        raise SystemExit("--steps: multiples of the critical step must be in (0, 1]")
    multiples = sorted(set(args.steps))

    from jaxworm.engine import xla_flags

    xla_flags.configure()
    import check_steady_start as css
    import pandas as pd

    from jaxworm.engine import batch as engine
    from jaxworm.engine import timestep
    from jaxworm.engine.observables import STATUS
    from jaxworm.studies.sweeps.sweep import SWEEP_CONFIG, case_designs

    cases, push, loads, freqs, envelopes, _, _ = css.study_points(args.study)
    designs = case_designs(cases, envelope=envelopes)
    crit = engine.critical_time_steps(designs, push)
    config = dataclasses.replace(SWEEP_CONFIG, wind_tol=SWEEP_CONFIG.wind_tol / 10)
    runs, rows = {}, []
    for k in multiples:
        t0 = time.perf_counter()
        # just inside the bound: a step equal to it is accepted, one rounded above it is not
        runs[k] = engine.run_points(designs, push, loads, freqs, config, dt_cap_s=k * crit * (1.0 - 1e-12), batch=64)
        print(f"{k:g} x critical: {runs[k]['n_steps'].sum():.3g} steps, {time.perf_counter() - t0:.0f} s", flush=True)
    ref = runs[multiples[0]]
    good = (ref["status"] == STATUS["ok"]) & (np.abs(ref["speed_m_per_s"]) > FLOOR_M_PER_S)
    table = []
    for k in multiples:
        r = runs[k]
        ok = good & (r["status"] == STATUS["ok"])
        err = np.abs(r["speed_m_per_s"] / ref["speed_m_per_s"] - 1.0)
        e = err[ok]
        spread = list(np.percentile(e, [50, 90, 99])) + [e.max()] if e.size else [np.nan] * 4
        table.append((k, float(r["n_steps"].sum()), int((r["status"] == STATUS["ok"]).sum()), int(ok.sum()), *spread))
        for i, case in enumerate(cases):
            rows.append({"multiple": k, "design": ",".join(f"{a}={b}" for a, b in case.factors) or "prototype",
                         "direction": "push" if push[i] else "pull", "load_N": loads[i], "frequency_Hz": freqs[i],
                         "dt_s": r["dt_s"][i], "speed_mm_s": 1e3 * r["speed_m_per_s"][i], "status": int(r["status"][i]),
                         "steps": int(r["n_steps"][i])})
    args.out.mkdir(parents=True, exist_ok=True)
    pd.DataFrame(rows).to_csv(args.out / "time_step.csv", index=False, float_format="%.9g")
    lines = ["# The speed's error from the time step", "",
             f"`python scripts/check_time_step.py` (the {len(cases)} points of the study in `{args.study}` at their "
             f"best frequencies; cold steady starts, wind-up tolerance {config.wind_tol:g}; the default step is "
             f"{timestep.SAFETY:g} x each design's critical step). Error: relative difference of the speed from "
             f"the run at {multiples[0]:g} x, on the {int(good.sum())} points `ok` there above "
             f"{1e3 * FLOOR_M_PER_S:g} mm/s and `ok` at the multiple.", "",
             "| step / critical step | steps (all points) | points ok | compared | median error | 90 % | 99 % "
             "| largest |",
             "| --- | --- | --- | --- | --- | --- | --- | --- |"]
    for k, steps, n_ok, n_cmp, p50, p90, p99, top in table:
        lines.append(f"| {k:g} | {steps:.3g} | {n_ok} | {n_cmp} | {p50:.2g} | {p90:.2g} | {p99:.2g} | {top:.2g} |")
    (args.out / "time_step.md").write_text("\n".join(lines) + "\n")
    print("\n".join(lines))
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
