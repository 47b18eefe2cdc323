"""How close the peak search's speed is to the peak over a dense frequency scan, on the study's points.

    python scripts/check_peak_search.py [--study DIR] [--per-side 12] [--out results/engine]

The sweeps find each point's peak over drive frequency by a climb over a coarse geometric grid
(x 1.43 a step) and Brent's steps in ln f inside the bracket it ends in, each run started from the
finished run of the point's search nearest in frequency (:func:`jaxworm.engine.peak.peak_over_frequency`,
:mod:`jaxworm.engine.search`). This runs, for every distinct (design, direction, load) of a study whose
peak is settled (``ok``), ``--per-side`` frequencies evenly in log f on each side of the study's best
frequency, out to the coarse grid's neighbouring frequencies (a factor 1.43 either way) but not past the
grid's ends (the search's range: a point whose best is at an end may peak outside it, and is counted
apart), each a run of its own (no warm start), of the design the study ran (its table's envelope,
from the table's provenance) with the same engine and settings as the study, and compares the peak
search's speed with the largest settled speed of the scan (never lower: the study's own run at its
best frequency is part of it), relative to that speed or to 0.1 mm/s, whichever is larger (points
near stall move a few um/s), and the best
frequencies.

The scan's runs are steady starts from cold, each ``ok`` when its speed would still move by less than
the sweeps' ``peak_tol`` (0.3 %, asked of every single run): a scan run can still be that much faster
than the steady speed at its frequency, and a search whose runs are closer to steady (each starts from
the last) then looks short. So the scan is a screen: where it beats the search by more than ``--confirm``
(0.1 %), the search's frequency and the scan's ``CONFIRM_RUNS`` fastest are run again from rest for 60
rotor-coupler time constants (the reference of ``scripts/check_steady_start.py``), and the shortfall
reported is the reference's (its best of those frequencies against its run at the search's frequency).
Writes ``peak_search.csv`` (every point) and ``peak_search.md``.
"""

from __future__ import annotations

import argparse
import dataclasses
import time
from pathlib import Path

import numpy as np

#: Speeds are compared relative to the larger of the speed and this (m/s), as the benchmarks do.
SPEED_FLOOR_M_PER_S = 1e-4
#: Scan frequencies of a flagged point run again from rest (its fastest), beside the search's own.
CONFIRM_RUNS = 3


