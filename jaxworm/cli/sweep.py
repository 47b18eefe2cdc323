"""``jaxworm sweep``, ``jaxworm study`` and ``jaxworm sensitivity``: batched design-space runs.

``sweep`` runs one TOML sweep spec (a shipped one by name, from ``jaxworm/studies/sweeps/specs/``, or any
file by path) and writes its table and figure;
``study`` runs the paper's nine figures in one batched run; ``sensitivity`` samples all continuous
factors together and writes Sobol indices of power density at each load. Long runs keep finished
chunks on disk and resume from them when run again with the same arguments.
"""

from __future__ import annotations

import argparse
import contextlib
import dataclasses
import math
import sys
import time
from pathlib import Path

import numpy as np

from ._common import (
    Progress,
    UsageError,
    add_budget_options,
    add_chunk_option,
    add_figure_options,
    add_start_option,
    add_worker_options,
    check_budget,
    figure_path,
    nonnegative_float,
    nonnegative_int,
    note_interrupted,
    output_file,
    output_folder,
    positive_int,
    record,
    reserved,
    worker_count,
)

#: The sub-commands of this module and their one-line help (``jaxworm --help`` lists them without
#: importing what they run).
COMMANDS = {
    "sweep": "one design-factor sweep from a TOML spec (Figs. 11-15)",
    "study": "the paper's nine design-factor figures in one batched run",
    "sensitivity": "Sobol sensitivity of power density to all factors together",
}


def _add_run_options(p: argparse.ArgumentParser, envelope: str | None = None) -> None:
    from jaxworm.physics.choices import ENVELOPES  # not the factors: they import jax

    p.add_argument("--envelope", choices=ENVELOPES, default=envelope,
                   help="how the housing follows resized parts: grow (its diameter, support plates and tube "
                   "length follow the parts at the prototype's clearances and walls) or fixed (the paper's 49 mm "
                   "envelope) (default: " + (envelope or "the spec's; one-factor specs fixed, grids grow") + ")")
    add_start_option(p, default=None)
    add_worker_options(p)
    add_chunk_option(p)
    p.add_argument("--settle", type=nonnegative_float, default=None, metavar="S",
                   help="least simulated seconds of settling before speed is measured (default: the spec's, "
                   "else 0.4)")
    p.add_argument("--settle-taus", type=nonnegative_float, default=None, metavar="K",
                   help="settle each design for K rotor-coupler time constants, at least --settle and at most "
                   "--max-settle (default 5; 0: --settle for every design)")
    p.add_argument("--max-settle", type=nonnegative_float, default=None, metavar="S",
                   help="most simulated seconds of settling (default 0.8); designs it leaves less than three "
                   "time constants are reported not_steady")
    p.add_argument("--measure-periods", type=positive_int, default=None, metavar="K",
                   help="even number of drive periods over which speed is measured")
    from jaxworm.parallel.executors import add_executor_options

    add_executor_options(p)
    add_budget_options(p)
    add_figure_options(p)


def _config(args, spec_config=None):
    from jaxworm.studies.sweeps.sweep import SWEEP_CONFIG

    cfg = spec_config or SWEEP_CONFIG
    changes = {}
    if getattr(args, "start", None) is not None:
        changes["start"] = args.start
    if args.settle is not None:
        changes["settle_s"] = args.settle
    if args.measure_periods is not None:
        if args.measure_periods % 2 or args.measure_periods < 2:
            raise UsageError("--measure-periods must be an even number >= 2")
        changes["n_measure"] = args.measure_periods
    cfg = dataclasses.replace(cfg, **changes) if changes else cfg
    given = [name for name, value in (("--settle", args.settle), ("--settle-taus", args.settle_taus),
                                      ("--max-settle", args.max_settle)) if value is not None]
    if given and cfg.start == "steady":  # they would be ignored: say so rather than run without them
        raise UsageError(f"{', '.join(given)} set how long a start from rest settles; a steady start (the default) "
                         "runs until its coupler wind-ups are at rest: add --start rest to settle for a set time")
    return cfg


