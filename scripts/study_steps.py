"""Where the nine-figure study's simulated steps go: every run of its peak searches, by phase and frequency.

    python scripts/study_steps.py [--out DIR] [--start steady|rest]

Runs ``jaxworm study --no-plot`` in this process (one worker, so that every run passes through
:func:`jaxworm.engine.batch.run_points` here), records each run's frequency, step, steps and
accelerated periods, and prints: the runs and steps in all, the share of the steps spent in the
steady start's accelerated periods, the periods a run takes (in all and accelerated, with
percentiles), what one period of every run costs (the steps saved by a period fewer in every run),
and a line per frequency. The numbers are the study's own: the tables it writes are those of
``jaxworm study``.
"""

from __future__ import annotations

import argparse
import tempfile
from pathlib import Path

import numpy as np


def main() -> int:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--out", type=Path, default=None, help="folder for the study's tables (default: a temporary one)")
    ap.add_argument("--start", choices=("steady", "rest"), default="steady")
    args = ap.parse_args()

    from jaxworm.cli import main as cli
    from jaxworm.engine import batch

    runs = []
    run_points = batch.run_points

    def recorded(designs, push, load_N, frequency_Hz, config=None, **kw):
        out = run_points(designs, push, load_N, frequency_Hz, config, **kw)
        runs.append((np.asarray(frequency_Hz, float), out["dt_s"], out["n_steps"], out["accel_periods"]))
        return out

    batch.run_points = recorded  # the peak search looks it up in the module at every call
    try:
        with tempfile.TemporaryDirectory() as tmp:
            out = args.out or Path(tmp)
            rc = cli(["study", "--out", str(out), "--workers", "1", "--no-plot", "--fresh", "--start", args.start])
    finally:
        batch.run_points = run_points
    if rc:
        return rc
    freq, dt, steps, accel = (np.concatenate(x) for x in zip(*runs, strict=True))
    per_period = np.rint(1.0 / (freq * dt)).astype(np.int64)
    periods = steps / per_period
    total = steps.sum()
    accel_steps = (accel * per_period).sum()
    print(f"{freq.size} runs, {total:.3g} steps; accelerated periods {accel_steps:.3g} steps "
          f"({100 * accel_steps / total:.0f} %)")
    print(f"periods a run: median {np.median(periods):.0f}, accelerated 10/50/90 % "
          f"{np.percentile(accel, 10):.0f}/{np.median(accel):.0f}/{np.percentile(accel, 90):.0f}, most {accel.max()}")
    print(f"one period of every run: {per_period.sum():.3g} steps ({100 * per_period.sum() / total:.1f} % of all)")
    print("frequency Hz | runs | steps | accelerated periods (median) | steps a period (median)")
    for f in np.unique(np.round(freq)):
        m = np.round(freq) == f
        print(f"{f:8.0f} | {m.sum():4d} | {steps[m].sum():.3g} | {np.median(accel[m]):.0f} | "
              f"{np.median(per_period[m]):.0f}")
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
