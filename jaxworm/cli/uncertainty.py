"""``jaxworm uncertainty``: prediction bands and the robustness of the paper's findings.

The study is :mod:`jaxworm.studies.analyses.uncertainty`; this module parses, calls it and writes.
"""

from __future__ import annotations

import time

from ._common import (
    Progress,
    UsageError,
    add_budget_options,
    add_chunk_option,
    add_figure_options,
    add_worker_options,
    check_budget,
    frequencies_arg,
    nonnegative_int,
    note_interrupted,
    number_text,
    output_folder,
    positive_int,
    record,
    reserved,
    worker_count,
    write_csv,
)

#: The sub-commands of this module and their one-line help (``jaxworm --help`` lists them without
#: importing what they run).
COMMANDS = {
    "uncertainty": "draw the estimated parameters jointly: speed-load bands and findings' robustness",
}


def register(sub) -> None:
    from jaxworm.studies.sweeps import defaults  # the study's grid; the study itself imports jax

    p = sub.add_parser(
        "uncertainty", help=COMMANDS["uncertainty"],
        description="Draw every [est.] parameter of the prototype jointly (scrambled Sobol', N a power of two) "
        "and write DIR/bands.csv (5/50/95 % speed and power density per load over the draws that reproduce "
        "the measured speed at 500 N; DIR/bands_all.csv over all draws), DIR/bands.png, "
        "DIR/bands_weighted.csv (over every draw, each weighed by the likelihood of the prototype's measured "
        "speed at 500 N, rated load and stall load), DIR/findings.csv (for each section-5 finding of the paper, the "
        "fraction of drawn models where it holds, kept and weighted), DIR/runs.csv (every run) and DIR/samples.csv "
        "(every drawn model, its measured points and weight). Finished chunks are kept in DIR/.chunks/ until every "
        "file is written; run the same command again after an interruption to resume.")
    p.add_argument("--samples", type=positive_int, required=True, metavar="N",
                   help="number of drawn models, a power of two (e.g. 256)")
    p.add_argument("--out", type=output_folder, required=True, metavar="DIR", help="output folder")
    p.add_argument("--seed", type=nonnegative_int, default=0, help="scrambling seed (default 0)")
    p.add_argument("--frequencies", type=frequencies_arg, default=None, metavar="LIST",
                   help="coarse frequency grid of each peak search in Hz (default "
                   f"{number_text(defaults.UNCERTAINTY_GRID_HZ)})")
    p.add_argument("--refine", type=nonnegative_int, default=2, metavar="K",
                   help="frequencies added around each coarse peak (default 2)")
    p.add_argument("--measure-periods", type=positive_int, default=4, metavar="K",
                   help="even number of drive periods over which speed is measured (default 4)")
    p.add_argument("--compliance", choices=("bond", "placements"), default="bond",
                   help="where the loop's compliance beyond its modelled parts sits: in the fitted bond layers "
                   "(bond, default) or shared anew in each draw among the bond layers, the support plate, the "
                   "housing joints and the stack's base (placements; "
                   "jaxworm.studies.analyses.uncertainty.place_compliance)")
    add_budget_options(p)
    add_worker_options(p)
    add_chunk_option(p)
    add_figure_options(p)
    from jaxworm.parallel.executors import add_executor_options

    add_executor_options(p)
    p.set_defaults(func=run)


#: The command of the study's output set (:class:`jaxworm.io.outputs.OutputSet`).
COMMAND = "jaxworm uncertainty"