def _settling(args, spec_settling):
    from jaxworm.studies.sweeps.sweep import DEFAULT_SETTLING

    settling = spec_settling
    if args.settle_taus == 0:
        return None
    changes = {}
    if args.settle_taus is not None:
        changes["taus"] = args.settle_taus
    if args.max_settle is not None:
        changes["max_s"] = args.max_settle
    if changes:
        settling = dataclasses.replace(settling or DEFAULT_SETTLING, **changes)
    return settling


def _executor(args):
    from jaxworm.parallel.executors import executor_from_args

    return executor_from_args(args)


def write_csv(rows: list[dict], path: Path, meta: dict) -> Path:
    """Rows of a sweep as CSV (numbers with 6 significant digits, NaN as empty), written atomically,
    and their provenance beside them (``F.csv.meta.json``)."""
    from jaxworm.io import outputs
    from jaxworm.io.tables import write_sidecar
    from jaxworm.studies.sweeps.sweep import CSV_COLUMNS

    def fmt(v):
        if isinstance(v, float):
            return "" if math.isnan(v) else f"{v:.6g}"
        return v

    outputs.write_csv_rows(path, CSV_COLUMNS, rows, fmt)
    write_sidecar(path, meta)
    return path


def _check_specs(specs) -> None:
    """Refuse specs whose values the model cannot take: a factor value that is not a number > 0
    (a multiplier on the prototype; 0 divides by zero in the factor laws) and coarse frequencies
    outside the model's validity range. Positive values outside the physical limits are run and
    reported ``infeasible``."""
    import jaxworm
    from jaxworm.engine import timestep

    for spec in specs:
        src = getattr(spec, "source", "") or getattr(spec, "name", "spec")
        for case in spec.cases():
            for name, value in case.factors:
                if not (math.isfinite(value) and value > 0.0):
                    raise UsageError(f"{src}: {name} = {value:g}: a design factor is a multiplier on the prototype, "
                                     "a number > 0")
        if spec.grid_Hz is not None:
            dt, m = timestep.model_time_step(jaxworm.PROTOTYPE, spec.direction)
            problems = timestep.validity_problems(spec.grid_Hz, dt, m, what="frequencies.grid_Hz")
            if problems:
                raise UsageError(f"{src}: " + "; ".join(problems))


def _check_grid(grid, what: str = "--frequencies") -> None:
    import jaxworm
    from jaxworm.engine import timestep

    dt, m = timestep.model_time_step(jaxworm.PROTOTYPE, "push")
    problems = timestep.validity_problems(grid, dt, m, what=what)
    if problems:
        raise UsageError("; ".join(problems))


def _frame(rows):
    import pandas as pd

    from jaxworm.studies.sweeps.sweep import CSV_COLUMNS

    return pd.DataFrame(rows, columns=list(CSV_COLUMNS))


def _load_spec(path):
    from jaxworm.studies.sweeps.sweep_spec import load_spec

    return load_spec(path)


def note_unbuildable(name: str, factor: str, rows) -> None:
    """Print (stderr) which of a one-factor sweep's values give a design that cannot be built, grouped
    by the limit that binds (:mod:`jaxworm.physics.limits`), and whether they were run (their status
    says: a design outside the model, or one a plan leaves out, is ``infeasible``)."""
    kinds: dict[tuple[str, bool], list] = {}
    for row in rows:
        if row["buildable"]:
            continue
        key = (row["binding_limit"], row["status"] != "infeasible")
        if row["factor_value"] not in kinds.setdefault(key, []):
            kinds[key].append(row["factor_value"])
    for (kind, ran), values in kinds.items():
        shown = ", ".join(f"{v:g}" if isinstance(v, float) else str(v) for v in values)
        how = "simulated and marked (buildable = False)" if ran else "not simulated (infeasible)"
        print(f"note ({name}): at {factor} = {shown} the design cannot be built (binding limit {kind}): {how}",
              file=sys.stderr)


def _spec_plan(args, spec, cases=None):
    """The :class:`~jaxworm.studies.sweeps.sweep.SweepPlan` of ``spec`` (or of ``cases`` under its settings) with
    the command line's run options."""
    from jaxworm.studies.sweeps import sweep as sw

    return spec.plan(cases, config=_config(args, spec.run_config(sw.SWEEP_CONFIG)),
                     settling=_settling(args, spec.settling()), chunk_points=args.chunk_points,
                     envelope=getattr(args, "envelope", None))


