"""The steady start against long runs from rest: accuracy, honesty of the status, and cost.

    python scripts/check_steady_start.py [--points study|table|grid] [--study DIR] [--out results/engine]
    python scripts/check_steady_start.py --points table --table results/grid9/grid9.parquet --sample 256

The points are either every row of a nine-figure study (``--points study``, the default: each
design, direction and load at the best frequency the study found, read from ``--study``, default
``results/study``), a random sample of the rows with a speed of a sweep's table (``--points table``:
``--sample`` rows of ``--table``, drawn with ``--seed``, or with ``--top K`` its K best ``ok`` rows at
each load; written as ``steady_vs_rest_<table>.*``, ``steady_vs_rest_<table>_topK.*``), or a
fixed grid (``--points grid``: the prototype; coupler wire 0.6x and 1.6x,
whose rotor-coupler time constants are 0.65 s and 0.013 s; a 1.4x stator; a 1.6x stack; a 0.8x nut; a
0.5x housing wall; at 100..700 N and the six frequencies of the sweeps' coarse grid: 168 runs).

The reference is a start from rest settled for 60 rotor-coupler time constants (at most 30 s),
measured over the same window as every candidate (the sweeps' ``n_measure``), so that the
comparison is of the starts alone. 20 time constants, the length first asked for, is itself a
candidate: some points drift at an even rate for hundreds of periods (the prototype at 300 N /
103 Hz for ~250) and are not settled by then. With ``--points study`` or ``table`` the first row is
what the study or the table itself reports at those points (its peak searches' cold checks, or the best
run where that started cold or alone settled within the check's agreement): the accuracy of its
tables, not of a start. Each candidate is scored by how many points it reports ``ok`` among those the
reference settles, the largest and 95th-percentile error of its ``ok`` points, how many ``ok`` points
are off by more than 0.3 %, how many it flags although they are within 0.3 %, and its mean steps per
run. Writes ``steady_vs_rest.csv`` (every run) and
``steady_vs_rest.md`` (``steady_vs_rest_<table>.*`` for ``--points table``).
"""

from __future__ import annotations

import argparse
import dataclasses
import time
from pathlib import Path

import numpy as np

GRID_DESIGNS = [{}, {"coupler_wire_diameter": 0.6}, {"coupler_wire_diameter": 1.6}, {"stator_diameter": 1.4},
                {"stack_length": 1.6}, {"nut_diameter": 0.8}, {"housing_thickness": 0.5}]
GRID_LOADS_N = (100.0, 300.0, 500.0, 700.0)
TOL = 3e-3
REFERENCE_TAUS, REFERENCE_MAX_S = 60.0, 30.0


def grid_points(engine, Case):
    from jaxworm.engine.peak import DEFAULT_GRID_HZ

    cases, push, loads, freqs = [], [], [], []
    for fd in GRID_DESIGNS:
        for load in GRID_LOADS_N:
            for f in DEFAULT_GRID_HZ:
                cases.append(Case.of(fd))
                push.append(1.0)
                loads.append(load)
                freqs.append(f)
    return cases, np.array(push), np.array(loads), np.array(freqs)


def study_points(study: Path):
    """Every row of a study with a speed: its design, direction, load and best frequency, its table's
    envelope, and the speed (m/s) and status the study reports there."""
    import pandas as pd

    from jaxworm.io.tables import read_metadata
    from jaxworm.studies.sweeps.sweep import one_factor_cases

    files = sorted(study.glob("fig*.csv"))
    if not files:
        raise SystemExit(f"no study tables (fig*.csv) in {study}: run `jaxworm study --out {study}` first")
    cases, push, loads, freqs, envelopes, speeds, status = [], [], [], [], [], [], []
    for path in files:
        # the table's designs as the study made them: its envelope from the table's provenance
        envelope = read_metadata(path)["settings"]["envelope"]
        for row in pd.read_csv(path).itertuples():
            if not np.isfinite(row.best_frequency_Hz):
                continue
            cases.append(one_factor_cases(row.factor, [row.factor_value])[0])
            envelopes.append(envelope)
            push.append(1.0 if row.direction == "push" else 0.0)
            loads.append(float(row.load_N))
            freqs.append(float(row.best_frequency_Hz))
            speeds.append(1e-3 * float(row.speed_mm_s))
            status.append(str(row.status))
    return cases, np.array(push), np.array(loads), np.array(freqs), envelopes, np.array(speeds), np.array(status)