def main() -> int:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--study", type=Path, default=Path("results/study"))
    ap.add_argument("--per-side", type=int, default=12, help="scan frequencies on each side of the best (default 12)")
    ap.add_argument("--confirm", type=float, default=1e-3,
                    help="scan shortfall above which a point is run again from rest (default 1e-3)")
    ap.add_argument("--out", type=Path, default=Path("results/engine"))
    args = ap.parse_args()
    if args.per_side < 1:
        ap.error("--per-side must be >= 1")
    if not args.confirm >= 0.0:
        ap.error("--confirm must be >= 0")

    from jaxworm.engine import xla_flags

    xla_flags.configure()
    import pandas as pd
    from check_steady_start import REFERENCE_MAX_S, REFERENCE_TAUS

    from jaxworm.engine import batch as engine
    from jaxworm.engine import peak
    from jaxworm.io.tables import read_metadata
    from jaxworm.studies.sweeps.sweep import DEFAULT_SETTLING, SWEEP_CONFIG, case_designs, one_factor_cases

    files = sorted(args.study.glob("fig*.csv"))
    if not files:
        raise SystemExit(f"no study tables (fig*.csv) in {args.study}: run `jaxworm study --out {args.study}` first")
    seen, cases, push, loads, freqs, speeds, labels, envelopes = set(), [], [], [], [], [], [], []
    for path in files:
        # the table's designs as the study made them: its envelope from the table's provenance
        envelope = read_metadata(path)["settings"]["envelope"]
        for row in pd.read_csv(path).itertuples():
            if row.status != "ok" or not np.isfinite(row.best_frequency_Hz):
                continue
            case = one_factor_cases(row.factor, [row.factor_value])[0]
            key = (case.key(), envelope, row.direction, float(row.load_N))
            if key in seen:
                continue
            seen.add(key)
            cases.append(case)
            push.append(1.0 if row.direction == "push" else 0.0)
            loads.append(float(row.load_N))
            freqs.append(float(row.best_frequency_Hz))
            speeds.append(1e-3 * float(row.speed_mm_s))
            labels.append(f"{row.factor}={row.factor_value}")
            envelopes.append(envelope)
    n = len(cases)
    push, loads, freqs, speeds = (np.asarray(x, float) for x in (push, loads, freqs, speeds))
    grid = np.asarray(peak.DEFAULT_GRID_HZ)
    step = float(np.exp(np.mean(np.diff(np.log(grid)))))  # the coarse grid's ratio
    k = args.per_side
    offsets = np.concatenate([np.linspace(-1.0, 0.0, k + 1)[:-1], np.linspace(0.0, 1.0, k + 1)[1:]])
    scan = np.clip(freqs[:, None] * step ** offsets[None, :], grid[0], grid[-1])  # (n, 2k), the best itself left out
    at_end = np.isclose(freqs, grid[0]) | np.isclose(freqs, grid[-1])
    pts = np.repeat(np.arange(n), scan.shape[1])
    t0 = time.perf_counter()
    designs = case_designs(cases, envelope=envelopes)
    r = engine.run_points(engine.take(designs, pts), push[pts], loads[pts], scan.ravel(), SWEEP_CONFIG)
    secs = time.perf_counter() - t0
    ok = (r["status"] == 0).reshape(n, -1)
    v = np.where(ok, r["speed_m_per_s"].reshape(n, -1), -np.inf)
    j = np.argmax(v, axis=1)
    scan_best = np.maximum(v[np.arange(n), j], speeds)
    scan_freq = np.where(v[np.arange(n), j] > speeds, scan[np.arange(n), j], freqs)
    screen = (scan_best - speeds) / np.maximum(scan_best, SPEED_FLOOR_M_PER_S)  # how much the search falls short
    short = screen.copy()

    # the screen's flagged points: the search's frequency and the scan's fastest, from rest (the reference)
    flagged = np.flatnonzero(screen > args.confirm)
    ref_freq, ref_speed, ref_at_search, ref_secs = np.full(n, np.nan), np.full(n, np.nan), np.full(n, np.nan), 0.0
    if flagged.size:
        m = min(CONFIRM_RUNS, v.shape[1])
        top = np.argsort(-v[flagged], axis=1)[:, :m]
        cand = np.concatenate([freqs[flagged, None], scan[flagged[:, None], top]], axis=1)  # (k, 1 + m)
        cand_ok = np.concatenate([np.ones((flagged.size, 1), bool), np.isfinite(v[flagged[:, None], top])], axis=1)
        idx = np.repeat(flagged, cand.shape[1])
        rest = dataclasses.replace(SWEEP_CONFIG, start="rest", settle_s=0.0)
        settling = dataclasses.replace(DEFAULT_SETTLING, taus=REFERENCE_TAUS, max_s=REFERENCE_MAX_S)
        t1 = time.perf_counter()
        rr = engine.run_points(engine.take(designs, idx), push[idx], loads[idx], cand.ravel(), rest,
                               settling=settling)
        ref_secs = time.perf_counter() - t1
        rv = np.where((rr["status"] == 0) & cand_ok.ravel(), rr["speed_m_per_s"], -np.inf).reshape(cand.shape)
        at_search = rv[:, 0]
        jb = np.argmax(rv, axis=1)
        best = rv[np.arange(flagged.size), jb]
        settled = np.isfinite(at_search)
        short[flagged] = np.where(settled, (best - at_search) / np.maximum(best, SPEED_FLOOR_M_PER_S), screen[flagged])
        ref_freq[flagged] = np.where(settled, cand[np.arange(flagged.size), jb], np.nan)
        ref_speed[flagged] = np.where(settled, best, np.nan)
        ref_at_search[flagged] = np.where(settled, at_search, np.nan)
    # the best frequency the check settles on: the reference's where it ran, else the scan's
    moved = np.where(np.isfinite(ref_freq), ref_freq, scan_freq) / freqs - 1.0

    args.out.mkdir(parents=True, exist_ok=True)
    pd.DataFrame({"design": labels, "direction": np.where(push > 0, "push", "pull"), "load_N": loads,
                  "best_frequency_Hz": freqs, "speed_mm_s": 1e3 * speeds, "scan_best_frequency_Hz": scan_freq,
                  "scan_best_speed_mm_s": 1e3 * scan_best, "screen_shortfall": screen,
                  "reference_at_search_mm_s": 1e3 * ref_at_search, "reference_best_frequency_Hz": ref_freq,
                  "reference_best_speed_mm_s": 1e3 * ref_speed,
                  "shortfall": short,
                  "scan_runs_ok": ok.sum(axis=1), "best_at_grid_end": at_end}).to_csv(args.out / "peak_search.csv",
                                                                                      index=False)
    inner = ~at_end

    def row(what, x):
        p = np.percentile(x, [50, 90, 99])
        return (f"| {what} | {100 * p[0]:.2f} % | {100 * p[1]:.2f} % | {100 * p[2]:.2f} % | {100 * x.max():.2f} % | "
                f"{int((x > 0.01).sum())} | {int((x > 0.05).sum())} |")

    lines = [
        "# The peak search against a dense frequency scan", "",
        f"`python scripts/check_peak_search.py` ({n} distinct settled points of the study in `{args.study}`; "
        f"{2 * k} more frequencies each, evenly in log f out to a factor {step:.2f} either side of the best and "
        f"within the grid's {grid[0]:g}..{grid[-1]:g} Hz; {pts.size} runs, {secs:.0f} s, the study's engine "
        "settings). Shortfall: (scan's best - search's speed) / max(scan's best, 0.1 mm/s), where the scan's "
        f"best beats the search by more than {100 * args.confirm:g} % (the screen: {flagged.size} points) the "
        f"reference's: from rest for {REFERENCE_TAUS:g} rotor-coupler time constants at the search's frequency "
        f"and the scan's {CONFIRM_RUNS} fastest ({flagged.size * (1 + CONFIRM_RUNS)} runs at most, "
        f"{ref_secs:.0f} s).", "",
        "| points | median | 90 % | 99 % | largest | short by > 1 % | > 5 % |",
        "| --- | --- | --- | --- | --- | --- | --- |",
        row(f"all {n}", short),
        row(f"{int(inner.sum())} with their best inside the grid", short[inner]),
        *([row(f"{int(at_end.sum())} with their best at an end of the grid", short[at_end])] if at_end.any() else []),
        "", f"The best frequency moved (scan against search) by a median of {100 * np.median(np.abs(moved)):.1f} %, "
        f"90 % of points within {100 * np.percentile(np.abs(moved), 90):.1f} %, "
        f"at most {100 * np.abs(moved).max():.1f} %.",
        "",
        "Largest shortfalls:", "",
        "| design | direction | load N | search: f Hz, mm/s | scan: f Hz, mm/s (screen) | reference: at the "
        "search's f; best f Hz, mm/s | short |",
        "| --- | --- | --- | --- | --- | --- | --- |",
    ]

    def reference(i):
        if not np.isfinite(ref_freq[i]):
            return "-"
        return f"{1e3 * ref_at_search[i]:.4f}; {ref_freq[i]:.0f}, {1e3 * ref_speed[i]:.4f}"

    for i in np.argsort(-np.maximum(short, screen))[:8]:
        lines.append(f"| {labels[i]} | {'push' if push[i] else 'pull'} | {loads[i]:.0f} | {freqs[i]:.0f}, "
                     f"{1e3 * speeds[i]:.4f} | {scan_freq[i]:.0f}, {1e3 * scan_best[i]:.4f} "
                     f"({100 * screen[i]:.2f} %) | {reference(i)} | {100 * short[i]:.2f} % |")
    (args.out / "peak_search.md").write_text("\n".join(lines) + "\n")
    print("\n".join(lines))
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