def cmd_sweep(args) -> int:
    from jaxworm.io import store as st
    from jaxworm.plots.sweep import sweep_figure
    from jaxworm.studies.sweeps import budget
    from jaxworm.studies.sweeps import sweep as sw
    from jaxworm.studies.sweeps.sweep_spec import GridSpec

    from .explore import sweep_grid, sweep_provenance

    spec = _load_spec(args.spec)
    grid = isinstance(spec, GridSpec)
    _check_size(args, "sweep", designs=spec.n_designs if grid else len(spec.values), loads=len(spec.loads_N),
                grid_Hz=spec.grid_Hz or sw.DEFAULT_GRID_HZ,
                refine_points=sw.DEFAULT_REFINE_POINTS if spec.refine_points is None else spec.refine_points,
                config=_config(args, spec.run_config(sw.SWEEP_CONFIG)))
    _check_specs([spec])
    plan = _spec_plan(args, spec)
    estimate = budget.plan_estimate(plan, "sweep")
    check_budget(args, estimate.budget)  # the estimate's numbers go into the table's provenance
    store = args.out.with_name(args.out.name + ".parts")
    files = {"--out": args.out}
    if not grid and not args.no_plot:
        files[f"the figure of --out {args.out}"] = args.out.with_suffix(".png")
    if grid and args.out.suffix.lower() == ".csv":
        from jaxworm.io.tables import sidecar_path

        files[f"the provenance of --out {args.out}"] = sidecar_path(args.out)
    with reserved(files, folders={f"the chunk store of --out {args.out}": store}, inputs={"SPEC": args.spec}), \
            st.locked(store):  # one run into this store and these outputs, until its last file is written
        if args.fresh:
            sw.ChunkStore.discard(store)
        if isinstance(spec, GridSpec):  # several factors: one row per design and load (jaxworm.cli.explore)
            rc = sweep_grid(args, spec, plan, estimate, store=store, workers=worker_count(args))
            sw.ChunkStore.discard(store)  # after the table is written
            return rc
        t0 = time.perf_counter()
        res = sw.run_plan(plan, workers=worker_count(args), store=store, executor=_executor(args),
                          progress=Progress(f"sweep {spec.name}"), keep_store=True)
        wall = time.perf_counter() - t0
        rows = res.rows()
        meta = sweep_provenance(spec, plan, workers=worker_count(args), budget=estimate.as_dict(), run=res.info)
        note_unbuildable(spec.name, spec.factor, rows)
        if args.out.suffix.lower() == ".parquet":  # with its provenance under the metadata key "jaxworm"
            from jaxworm.io.tables import write_table

            write_table(_frame(rows), args.out, meta)
        else:
            write_csv(rows, args.out, meta)
        if not args.no_plot:
            _figure(sweep_figure, _frame(rows), figure_path(args, args.out), title=spec.title, dpi=args.dpi)
        sw.ChunkStore.discard(store)  # every output is written: the chunks are no longer needed
    _report(res, wall, args.out)
    return 0


def _check_size(args, what: str, *, designs, loads, grid_Hz, refine_points, config) -> None:
    """Refuse a request whose counts alone (designs, loads, frequencies a point) exceed the budget
    (:func:`jaxworm.studies.sweeps.budget.size_budget`), before any design is drawn or listed."""
    from jaxworm.studies.sweeps import budget

    check_budget(args, budget.size_budget(what, designs=designs, loads=loads,
                                          runs_per_point=len(grid_Hz) + refine_points + config.check_runs,
                                          periods=config.n_measure + 1))


def _figure(plot, data, path, **kw):
    """A figure written atomically (:mod:`jaxworm.io.outputs`) by a plotting function ``plot(data, path, **kw)``."""
    from jaxworm.io import outputs

    return outputs.write_with(path, lambda tmp: plot(data, tmp, **kw))