def sample_rows(frame, sample: int, seed: int, top: int = 0):
    """``sample`` of a table's rows with a speed (all of them if there are fewer), drawn with ``seed``, in
    the table's order; with ``top`` > 0 instead the ``top`` best designs at each load that the grid
    report ranks (:func:`jaxworm.studies.analyses.grid_report.best_designs`)."""
    rows = frame[np.isfinite(frame["best_frequency_Hz"].to_numpy(float))]
    if top > 0:
        from jaxworm.studies.analyses.grid_report import best_designs

        return best_designs(rows, top)
    if sample < len(rows):
        rows = rows.iloc[np.sort(np.random.default_rng(seed).choice(len(rows), sample, replace=False))]
    return rows


def table_points(table: Path, sample: int, seed: int, top: int = 0):
    """Rows with a speed of a sweep's table (a column per factor, as ``jaxworm sweep`` writes it),
    ``sample`` of them drawn at random or the ``top`` best at each load (:func:`sample_rows`): as
    :func:`study_points` gives them."""
    from jaxworm.io.tables import read_table
    from jaxworm.physics.factors import CONTINUOUS_FACTORS
    from jaxworm.studies.sweeps.sweep import Case

    frame, meta = read_table(table)
    settings = meta.get("settings", {})
    if "envelope" not in settings or "direction" not in settings:
        raise SystemExit(f"{table}: no sweep provenance (its envelope and direction): not a table of `jaxworm sweep`")
    rows = sample_rows(frame, sample, seed, top)
    factors = [f for f in CONTINUOUS_FACTORS if f in rows.columns]
    cases = [Case.of({f: getattr(r, f) for f in factors}, getattr(r, "tube_material", None))
             for r in rows.itertuples()]
    push = np.full(len(rows), 1.0 if settings["direction"] == "push" else 0.0)
    return (cases, push, rows["load_N"].to_numpy(float), rows["best_frequency_Hz"].to_numpy(float),
            [settings["envelope"]] * len(rows), 1e-3 * rows["speed_mm_s"].to_numpy(float),
            rows["status"].astype(str).to_numpy())