def run(args) -> int:
    from jaxworm.studies.analyses import uncertainty as unc

    n = args.samples
    if n & (n - 1):
        raise UsageError(f"--samples must be a power of two (Sobol' balance), got {n}")
    if n < unc.MIN_SAMPLES:
        raise UsageError(f"--samples {n}: the 5-95 % bands and the findings' fractions need at least "
                         f"{unc.MIN_SAMPLES} drawn models (with fewer, no model lies beyond the 5 % points)")
    if args.measure_periods % 2:
        raise UsageError("--measure-periods must be even")
    from jaxworm.engine.plans import RunConfig
    from jaxworm.io import outputs
    from jaxworm.io import store as st
    from jaxworm.parallel.executors import executor_from_args
    from jaxworm.plots.uncertainty import MEASURED_POWER_DENSITY, speed_load_band
    from jaxworm.studies.sweeps import budget

    config = RunConfig(n_measure=args.measure_periods)  # a steady start: no settling time to set
    grid = unc.GRID_HZ if args.frequencies is None else tuple(args.frequencies)
    # the counts alone first (each model's runs, before any is drawn), then the study's own estimate
    runs_per_model = len(unc.BAND_LOADS_N) + (len(unc.sweep_cases()) - 1) * len(unc.STUDY_LOADS_N)
    check_budget(args, budget.size_budget("uncertainty", designs=n, loads=runs_per_model,
                                          runs_per_point=len(grid) + args.refine, periods=config.n_measure + 1))
    cost = check_budget(args, unc.study_budget(n, config=config, grid_Hz=grid, refine_points=args.refine))
    executor = executor_from_args(args)
    workers = worker_count(args)
    t0 = time.perf_counter()
    out = args.out
    store = out / ".chunks"
    tables = ["bands.csv", "bands_all.csv", "bands_weighted.csv", "findings.csv", "runs.csv", "samples.csv"]
    figure = f"bands.{args.format}"
    names = tables + [f"{t}.meta.json" for t in tables] + [figure]
    outputs.OutputSet.check(out, COMMAND)
    with reserved(outputs.OutputSet.paths(out, names), folders={f"the chunk store of {out}": store}, own_folder=out), \
            st.locked(store):  # one run into this folder at a time, until its last file is written
        note_interrupted(out)
        if args.fresh:
            st.ChunkStore.discard(store)
        res = unc.study(n, seed=args.seed, config=config, grid_Hz=grid, refine_points=args.refine, workers=workers,
                        chunk_points=args.chunk_points, store=store, keep_store=True, executor=executor,
                        progress=Progress(f"uncertainty (N = {n})"),
                        placements=args.compliance == "placements")
        fields = [e.field for e in unc.drawn_ranges()] + ["misc_mass_kg"]
        if res.placements:
            fields += [e.field for e in unc.placement_ranges()]
        title = f"prototype: {len(res.consistent)} of {n} drawn models consistent with the measurement"
        ranges = unc.drawn_ranges() + (unc.placement_ranges() if res.placements else [])
        meta = record(args, {"run_config": config, "frequency_grid_Hz": grid, "ranges": ranges,
                             "measured_points": unc.MEASURED_POINTS,
                             "effective_sample_size": res.effective_sample_size},
                      seed=args.seed, budget=cost, run=res.info)
        with outputs.OutputSet(out, COMMAND, names, provenance=meta):
            write_csv(out / "bands.csv", res.bands, meta, columns=unc.BAND_COLUMNS)
            write_csv(out / "bands_all.csv", res.bands_all, meta, columns=unc.BAND_COLUMNS)
            write_csv(out / "bands_weighted.csv", res.bands_weighted, meta, columns=unc.BAND_COLUMNS)
            write_csv(out / "findings.csv", res.findings, meta, columns=unc.FINDING_COLUMNS)
            write_csv(out / "runs.csv", res.runs, meta, columns=("model", "factor", "value", "load_N", "speed_mm_s",
                                                                 "power_density_W_per_kg", "status", "buildable",
                                                                 "binding_limit"))
            measured = list(unc.MEASURED_POINTS)
            write_csv(out / "samples.csv", [{"model": i, **{f: float(getattr(m, f)) for f in fields},
                                             **{k: res.points[i][k] for k in measured}, "weight": res.weights[i]}
                                            for i, m in enumerate(res.models)], meta,
                      columns=["model", *fields, *measured, "weight"])
            outputs.write_with(out / figure, lambda tmp: speed_load_band(res.bands, tmp, title=title, dpi=args.dpi))
        st.ChunkStore.discard(store)  # every output is written: the chunks are no longer needed
    wall = time.perf_counter() - t0
    load, measured = MEASURED_POWER_DENSITY
    inside = unc.band_contains(res.bands, load, measured) if load in [r["load_N"] for r in res.bands] else None
    inside_all = unc.band_contains(res.bands_all, load, measured) if inside is not None else None
    load_c, lo_c, hi_c = unc.CONDITION
    info = res.info
    resumed = f", {info['chunks_resumed']} of {info['n_chunks']} chunks resumed" if info["chunks_resumed"] else ""
    print(f"{n} models, {len(res.runs)} runs in {wall:.0f} s; wrote {out}/bands.csv, "
          f"bands_all.csv, findings.csv, runs.csv, samples.csv, {figure}")
    print(f"wall time {wall:.1f} s, {info['simulated_steps']:.3g} simulated steps, {info['workers']} worker(s), "
          f"{info['n_chunks']} chunks{resumed}")
    print(f"{len(res.consistent)} of {n} drawn models reproduce the measured speed at {load_c:g} N "
          f"({lo_c:g}..{hi_c:g} mm/s); bands and findings are over those (bands_all.csv: over all)")
    print(f"weighed by the likelihood of the measured {', '.join(unc.MEASURED_POINTS.values())}: effective sample size "
          f"{res.effective_sample_size:.1f} of {n} (bands_weighted.csv, findings.csv's weighted column)")
    for row in res.bands:
        print(f"  {row['load_N']:5.0f} N: speed {row['speed_p5_mm_s']:.2f} / {row['speed_p50_mm_s']:.2f} / "
              f"{row['speed_p95_mm_s']:.2f} mm/s, power density {row['power_density_p5_W_per_kg']:.2f} / "
              f"{row['power_density_p50_W_per_kg']:.2f} / {row['power_density_p95_W_per_kg']:.2f} W/kg")
    print(f"measured {measured} W/kg at {load:g} N inside the 5..95 % band: {inside} (over all draws: {inside_all})")
    for row in res.findings:
        print(f"  Fig. {row['figure']}: {row['fraction_holding']:.2f} of {row['models']} models "
              f"({row['fraction_holding_weighted']:.2f} weighted): {row['finding']}")
    return 0
