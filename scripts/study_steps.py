"""Where the nine-figure study's simulated steps go: every run of its peak searches, by phase and frequency.

    python scripts/study_steps.py [--out DIR] [--start steady|rest]

Runs ``jaxworm study --no-plot`` in this process (one worker, so that every peak search passes through
:func:`jaxworm.engine.peak.peak_over_frequency` here), records each run of every search (its frequency,
steps per period, steps and accelerated periods, from the search's log) and prints: the runs and steps in
all, the share of the steps spent in the steady start's accelerated periods, the share of each point's
first run (a cold start), of the cold check of its best (``RunConfig.confirm``: the one run at a
frequency the point ran before) and of the runs between, the runs a point and share of the steps of the
climb (its runs at coarse-grid cells, the first among them) and of the refinement, the periods a run
takes (in all and accelerated, with percentiles), what one period of every run costs (the steps saved
by a period fewer in every run), and a line per frequency. The numbers are the study's own: the tables it writes are
those of ``jaxworm study``.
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
    from jaxworm.engine import batch, peak, timestep

    runs = []
    run_items = peak.run_items

    def recorded(designs, push, load_N, grid_Hz, cells, config=None, **kw):
        out = run_items(designs, push, load_N, grid_Hz, cells, config, **kw)
        bound = timestep.SAFETY * batch.critical_time_steps(designs, push)
        if config is not None and config.dt_s is not None:
            bound = np.minimum(bound, config.dt_s)
        if kw.get("dt_cap_s") is not None:
            bound = np.minimum(bound, kw["dt_cap_s"])
        made = np.arange(out["log_steps"].shape[1])[None, :] < out["runs"][:, None]
        freq = out["log_frequency_Hz"]
        repeat = np.zeros(freq.shape, bool)  # a run at a frequency its point ran before: the cold check
        for j in range(1, freq.shape[1]):
            repeat[:, j] = np.any(freq[:, :j] == freq[:, j:j + 1], axis=1)
        first = np.zeros(freq.shape, bool)
        first[:, 0] = True
        # a run at one of its point's coarse-grid cells is the climb's (the cold check may land on one too)
        grid = np.asarray(grid_Hz, float).reshape(freq.shape[0], -1)
        used = np.arange(grid.shape[1])[None, :] < np.asarray(cells).reshape(-1, 1)
        near = np.isclose(freq[:, :, None], grid[:, None, :], rtol=1e-9, atol=0.0)  # exp(ln f) is f to rounding
        climb = np.any(near & used[:, None, :], axis=2) & ~repeat
        per_period = timestep.steps_per_period(np.where(made, freq, 1.0), np.broadcast_to(bound[:, None], freq.shape))
        runs.append(tuple(x[made] for x in (freq, per_period, out["log_steps"], out["log_accel_periods"], first,
                                              repeat, climb)))
        return out

    peak.run_items = recorded  # the peak search looks it up in its module at every call
    try:
        with tempfile.TemporaryDirectory() as tmp:
            out = args.out or Path(tmp)
            rc = cli(["study", "--out", str(out), "--workers", "1", "--no-plot", "--fresh", "--start", args.start])
    finally:
        peak.run_items = run_items
    if rc:
        return rc
    freq, per_period, steps, accel, first, check, climb = (np.concatenate(x) for x in zip(*runs, strict=True))
    per_period = per_period.astype(np.int64)
    periods = steps / per_period
    total = steps.sum()
    accel_steps = (accel * per_period).sum()
    print(f"{freq.size} runs, {total:.3g} steps; accelerated periods {accel_steps:.3g} steps "
          f"({100 * accel_steps / total:.0f} %)")
    between = ~first & ~check
    print(f"first runs (cold) {first.sum()}: {100 * steps[first].sum() / total:.0f} % of the steps; cold checks "
          f"{check.sum()}: {100 * steps[check].sum() / total:.0f} %; the runs between {between.sum()}: "
          f"{100 * steps[between].sum() / total:.0f} %")
    points, refine = first.sum(), between & ~climb
    print(f"the climb (runs at coarse-grid cells, the first among them) {climb.sum() / points:.2f} runs a point, "
          f"{100 * steps[climb].sum() / total:.0f} % of the steps; the refinement {refine.sum() / points:.2f} "
          f"runs a point, {100 * steps[refine].sum() / total:.0f} %")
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