def main() -> int:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--points", choices=("study", "table", "grid"), default="study")
    ap.add_argument("--study", type=Path, default=Path("results/study"))
    ap.add_argument("--table", type=Path, default=Path("results/grid9/grid9.parquet"))
    ap.add_argument("--sample", type=int, default=256, help="rows drawn from --table (default 256)")
    ap.add_argument("--seed", type=int, default=0)
    ap.add_argument("--top", type=int, default=0, metavar="K",
                    help="instead of a sample, the K best ok rows of --table at each load (by power density)")
    ap.add_argument("--out", type=Path, default=Path("results/engine"))
    args = ap.parse_args()

    from jaxworm.engine import xla_flags

    xla_flags.configure()
    import pandas as pd

    from jaxworm.engine import batch as engine
    from jaxworm.engine.observables import STATUS
    from jaxworm.physics.choices import DEFAULT_ENVELOPE
    from jaxworm.studies.sweeps.sweep import DEFAULT_SETTLING, SWEEP_CONFIG, Case, case_designs

    if args.points == "study":
        cases, push, loads, freqs, envelopes, reported, reported_status = study_points(args.study)
        what = f"the {len(cases)} points of the study in `{args.study}` at their best frequencies"
    elif args.points == "table":
        if args.sample < 1:
            raise SystemExit("--sample must be >= 1")
        cases, push, loads, freqs, envelopes, reported, reported_status = table_points(args.table, args.sample,
                                                                                        args.seed, args.top)
        chosen = (f"the {args.top} best `ok` at each load" if args.top > 0
                  else f"drawn at random (seed {args.seed})")
        what = f"{len(cases)} rows with a speed of `{args.table}`, {chosen}, at their best frequencies"
    else:
        cases, push, loads, freqs = grid_points(engine, Case)
        envelopes = DEFAULT_ENVELOPE
        what = f"{len(cases)} runs: {len(GRID_DESIGNS)} designs x {len(GRID_LOADS_N)} loads x 6 frequencies"
    designs = case_designs(cases, envelope=envelopes)

    def run(cfg, settling=None):
        t0 = time.perf_counter()
        r = engine.run_points(designs, push, loads, freqs, cfg, settling=settling, batch=32)
        return r, time.perf_counter() - t0

    rest = dataclasses.replace(SWEEP_CONFIG, start="rest", settle_s=0.0)
    ref, ref_s = run(rest, dataclasses.replace(DEFAULT_SETTLING, taus=REFERENCE_TAUS, max_s=REFERENCE_MAX_S))
    good = (ref["status"] == 0) & (np.abs(ref["speed_m_per_s"]) > 2e-5)
    candidates = [
        ("steady (default)", SWEEP_CONFIG, None),
        ("steady, wind_tol 2e-4", dataclasses.replace(SWEEP_CONFIG, wind_tol=2e-4), None),
        ("rest, 20 tau (at most 20 s)", rest, dataclasses.replace(DEFAULT_SETTLING, taus=20.0, max_s=20.0)),
        ("rest, 5 tau in 0.4..0.8 s", dataclasses.replace(SWEEP_CONFIG, start="rest"), DEFAULT_SETTLING),
    ]
    rows, table = [], []
    results = []
    if args.points in ("study", "table"):
        # what the study reports: at each point's best frequency the cold check of the search's best run
        # (RunConfig.confirm), or that run itself where it started cold or where only it settled and the two
        # agree (no run here; steps per run are not in the tables)
        code = np.array([STATUS.get(s, -1) for s in reported_status])
        results.append((f"the {args.points}'s reported speeds (its searches' cold checks)",
                        {"speed_m_per_s": reported, "status": code, "n_steps": np.full(code.size, np.nan)}, np.nan))
    results += [(name, *run(cfg, settling)) for name, cfg, settling in candidates]
    for name, r, secs in results:
        err = r["speed_m_per_s"] / ref["speed_m_per_s"] - 1.0
        ok = good & (r["status"] == 0)
        table.append({
            "start": name, "steps_per_run": float(np.mean(r["n_steps"])), "ok": int(ok.sum()), "of": int(good.sum()),
            "max_abs_err_ok_pct": 100 * float(np.abs(err[ok]).max()),
            "p95_abs_err_ok_pct": 100 * float(np.percentile(np.abs(err[ok]), 95)),
            "ok_but_off": int((ok & (np.abs(err) > TOL)).sum()),
            "flagged_but_within": int((good & (r["status"] != 0) & (np.abs(err) <= TOL)).sum()),
            "wall_s": secs,
        })
        for i, case in enumerate(cases):
            design = ",".join([f"{k}={v}" for k, v in case.factors] + ([case.material] if case.material else [])) or (
                "prototype")
            rows.append({"start": name, "design": design, "direction": "push" if push[i] else "pull",
                         "load_N": loads[i], "frequency_Hz": freqs[i], "speed_mm_s": 1e3 * r["speed_m_per_s"][i],
                         "reference_mm_s": 1e3 * ref["speed_m_per_s"][i], "rel_err": err[i],
                         "status": int(r["status"][i]), "reference_status": int(ref["status"][i]),
                         "steps": r["n_steps"][i], "reference_steps": int(ref["n_steps"][i])})
        print(table[-1], flush=True)
    args.out.mkdir(parents=True, exist_ok=True)
    frame = pd.DataFrame(rows)
    frame["steps"] = frame["steps"].astype("Int64")  # none for the study's own rows
    stem = "steady_vs_rest" if args.points != "table" else (
        f"steady_vs_rest_{args.table.stem}" + (f"_top{args.top}" if args.top > 0 else ""))
    frame.to_csv(args.out / f"{stem}.csv", index=False)
    t = pd.DataFrame(table)
    command = "python scripts/check_steady_start.py" + {
        "grid": " --points grid", "study": "",
        "table": f" --points table --table {args.table} "
                 + (f"--top {args.top}" if args.top > 0 else f"--sample {args.sample} --seed {args.seed}")}[args.points]
    lines = ["# Steady start against long runs from rest", "",
             f"`{command}` ({what}; reference: from rest, {REFERENCE_TAUS:.0f} rotor-coupler time constants, at "
             f"most {REFERENCE_MAX_S:.0f} s, {ref['n_steps'].mean():.3g} steps per run, {ref_s:.0f} s; "
             f"{int(good.sum())} of {good.size} reference runs settle; every run measured over "
             f"{SWEEP_CONFIG.n_measure} periods).", "",
             "| start | steps per run | ok / settled | max err of ok (%) | p95 err of ok (%) | ok but off > 0.3 % "
             "| flagged but within 0.3 % | wall (s) |",
             "| --- | --- | --- | --- | --- | --- | --- | --- |"]
    def num(x, fmt):
        return "-" if not np.isfinite(x) else format(x, fmt)

    for _, row in t.iterrows():
        lines.append(f"| {row.start} | {num(row.steps_per_run, '.3g')} | {row.ok} / {row.of} | "
                     f"{row.max_abs_err_ok_pct:.2f} | {row.p95_abs_err_ok_pct:.2f} | {row.ok_but_off} | "
                     f"{row.flagged_but_within} | {num(row.wall_s, '.0f')} |")
    (args.out / f"{stem}.md").write_text("\n".join(lines) + "\n")
    print("\n".join(lines))
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