def _figure_job(job):
    """:func:`_figure` of one ``(plot, data, path, keywords)``: a task a worker process can take."""
    plot, data, path, kw = job
    return _figure(plot, data, path, **kw)


def _report(res, wall, out) -> None:
    info = res.info
    rate = info["simulated_steps"] / info["compute_s"] if info["compute_s"] > 0 else float("nan")
    resumed = f", {info['chunks_resumed']} chunks resumed" if info["chunks_resumed"] else ""
    print(f"wrote {out}: {len(res.cases) * res.loads_N.size} rows, {info['points']} points simulated in "
          f"{info['n_chunks']} chunks{resumed}; wall time {wall:.1f} s, {info['workers']} worker(s), "
          f"{rate:.3g} simulated steps/s")


def cmd_study(args) -> int:
    from jaxworm.io import outputs
    from jaxworm.io.tables import sidecar_path
    from jaxworm.studies.sweeps import budget
    from jaxworm.studies.sweeps.sweep_spec import paper_specs, study_plans

    t0 = time.perf_counter()
    specs = paper_specs(args.specs)
    out = args.out
    _check_specs(specs)
    # one batched run per group of specs that share loads, direction and run settings (the paper's
    # nine share them all, so this is one run)
    pairs = study_plans(specs, lambda spec: _spec_plan(args, spec))
    plans, groups = [plan for plan, _ in pairs], [members for _, members in pairs]
    fmt = args.format
    names = [f"{spec.name}.csv" for spec in specs] + [sidecar_path(f"{spec.name}.csv").name for spec in specs]
    if not args.no_plot:
        names += [f"{spec.name}.{fmt}" for spec in specs] + [f"study.{fmt}"]
    outputs.OutputSet.check(out, STUDY_COMMAND)
    sources = {f"the spec {spec.source}": Path(spec.source) for spec in specs if getattr(spec, "source", "")}
    # the workers start first: they import jax and load their kernels while the budget is checked and
    # the points are laid out here (~2 s each, side by side)
    with reserved(outputs.OutputSet.paths(out, names), folders={f"the chunk store of {out}": out / ".chunks"},
                  inputs=sources, own_folder=out), _workers_for(args, plans[0]) as pool:
        cost = check_budget(args, budget.combine("study", *(budget.plan_budget(plan, "study") for plan in plans)))
        return _run_study(args, specs, plans, groups, out, pool, t0, cost, names)


@contextlib.contextmanager
def _workers_for(args, plan):
    """The executor that ``args`` ask for, started for ``plan``'s kernel, closed on leaving."""
    from jaxworm.parallel.executors import make_executor

    warm = (plan.config.n_measure, plan.batch, plan.push)
    pool, owned = make_executor(_executor(args), worker_count(args), warm=warm)
    try:
        yield pool
    finally:
        if owned:
            pool.close()


#: The command of a study's output set (:class:`jaxworm.io.outputs.OutputSet`).
STUDY_COMMAND = "jaxworm study"


