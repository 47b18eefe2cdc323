"""What a start near each point's peak could save the peak search: a bound on neighbour-started searches.

    python scripts/search_start_bound.py [--study DIR] [--ratios 1.1 1.2] [--offsets 1 1.05 0.95 1.15 0.87]

A search could start where a finished neighbour (the same design at another load, the next level of a
factor, the nearest design of a grid) found its peak, on a finer climb grid. Whatever the neighbour,
such a start cannot be better than one at the point's own best frequency. This runs every point of a
study (``--study``, default ``results/study``: each design, direction and load with a best frequency)
with the sweeps' settings (:data:`jaxworm.studies.sweeps.sweep.SWEEP_CONFIG`, the cold check included)
twice over: the sweeps' own search (the coarse grid :data:`jaxworm.engine.peak.DEFAULT_GRID_HZ`, from its
middle cell), and a search whose climb grid is geometric with ratio R, seven cells centred on the
study's best frequency times an offset (1: the peak itself, the bound; 1.15: a neighbour's peak 15 %
off), not cut at the coarse grid's ends. It prints and writes (``search_start_bound.md`` in ``--out``)
the steps and runs of each, the share of points whose best run is their first (a cold start, which
needs no cold check), and how the speeds of the points ``ok`` in both compare (points whose best is at
an end of the coarse grid left out of that: the centred grid searches past it).
"""

from __future__ import annotations

import argparse
import sys
from pathlib import Path

import numpy as np

sys.path.insert(0, str(Path(__file__).resolve().parent))

#: Cells of the centred climb grid (the middle one at the start).
CELLS = 7


def main() -> int:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--study", type=Path, default=Path("results/study"))
    ap.add_argument("--ratios", type=float, nargs="+", default=[1.1, 1.2], help="ratios of the centred grid")
    ap.add_argument("--offsets", type=float, nargs="+", default=[1.0, 1.05, 0.95, 1.15, 0.87],
                    help="the centre's frequency over the study's best frequency")
    ap.add_argument("--out", type=Path, default=Path("results/engine"))
    args = ap.parse_args()
    if any(not r > 1.0 for r in args.ratios) or any(not o > 0.0 for o in args.offsets):
        ap.error("ratios must be > 1 and offsets > 0")

    from jaxworm.engine import xla_flags

    xla_flags.configure()
    import check_steady_start as css

    from jaxworm.engine import batch
    from jaxworm.engine.defaults import DEFAULT_GRID_HZ, DEFAULT_REFINE_POINTS
    from jaxworm.engine.observables import STATUS
    from jaxworm.engine.peak import DEFAULT_GAIN_TOL, DEFAULT_TOL
    from jaxworm.studies.sweeps.sweep import SWEEP_CONFIG, case_designs

    cases, push, loads, freqs, envelopes, _, _ = css.study_points(args.study)
    designs = case_designs(cases, envelope=envelopes)
    n = loads.size
    kw = dict(tol=DEFAULT_TOL, gain_tol=DEFAULT_GAIN_TOL, max_refine=DEFAULT_REFINE_POINTS)
    coarse = np.asarray(DEFAULT_GRID_HZ, float)
    inside = (freqs > coarse.min() * 1.001) & (freqs < coarse.max() / 1.001)

    def search(grid, cells):
        return batch.run_items(designs, push, loads, grid, cells, SWEEP_CONFIG, **kw)

    base = search(np.broadcast_to(coarse, (n, coarse.size)), coarse.size)
    rows = [("the sweeps' coarse grid, from its middle cell", base, None)]
    for ratio in args.ratios:
        for offset in args.offsets:
            grid = freqs[:, None] * offset * ratio ** (np.arange(CELLS) - CELLS // 2)[None, :]
            rows.append((f"centred on the best x {offset:g}, ratio {ratio:g}", search(grid, CELLS), base))

    lines = [
        "# What a start near the peak could save the peak search",
        "",
        f"`python scripts/search_start_bound.py` ({n} points of the study in `{args.study}`, the sweeps' settings "
        f"with the cold check; the centred grids have {CELLS} cells and are not cut at the coarse grid's ends). "
        "A search whose best run is its first, a cold start, needs no cold check: centred on the best itself, "
        "most are, which a neighbour's peak does not give.",
        "",
        "| search | steps | of the sweeps' | runs a point | best run the first | ok both | speed against the "
        "sweeps' search (min, max) |",
        "| --- | --- | --- | --- | --- | --- | --- |",
    ]
    for name, r, ref in rows:
        steps = float(np.sum(r["n_steps"]))
        cmp_ = "-"
        both = "-"
        if ref is not None:
            ok = (r["status"] == STATUS["ok"]) & (ref["status"] == STATUS["ok"]) & inside
            ok &= ref["speed_m_per_s"] > 1e-4
            rel = r["speed_m_per_s"][ok] / ref["speed_m_per_s"][ok] - 1.0
            both = str(int(ok.sum()))
            cmp_ = f"{100 * rel.min():+.2f} %, {100 * rel.max():+.2f} %" if ok.any() else "-"
        share = steps / float(np.sum(base["n_steps"]))
        first = np.mean(r["frequency_Hz"] == r["log_frequency_Hz"][:, 0])
        lines.append(f"| {name} | {steps:.3g} | {share:.2f} | {np.mean(r['runs']):.2f} | {100 * first:.0f} % | {both} "
                     f"| {cmp_} |")
    text = "\n".join(lines) + "\n"
    print(text)
    args.out.mkdir(parents=True, exist_ok=True)
    (args.out / "search_start_bound.md").write_text(text)
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
