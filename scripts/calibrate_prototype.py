"""Calibrate the prototype's [est.] parameters against the measured behaviour, and check the result.

    python scripts/calibrate_prototype.py            # check: each target beside the model's value
    python scripts/calibrate_prototype.py --search   # grid search of the calibrated parameters
    python scripts/calibrate_prototype.py --markdown results/calibration.md

Targets and measurements are in jaxworm/targets.py (paper sections 2 and 4): total mass, peak speed
over frequency at 500 N, load of peak power, stall load, peak frequency at 500 N, and the per-period
slip-back of the 135 Hz transient at the rated load (Fig. 10a).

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
import sys
import time

import jaxworm
from jaxworm.targets import candidates, check, measure, score, table


def main(argv=None) -> int:
    parser = argparse.ArgumentParser(description=__doc__.split("\n")[0])
    parser.add_argument("--search", action="store_true", help="grid-search the calibrated parameters")
    parser.add_argument("--markdown", metavar="FILE", help="also write the check table as Markdown")
    args = parser.parse_args(argv)

    if args.search:
        names, combos, designs = candidates(jaxworm.PROTOTYPE)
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
    row = check(jaxworm.PROTOTYPE)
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