def _run_study(args, specs, plans, groups, out, pool, t0, cost, names) -> int:
    from jaxworm.io import outputs
    from jaxworm.io import store as st
    from jaxworm.plots.sweep import study_grid, sweep_figure
    from jaxworm.studies.sweeps import sweep as sw

    from .explore import sweep_provenance

    fmt = args.format
    note_interrupted(out)
    chunks = out / ".chunks"
    with st.locked(chunks):  # one study into this folder at a time, until its last file is written
        tables, titles, total_steps, compute_s, workers, stores, metas = {}, {}, 0, 0.0, 1, [], {}
        for g, (plan, members) in enumerate(zip(plans, groups, strict=True)):
            store = chunks / f"group{g}"
            stores.append(store)
            if args.fresh:
                sw.ChunkStore.discard(store)
            res = sw.run_plan(plan, store=store, executor=pool, keep_store=True,
                              progress=Progress(f"study ({len(members)} figures)"))
            total_steps += res.info["simulated_steps"]
            compute_s += res.info["compute_s"]
            workers = max(workers, res.info["workers"])
            rows = res.rows()
            start = 0
            for spec in members:
                n = len(spec.cases()) * len(plan.loads_N)
                tables[spec.name] = rows[start:start + n]
                titles[spec.name] = spec.title
                # each table's record: its spec, its group's run and the study's budget
                group = {**res.info, "group": g, "group_specs": [m.name for m in members]}
                metas[spec.name] = sweep_provenance(spec, plan, workers=worker_count(args), budget=cost, run=group)
                note_unbuildable(spec.name, spec.factor, tables[spec.name])
                start += n
        # every figure's numbers are in: write the set, tables first (the chunks stay until it is whole)
        study_meta = record(args, {"specs": [spec.name for spec in specs]}, budget=cost,
                            run={"simulated_steps": sum(m["run"]["simulated_steps"] for m in _group_metas(metas)),
                                 "groups": len(plans)})
        with outputs.OutputSet(out, STUDY_COMMAND, names, provenance=study_meta):
            for spec in specs:
                write_csv(tables[spec.name], out / f"{spec.name}.csv", metas[spec.name])
            frames = {name: _frame(rows) for name, rows in tables.items()}
            if not args.no_plot:  # drawn side by side in the workers, the largest first
                style = {"dpi": args.dpi}
                jobs = [(study_grid, frames, out / f"study.{fmt}", {"titles": titles, **style})]
                jobs += [(sweep_figure, frames[spec.name], out / f"{spec.name}.{fmt}", {"title": spec.title, **style})
                         for spec in specs]
                pool.map_local(_figure_job, jobs)
        for store in stores:
            sw.ChunkStore.discard(store)
    wall = time.perf_counter() - t0
    n_rows = sum(len(t) for t in tables.values())
    rate = total_steps / compute_s if compute_s > 0 else float("nan")
    print(f"study: {len(tables)} figures, {n_rows} rows written to {out}; wall time {wall:.1f} s "
          f"({workers} worker(s), {total_steps:.3g} simulated steps, {rate:.3g} steps/s)")
    return 0


def _group_metas(metas: dict) -> list[dict]:
    """One record per group of a study's tables (the tables of a group share its run)."""
    seen, out = set(), []
    for meta in metas.values():
        if meta["run"]["group"] not in seen:
            seen.add(meta["run"]["group"])
            out.append(meta)
    return out
#: The command of a sensitivity study's output set.
SENSITIVITY_COMMAND = "jaxworm sensitivity"


def cmd_sensitivity(args) -> int:
    from jaxworm.io import outputs
    from jaxworm.io import store as st
    from jaxworm.io.tables import write_table
    from jaxworm.plots.sweep import sensitivity_bars
    from jaxworm.studies.analyses import sensitivity as sa
    from jaxworm.studies.sweeps import budget
    from jaxworm.studies.sweeps import sweep as sw

    t0 = time.perf_counter()
    out = args.out
    if args.samples < sa.MIN_SOBOL_SAMPLES:
        raise UsageError(f"--samples {args.samples}: Sobol indices need at least {sa.MIN_SOBOL_SAMPLES} base samples "
                         f"(default {sa.DEFAULT_SAMPLES})")
    if args.frequencies is not None:
        _check_grid(args.frequencies)
        if len(args.frequencies) < 2:
            raise UsageError("--frequencies needs at least two frequencies")
    config = _config(args)
    if not args.reanalyse:  # the counts alone, before Saltelli's N (d + 2) designs are drawn
        _check_size(args, "sensitivity", designs=args.samples * (len(sa.DEFAULT_BOUNDS) + 2), loads=len(args.loads),
                    grid_Hz=sa.GRID_HZ if args.frequencies is None else args.frequencies,
                    refine_points=args.refine_points, config=config)
    plan = sa.SensitivityPlan(samples=args.samples, loads_N=args.loads, refine_points=args.refine_points,
                              envelope=args.envelope,
                              config=_config(args), settling=_settling(args, sw.DEFAULT_SETTLING), seed=args.seed,
                              **({} if args.frequencies is None else {"grid_Hz": args.frequencies}))
    samples_csv = out / "samples.csv"
    if args.reanalyse:
        if not samples_csv.is_file():
            raise UsageError(f"--reanalyse needs {samples_csv} from an earlier run")
        from jaxworm.io.inputs import SAMPLES

        from ._common import read_input

        samples = sa.read_samples(plan, read_input(samples_csv, SAMPLES).frame, source=samples_csv)
        cost = None
    else:
        cost = check_budget(args, budget.plan_budget(plan.sweep_plan(args.chunk_points), "sensitivity"))
    outputs.OutputSet.check(out, SENSITIVITY_COMMAND)
    store = out / ".chunks"
    fig = f"sensitivity.{args.format}"
    tables_out = ["samples.csv", "sensitivity.csv"]
    names_out = tables_out + [f"{n}.meta.json" for n in tables_out] + [fig]
    # --reanalyse reads samples.csv and keeps it (and its record, where there is one) as it is, in its set
    kept = ["samples.csv", "samples.csv.meta.json"] if args.reanalyse else []
    written = [n for n in names_out if n not in kept]
    names_out = [n for n in names_out if n in written or (out / n).is_file()]
    inputs = {"the samples --reanalyse reads": samples_csv, "their provenance": out / kept[1]} if kept else {}
    with reserved(outputs.OutputSet.paths(out, written), folders={f"the chunk store of {out}": store},
                  inputs=inputs, own_folder=out), st.locked(store):  # one run into this folder at a time
        note_interrupted(out)
        if args.reanalyse:
            res = sa.analyse(plan, samples)
        else:
            if args.fresh:
                sw.ChunkStore.discard(store)
            res = sa.run(plan, workers=worker_count(args), chunk_points=args.chunk_points, store=store, keep_store=True,
                         executor=_executor(args), progress=Progress("sensitivity"))
        meta = record(args, {"plan": plan}, seed=plan.seed, budget=cost, run=res.info)
        with outputs.OutputSet(out, SENSITIVITY_COMMAND, names_out, provenance=meta, inputs=inputs.values()):
            if not args.reanalyse:
                write_table(res.samples, out / "samples.csv", meta, float_format="%.6g")
            write_table(res.indices, out / "sensitivity.csv", meta, float_format="%.4g")
            _figure(sensitivity_bars, res.indices, out / fig, dpi=args.dpi,
                    title=f"Sobol indices of power density (Saltelli/Jansen, N = {args.samples}, "
                    f"{res.n_designs} designs; bars: 95% bootstrap intervals)\n{res.unusable} of "
                    f"{res.n_designs * len(plan.loads_N)} (design, load) points without a usable run (a design "
                    "that cannot be built, or no speed) count as 0 W/kg")
        sw.ChunkStore.discard(store)
    wall = time.perf_counter() - t0
    print(f"sensitivity: {res.n_designs} designs x {len(plan.loads_N)} loads, {res.unusable} without a usable run; "
          f"wrote {out / 'sensitivity.csv'}, samples.csv and {fig}; wall time {wall:.1f} s")
    constant = res.constant_loads()
    for col, load in zip(plan.power_density_columns(), plan.loads_N, strict=True):
        if float(load) in constant:
            values = res.samples[col].to_numpy(float)
            usable = np.isfinite(values)
            same = (f"every design gave the same power density ({values[usable][0]:g} W/kg)" if usable.any()
                    else "no design gave a usable run (each counts as 0 W/kg)")
            print(f"  {load:g} N: {same}: no index is defined")
            continue
        top = ", ".join(f"{r.factor} (S1 {r.S1:.2f}, ST {r.ST:.2f})" for r in res.top(load).itertuples())
        print(f"  {load:g} N: {top}")
    return 0


def _spec_path(text: str) -> Path:
    """A spec file by path, or a shipped spec by name (``fig14b``, ``grid9``)."""
    from jaxworm.studies.sweeps.sweep_spec import SpecError, find_spec

    try:
        return find_spec(text)
    except SpecError as exc:
        raise argparse.ArgumentTypeError(str(exc)) from None


def register(sub) -> None:
    from jaxworm.studies.sweeps import defaults  # the study's defaults; the study itself imports jax

    from ._common import frequencies_arg, loads_arg, number_text

    p = sub.add_parser("sweep", help=COMMANDS["sweep"],
                       description="Run a sweep spec (a TOML file: one shipped with jaxworm, in "
                       "jaxworm/studies/sweeps/specs/, by its name, or any file by its path; the format is in the "
                       "docstring of jaxworm/studies/sweeps/sweep_spec.py): the peak speed over frequency for every "
                       "factor value and "
                       "load; write a CSV (factor, factor_value, direction, load_N, best_frequency_Hz, speed_mm_s, "
                       "power_W, mass_kg, power_density_W_per_kg, status) with its provenance in F.csv.meta.json, "
                       "and a figure beside it (F.png, or --format svg|pdf). A spec of several factors writes one row "
                       "per design and load instead (.csv or .parquet). Finished chunks are kept in OUT.parts/ until "
                       "the sweep completes; run the same command again after an interruption to resume.")
    p.add_argument("spec", type=_spec_path, metavar="SPEC", help="sweep definition: a TOML file, or the name of a "
                   "shipped one (fig11 .. fig15, grid9)")
    p.add_argument("--out", type=output_file(".parquet", ".csv", usual=".csv"), required=True, metavar="F.csv",
                   help="table to write: .csv (provenance in F.csv.meta.json), or .parquet (provenance in its "
                   "metadata); the figure goes beside it as F.png (or --format)")
    p.add_argument("--no-plot", action="store_true", help="write the CSV only")
    _add_run_options(p)
    p.set_defaults(func=cmd_sweep)

    p = sub.add_parser("study", help=COMMANDS["study"],
                       description="Run the nine paper-figure sweeps (the specs fig11 .. fig15 shipped in "
                       "jaxworm/studies/sweeps/specs/, or those of --specs) in one batched run; write DIR/<fig>.csv "
                       "(each "
                       "with its provenance in <fig>.csv.meta.json) and a figure for each, DIR/study.png (figures in "
                       "--format) and DIR/manifest.json, and print the wall time.")
    p.add_argument("--out", type=output_folder, required=True, metavar="DIR", help="folder for the results")
    p.add_argument("--specs", type=Path, default=None, metavar="DIR",
                   help="folder of the sweep specs (default: the package's jaxworm/studies/sweeps/specs/)")
    p.add_argument("--no-plot", action="store_true", help="write the CSVs only")
    _add_run_options(p)
    p.set_defaults(func=cmd_study)

    p = sub.add_parser("sensitivity", help=COMMANDS["sensitivity"],
                       description="Sample the eight continuous factors together (Saltelli's scheme on a "
                       "scrambled Sobol' sample, N (d + 2) designs) and estimate first-order and total Sobol "
                       "indices of the power density at each load; write DIR/sensitivity.csv, samples.csv and "
                       "sensitivity.png.")
    p.add_argument("--out", type=output_folder, required=True, metavar="DIR", help="folder for the results")
    p.add_argument("--samples", type=positive_int, default=defaults.SENSITIVITY_SAMPLES, metavar="N",
                   help=f"base sample size N, a power of two (scrambled Sobol' points; designs = N x 10; default "
                   f"{defaults.SENSITIVITY_SAMPLES}: about 3 minutes on two idle cores)")
    p.add_argument("--loads", type=loads_arg, default=defaults.SENSITIVITY_LOADS_N, metavar="LIST",
                   help=f"loads in N (default {number_text(defaults.SENSITIVITY_LOADS_N)})")
    p.add_argument("--frequencies", type=frequencies_arg, default=None, metavar="LIST",
                   help=f"coarse frequency grid in Hz (default {number_text(defaults.SENSITIVITY_GRID_HZ)})")
    p.add_argument("--refine-points", type=nonnegative_int, default=defaults.SENSITIVITY_REFINE_POINTS, metavar="R",
                   help=f"frequencies added around each coarse peak (default {defaults.SENSITIVITY_REFINE_POINTS})")
    p.add_argument("--seed", type=nonnegative_int, default=0, help="random seed of the samples and the bootstrap")
    p.add_argument("--reanalyse", action="store_true",
                   help="recompute the indices from DIR/samples.csv of an earlier run instead of simulating")
    _add_run_options(p, envelope="grow")
    p.set_defaults(func=cmd_sensitivity)
