"""``jaxworm robust`` and ``jaxworm design``, and the robust branch of ``jaxworm optimize``.

The studies are :mod:`jaxworm.studies.analyses.robust` (rankings over the drawn models, the robust optimum) and
:mod:`jaxworm.studies.analyses.requirement` (the smallest design that meets a requirement); this module parses,
calls them and writes.
"""

from __future__ import annotations

import json
import math
import time
from pathlib import Path

from ._common import (
    Progress,
    UsageError,
    add_budget_options,
    add_figure_options,
    add_run_options,
    add_worker_options,
    check_budget,
    existing_path,
    figure_path,
    frequencies_arg,
    nonnegative_float,
    nonnegative_int,
    note_interrupted,
    number_text,
    output_file,
    output_folder,
    parse_bounds,
    positive_float,
    positive_int,
    positive_load_arg,
    record,
    reserved,
    run_config,
    worker_count,
    write_csv,
)

#: The sub-commands of this module and their one-line help (``jaxworm --help`` lists them without
#: importing what they run).
COMMANDS = {
    "robust": "judge the best designs over the drawn models: bands, p_best, pairs, what decides",
    "design": "the lightest (or shortest) buildable design that reaches a speed at a load",
}
#: Drawn models by default (a power of two).
DEFAULT_SAMPLES = 64
#: The files ``jaxworm robust`` writes into its folder (and the figure).
ROBUST_TABLES = ("robust.csv", "pairs.csv", "attribution.csv", "conditioning.csv", "models.csv", "runs.csv",
                 "statistics.csv")
#: Below this effective sample size the command says that its weighted numbers rest on few models.
FEW_MODELS = 10.0



def _quantile(text: str) -> float:
    import argparse

    try:
        q = float(text)
    except ValueError:
        raise argparse.ArgumentTypeError(f"{text!r} is not a number") from None
    if not 0.0 < q < 0.5:
        raise argparse.ArgumentTypeError(f"a lower quantile strictly between 0 and 0.5, got {text}")
    return q


def add_ensemble_options(p, *, samples: int = DEFAULT_SAMPLES) -> None:
    """``--samples``, ``--seed`` and ``--compliance``: the drawn models (jaxworm.studies.analyses.robust.Ensemble)."""
    p.add_argument("--samples", type=positive_int, default=samples, metavar="M",
                   help=f"drawn models, a power of two (default {samples}; the uncertainty study's draw)")
    p.add_argument("--seed", type=nonnegative_int, default=0, help="scrambling seed of the draw (default 0)")
    p.add_argument("--compliance", choices=("placements", "bond"), default="placements",
                   help="where the loop's compliance beyond its modelled parts sits in each drawn model: shared "
                   "anew among the bond layers, the support plate, the housing joints and the stack's base "
                   "(placements, default) or in the fitted bond layers (bond)")


def _samples(args) -> int:
    n = args.samples
    if n & (n - 1):
        raise UsageError(f"--samples must be a power of two (Sobol' balance), got {n}")
    return n


def register(sub) -> None:
    from jaxworm.engine.defaults import DEFAULT_GRID_HZ, DEFAULT_REFINE_POINTS  # plain numbers, no jax
    from jaxworm.physics.choices import ENVELOPES

    p = sub.add_parser(
        "robust", help=COMMANDS["robust"],
        description="Judge the --top best designs of a grid table at --load (those that can be built), the designs "
        "of --designs F.csv, the prototype and --optimum, each at its peak over frequency in --samples drawn "
        "models (the uncertainty study's draw, every [est.] parameter jointly; with the loop's compliance placed "
        "anew in each) and in the nominal model, all in one batched run, beside the prototype's speed-load curve "
        "in every model, whose measured points weigh the models (likelihood; the hard cut and no conditioning "
        "beside). Writes DIR/robust.csv (per design: nominal, 5/50/95 %, p_best, p_beats_prototype, robust_rank), "
        "DIR/pairs.csv, DIR/attribution.csv (the drawn parameters that decide who is best), DIR/conditioning.csv, "
        "DIR/models.csv, DIR/statistics.csv and DIR/robust.png. Finished chunks are kept in DIR/.chunks/ until "
        "every file is written; run the same command again after an interruption to resume.")
    p.add_argument("table", nargs="?", type=existing_path, default=None, metavar="TABLE",
                   help="a grid table (.parquet or .csv, e.g. results/grid9/grid9.parquet)")
    p.add_argument("--load", type=positive_load_arg, required=True, metavar="N", help="load in N")
    p.add_argument("--top", type=positive_int, default=8, metavar="K", help="best designs of the table (default 8)")
    p.add_argument("--designs", type=existing_path, default=None, metavar="F.csv",
                   help="designs to judge besides (a column per design factor, missing ones 1.0, an optional label)")
    p.add_argument("--optimum", type=existing_path, default=None, metavar="F.json",
                   help="a jaxworm optimize result whose optimum is judged too")
    add_ensemble_options(p)
    p.add_argument("--conditioning", choices=("likelihood", "hard_cut", "none"), default="likelihood",
                   help="how the models are weighed in robust.csv: by the likelihood of the prototype's measured "
                   "points (default), the hard cut on its 500 N speed, or alike (conditioning.csv has all three)")
    p.add_argument("--envelope", choices=ENVELOPES, default=None,
                   help="how the housing follows the parts (default: the table's, else grow)")
    p.add_argument("--frequencies", type=frequencies_arg, default=None, metavar="LIST",
                   help=f"coarse frequency grid of each peak search in Hz (default {number_text(DEFAULT_GRID_HZ)})")
    p.add_argument("--refine", type=nonnegative_int, default=DEFAULT_REFINE_POINTS, metavar="K",
                   help=f"most runs refining each peak (default {DEFAULT_REFINE_POINTS})")
    p.add_argument("--measure-periods", type=positive_int, default=4, metavar="K",
                   help="even number of drive periods over which speed is measured (default 4, the uncertainty "
                   "study's)")
    p.add_argument("--accel-periods", type=nonnegative_int, default=60, metavar="K",
                   help="most periods a steady start may accelerate (default 60)")
    p.add_argument("--out", type=output_folder, required=True, metavar="DIR", help="output folder")
    add_budget_options(p)
    add_worker_options(p)
    add_figure_options(p)
    from jaxworm.parallel.executors import add_executor_options

    add_executor_options(p)
    p.set_defaults(func=_robust)

    p = sub.add_parser(
        "design", help=COMMANDS["design"],
        description="Find the lightest (--minimize mass) or shortest (--minimize length) design that can be built "
        "and reaches --speed at --load (with --robust: in the --quantile of --samples drawn models), for each tube "
        "material, by gradient (Adam on an augmented Lagrangian: the speed and every limit of jaxworm check as "
        "constraints; the speed's derivatives central differences of the steady runs). The answer is verified by a "
        "plain peak search over frequency and by the limits, and the command that checks it is printed; when no "
        "design meets the requirement, it says why.")
    p.add_argument("--load", type=positive_load_arg, required=True, metavar="N", help="load in N")
    p.add_argument("--speed", type=positive_float, required=True, metavar="V", help="required speed in mm/s")
    p.add_argument("--minimize", choices=("mass", "length"), default="mass", help="what to make small (default mass)")
    p.add_argument("--robust", action="store_true", help="require the speed in the --quantile of drawn models")
    add_ensemble_options(p, samples=16)
    p.add_argument("--quantile", type=_quantile, default=0.1, metavar="Q",
                   help="with --robust: the quantile of the models the speed must reach (default 0.1)")
    _add_search_options(p)
    p.add_argument("--out", type=output_file(".json", what="result"), required=True, metavar="F.json")
    add_run_options(p)
    p.set_defaults(func=_design)


def _add_search_options(p) -> None:
    from jaxworm.physics.choices import DEFAULT_ENVELOPE, ENVELOPES

    p.add_argument("--material", default=None, metavar="NAME",
                   help="one tube material (default: every known material, each searched)")
    p.add_argument("--bounds", action="append", default=[], metavar="FACTOR=LO:HI",
                   help="search range of a factor (repeatable; defaults in "
                   "jaxworm.studies.design.optimize.DEFAULT_BOUNDS)")
    p.add_argument("--factors", default=None, metavar="LIST",
                   help="comma-separated factors to vary (default: all eight continuous ones)")
    p.add_argument("--iterations", type=positive_int, default=30, metavar="K", help="Adam iterations (default 30)")
    p.add_argument("--lr", type=positive_float, default=0.15, metavar="ETA", help="Adam learning rate (default 0.15)")
    p.add_argument("--screen", type=nonnegative_int, default=64, metavar="RUNS",
                   help="start from the smallest design of a Latin-hypercube screening of this many runs that meets "
                   "the requirement (default 64; 0 starts from the prototype)")
    p.add_argument("--envelope", choices=ENVELOPES, default=DEFAULT_ENVELOPE,
                   help="how the housing follows the parts: grow (default) or fixed")
    p.add_argument("--settle-taus", type=nonnegative_float, default=3.0, metavar="K",
                   help="only designs whose rotor-coupler time constant fits K times into the settling time count "
                   "(default 3; 0 turns the constraint off)")


def _problem(args, load_N: float):
    from jaxworm.physics import factors as fct
    from jaxworm.studies.design import optimize as opt

    bounds = dict(opt.DEFAULT_BOUNDS)
    bounds.update(parse_bounds(args.bounds))
    if args.factors:
        names = [n.strip() for n in args.factors.split(",") if n.strip()]
        bad = [n for n in names if n not in fct.CONTINUOUS_FACTORS]
        if bad:
            raise UsageError(f"unknown factor(s) {bad}; known: {', '.join(fct.CONTINUOUS_FACTORS)}")
        bounds = {n: bounds[n] for n in names}
    try:
        return opt.Problem.make(bounds, load_N=load_N, material=args.material, direction="push",
                                config=run_config(args), settle_taus=args.settle_taus, envelope=args.envelope)
    except ValueError as e:
        raise UsageError(str(e)) from None


def _json_default(x):
    import numpy as np

    if isinstance(x, (np.floating, np.integer)):
        return x.item()
    if isinstance(x, np.ndarray):
        return x.tolist()
    if isinstance(x, np.bool_):
        return bool(x)
    return str(x)


def _plain(x):
    """``x`` as standard JSON data (NaN and infinities as null)."""
    if isinstance(x, dict):
        return {str(k): _plain(v) for k, v in x.items()}
    if isinstance(x, (list, tuple)):
        return [_plain(v) for v in x]
    if isinstance(x, float) and not math.isfinite(x):
        return None
    return x


def _write_json(path, data) -> None:
    from jaxworm.io import outputs

    outputs.write_json(path, _plain(json.loads(json.dumps(data, default=_json_default))))


def _read_optimum(path: Path, label: str):
    from jaxworm.studies.analyses import robust as rb

    try:
        data = json.loads(path.read_text())
        return rb.candidate_from_optimum(data, label)
    except (OSError, ValueError) as exc:
        raise UsageError(f"{path}: not a jaxworm optimize result ({exc})") from None


# --- jaxworm robust ---------------------------------------------------------------------------------

def _robust(args) -> int:
    from jaxworm.engine.plans import RunConfig
    from jaxworm.io import outputs
    from jaxworm.io import store as st
    from jaxworm.parallel.executors import executor_from_args
    from jaxworm.physics import factors as fct
    from jaxworm.plots.robust import ranking_bands
    from jaxworm.studies.analyses import robust as rb

    n = _samples(args)
    if args.measure_periods % 2:
        raise UsageError("--measure-periods must be even")
    if args.table is None and args.designs is None:
        raise UsageError("give a grid TABLE, --designs F.csv or both")
    candidates, sources = [], {}
    envelope = args.envelope
    if args.table is not None:
        grid, meta = rb.read_candidates(args.table, load_N=args.load, top=args.top, envelope=envelope)
        envelope = envelope or ((meta.get("settings") or {}).get("envelope") or fct.DEFAULT_ENVELOPE)
        candidates += grid
        sources["table"] = str(args.table)
    envelope = envelope or fct.DEFAULT_ENVELOPE
    if args.designs is not None:
        listed, _ = rb.read_candidates(args.designs, load_N=args.load, envelope=envelope)
        candidates += listed
        sources["designs"] = str(args.designs)
    candidates.append(rb.PROTOTYPE_CANDIDATE)
    if args.optimum is not None:
        candidates.append(_read_optimum(args.optimum, "optimum"))
        sources["optimum"] = str(args.optimum)
    labels = [c.label for c in candidates]
    if len(set(labels)) != len(labels):
        raise UsageError(f"two designs are labelled {next(x for x in labels if labels.count(x) > 1)!r}")
    for c in candidates:
        problems = rb.candidate_problems(c, args.load, envelope)
        if problems:
            raise UsageError(f"{c.label}: " + "; ".join(problems))
    config = RunConfig(settle_s=0.4, n_measure=args.measure_periods, accel_periods=args.accel_periods)
    grid_Hz = rb.DEFAULT_GRID_HZ if args.frequencies is None else tuple(args.frequencies)
    cost = check_budget(args, rb.evaluate_budget(candidates, args.load, n, config=config, grid_Hz=grid_Hz,
                                                 refine_points=args.refine, envelope=envelope))
    executor = executor_from_args(args)
    workers = worker_count(args)
    out = args.out
    note_interrupted(out)
    store = out / ".chunks"
    figure = f"robust.{args.format}"
    names = list(ROBUST_TABLES) + [f"{t}.meta.json" for t in ROBUST_TABLES] + ["summary.json", figure]
    t0 = time.perf_counter()
    read = {("TABLE" if k == "table" else f"--{k}"): Path(v) for k, v in sources.items()}
    with reserved(outputs.OutputSet.paths(out, names), folders={f"the chunk store of --out {out}": store},
                  inputs=read, own_folder=out), st.locked(store):
        if args.fresh:
            st.ChunkStore.discard(store)
        ensemble = rb.Ensemble.draw(n, seed=args.seed, placements=args.compliance == "placements")
        ev = rb.evaluate(candidates, args.load, ensemble, config=config, grid_Hz=grid_Hz, refine_points=args.refine,
                         envelope=envelope, workers=workers, store=store, keep_store=True, executor=executor,
                         progress=Progress(f"robust ({len(candidates)} designs x {n} models)"))
        weights = ev.weights(args.conditioning)
        if not weights.sum() > 0:
            raise UsageError(f"no drawn model has weight under --conditioning {args.conditioning}: draw more "
                             "models (--samples) or take another conditioning")
        rows = rb.summarise(ev, args.conditioning)
        pair_rows = rb.pairs(ev, args.conditioning)
        attr = rb.attribution(ev, args.conditioning, seed=args.seed)
        cond_rows = rb.conditioning_table(ev)
        stats = rb.statistics_check(ev, 0.1, args.conditioning)
        ess = {how: rb.unc.effective_sample_size(ev.weights(how)) for how in rb.unc.CONDITIONINGS}
        settings = {"run_config": config, "frequency_grid_Hz": grid_Hz, "refine_points": args.refine,
                    "envelope": envelope, "sources": sources, "conditioning": args.conditioning,
                    "placements": ensemble.placements, "measured_points": rb.unc.MEASURED_POINTS}
        meta = record(args, settings, seed=args.seed, budget=cost, run=ev.info)
        factor_cols = list(fct.CONTINUOUS_FACTORS)
        with outputs.OutputSet(out, "jaxworm robust", names, provenance=meta):
            write_csv(out / "robust.csv", rows, meta, columns=[*rb.ROBUST_COLUMNS[:2], *factor_cols,
                                                                *rb.ROBUST_COLUMNS[2:]])
            write_csv(out / "pairs.csv", pair_rows, meta, columns=rb.PAIR_COLUMNS)
            write_csv(out / "attribution.csv", attr, meta, columns=rb.ATTRIBUTION_COLUMNS)
            write_csv(out / "conditioning.csv", cond_rows, meta, columns=rb.CONDITIONING_COLUMNS)
            model_rows = rb.model_rows(ev)
            write_csv(out / "models.csv", model_rows, meta, columns=list(model_rows[0]))
            write_csv(out / "runs.csv", rb.run_rows(ev), meta, columns=rb.RUN_COLUMNS)
            write_csv(out / "statistics.csv", stats, meta, columns=["label", "empirical", *rb.STATISTICS])
            best_nominal = min(rows, key=lambda r: r["nominal_rank"])["label"]
            best_robust = min(rows, key=lambda r: r["robust_rank"])["label"]
            summary = {"load_N": args.load, "samples": n, "designs": len(candidates), "placements": ensemble.placements,
                       "conditioning": args.conditioning, "effective_sample_size": ess,
                       "nominal_best": best_nominal, "robust_best": best_robust,
                       "most_often_best": max(rows, key=lambda r: r["p_best"])["label"],
                       "deciding_parameters": [a["parameter"] for a in attr if a["decides"]],
                       "peak_searches": int(len(candidates) * (n + 1) + n * len(rb.unc.CONDITION_LOADS_N)),
                       "simulated_steps": ev.info["simulated_steps"], "wall_s": ev.info["wall_s"]}
            _write_json(out / "summary.json", summary)
            title = (f"{len(candidates)} designs at {args.load:g} N over {n} drawn models "
                     f"({'compliance placed anew' if ensemble.placements else 'bond-layer compliance'}; "
                     f"{args.conditioning}, effective sample size {ess[args.conditioning]:.1f})")
            outputs.write_with(out / figure, lambda tmp: ranking_bands(rows, tmp, title=title, dpi=args.dpi))
        st.ChunkStore.discard(store)
    wall = time.perf_counter() - t0
    info = ev.info
    resumed = f", {info['chunks_resumed']} of {info['n_chunks']} chunks resumed" if info["chunks_resumed"] else ""
    print(f"{len(candidates)} designs x ({n} drawn models + the nominal) and the prototype's curve at "
          f"{len(rb.unc.CONDITION_LOADS_N)} loads in each model: one batched run of {info['points']} peak searches, "
          f"{info['simulated_steps']:.3g} simulated steps, wall time {wall:.1f} s ({info['workers']} worker(s), "
          f"{info['n_chunks']} chunks{resumed})")
    print(f"models weighed by {args.conditioning}: effective sample size {ess[args.conditioning]:.1f} of {n} "
          f"(likelihood {ess['likelihood']:.1f}, hard cut {ess['hard_cut']:.0f}, none {ess['none']:.0f})")
    if ess[args.conditioning] < FEW_MODELS:
        print(f"note: the weighted numbers rest on about {ess[args.conditioning]:.0f} model(s): few draws reproduce "
              "the prototype's measured points; draw more (--samples) before reading p_best or the attribution")
    print(f"{'design':14s} {'nominal':>8s} {'p5':>7s} {'p50':>7s} {'p95':>7s} {'p_best':>7s} {'beats proto':>11s} "
          f"{'robust':>6s} {'nominal':>7s}  (W/kg; ranks)")
    for r in sorted(rows, key=lambda r: r["robust_rank"]):
        print(f"{r['label']:14s} {r['power_density_nominal_W_per_kg']:8.3f} {r['power_density_p5_W_per_kg']:7.3f} "
              f"{r['power_density_p50_W_per_kg']:7.3f} {r['power_density_p95_W_per_kg']:7.3f} {r['p_best']:7.3f} "
              f"{r['p_beats_prototype']:11.3f} {r['robust_rank']:6d} {r['nominal_rank']:7d}")
    top = [a for a in attr[:5] if math.isfinite(a["score"])]
    if top:
        print("who is best depends most on (total variation of p_best between the halves of a parameter's range; "
              "random halves give " + f"{top[0]['noise_floor']:.2f}):")
        for a in top:
            decides = ", decides" if a["decides"] else ""
            print(f"  {a['parameter']:34s} {a['score']:.2f} (p = {a['p_value']:.3f}{decides}): best "
                  f"{a['best_low']} in the lower half, {a['best_high']} in the upper")
    print(f"wrote {out}/" + ", ".join([*ROBUST_TABLES, "summary.json", figure]))
    return 0


# --- jaxworm design ---------------------------------------------------------------------------------

def _design(args) -> int:
    from jaxworm.physics import factors as fct
    from jaxworm.studies.analyses import requirement as rq
    from jaxworm.studies.analyses import robust as rb

    problem = _problem(args, args.load)
    try:
        req = rq.Requirement(args.speed, args.minimize, args.robust, args.quantile)
    except ValueError as e:
        raise UsageError(str(e)) from None
    n = _samples(args) if args.robust else 1
    mats = [problem.material] if problem.material else list(fct.MATERIAL_NAMES)
    check_budget(args, rb.search_budget(problem, n_models=n, iterations=args.iterations, screen=args.screen,
                                        materials=len(mats), verify=rq.VERIFY_CANDIDATES + 1,
                                        conditioning=args.robust))
    with reserved({"--out": args.out}):
        return _design_reserved(args, problem, req, n, mats)


def _design_reserved(args, problem, req, n: int, mats) -> int:
    from jaxworm.engine.plans import RunConfig
    from jaxworm.physics import factors as fct
    from jaxworm.studies.analyses import requirement as rq
    from jaxworm.studies.analyses import robust as rb

    t = time.perf_counter()
    ensemble = points = None
    if args.robust:
        ensemble = rb.Ensemble.draw(n, seed=args.seed, placements=args.compliance == "placements")
        ev0 = rb.evaluate([rb.PROTOTYPE_CANDIDATE], args.load, ensemble, config=RunConfig(settle_s=0.4, n_measure=4),
                          envelope=problem.envelope, progress=Progress("drawn models' prototypes"))
        points = ev0.points

    def log(row):
        xs = " ".join(f"{k[:6]}={row[k]:.3f}" for k in problem.names)
        print(f"[{row['material']}] it {row['iteration']:3d} {args.minimize} {row[args.minimize]:.4g} speed "
              f"{row['speed_mm_s']:.3f} mm/s g {row['g_speed']:+.3f} {'feasible' if row['feasible'] else ''} | {xs}",
              flush=True)

    res = rq.design(problem, req, materials=mats, ensemble=ensemble, points=points, iterations=args.iterations,
                    screen_runs=args.screen, seed=args.seed, learning_rate=args.lr, log=log,
                    verify_config=RunConfig(settle_s=0.4, n_measure=4) if args.robust else None)
    res["seconds"] = time.perf_counter() - t
    res["problem"] = {"load_N": args.load, "bounds": {nm: [lo, hi] for nm, lo, hi in problem.bounds},
                      "envelope": problem.envelope, "settle_taus": problem.settle_taus}
    from jaxworm.physics.prototype import PROTOTYPE

    proto_mass, _ = rq.measure(PROTOTYPE, ["stack_length"], [1.0], "mass")
    proto_length, _ = rq.measure(PROTOTYPE, ["stack_length"], [1.0], "length")
    res["prototype"] = {"mass_kg": proto_mass, "length_m": proto_length}
    d = res["design"]
    if d is not None:
        sets = " ".join(f"--set {k}={v:.6g}" for k, v in d["factors"].items()) + (
            f" --set tube_material={d['material']}" if d.get("material") else "")
        env = "" if problem.envelope == "grow" else f" --envelope {problem.envelope}"
        d["check_command"] = f"jaxworm check --load {args.load:g} {sets}{env}"
        d["performance_command"] = f"jaxworm performance --loads {args.load:g} {sets}{env} --out design.csv"
        problems = fct.check_design(d["factors"], d.get("material"), envelope=problem.envelope, load_N=args.load)
        d["check"] = "buildable" if not problems else "; ".join(problems)
    _write_json(args.out, res)
    print(f"\n{res['runs']} simulated runs in the searches, {res['seconds']:.0f} s in all")
    for mat, m in res["per_material"].items():
        ok = [c for c in m["verified"] if c["meets"]]
        print(f"  {mat}: {len(m['verified'])} candidates verified, {len(ok)} meet the requirement")
    if d is None:
        print(f"no design found: {res['why']}")
        print(f"wrote {args.out}")
        return 0
    key = "mass_kg" if args.minimize == "mass" else "length_m"
    ref = res["prototype"][key]
    what = f"in the {100 * args.quantile:g} % quantile of {n} drawn models" if args.robust else "in the nominal model"
    print(f"the {'lightest' if args.minimize == 'mass' else 'shortest'} design found that reaches {args.speed:g} mm/s "
          f"at {args.load:g} N {what}:")
    print(f"  {d['material']} tube, " + ", ".join(f"{k} {v:.3f}" for k, v in d["factors"].items()))
    print(f"  verified by a plain peak search: {d['speed_mm_s']:.3f} mm/s (nominal)"
          + (f", {d['speed_statistic_mm_s']:.3f} mm/s in the quantile" if args.robust else "")
          + f"; mass {d['mass_kg']:.3f} kg, length {1e3 * d['length_m']:.1f} mm "
          f"({'lighter' if args.minimize == 'mass' else 'shorter'} than the prototype's "
          f"{ref if key == 'mass_kg' else 1e3 * ref:.3g} {'kg' if key == 'mass_kg' else 'mm'}: "
          f"{d[key] < ref})")
    print(f"  limits (jaxworm check): {d['check']}; smallest margin {d['min_margin']:.3g} ({d['nearest_limit']})")
    print(f"  check it: {d['check_command']}")
    print(f"wrote {args.out}")
    return 0


# --- jaxworm optimize --robust ----------------------------------------------------------------------

def add_robust_optimize_options(p) -> None:
    """The options ``jaxworm optimize`` takes for a robust optimum (:func:`optimize_robust`)."""
    p.add_argument("--robust", action="store_true",
                   help="maximise the --quantile of power density over --samples drawn models instead, from the "
                   "nominal optimum, and verify both on the same models")
    p.add_argument("--samples", type=positive_int, default=16, metavar="M",
                   help="with --robust: drawn models, a power of two (default 16)")
    p.add_argument("--quantile", type=_quantile, default=0.1, metavar="Q",
                   help="with --robust: the quantile of power density maximised (default 0.1)")
    p.add_argument("--statistic", choices=("quantile", "mean_sigma"), default="quantile",
                   help="with --robust: a smooth quantile (Harrell-Davis, default) or the mean minus z_(1-Q) "
                   "standard deviations")
    p.add_argument("--nominal", type=existing_path, default=None, metavar="F.json",
                   help="with --robust: start from this jaxworm optimize result's optimum instead of optimising "
                   "the nominal model first")
    p.add_argument("--compliance", choices=("placements", "bond"), default="placements",
                   help="with --robust: where the loop's compliance sits in each drawn model (see jaxworm robust)")
    p.add_argument("--conditioning", choices=("likelihood", "hard_cut", "none"), default="likelihood",
                   help="with --robust: how the drawn models are weighed (see jaxworm robust; default likelihood)")


def optimize_robust(args, problem, *, budgets) -> int:
    """``jaxworm optimize --robust``: the nominal optimum (optimised here, or ``--nominal``), then the
    robust one from it (:func:`jaxworm.studies.analyses.robust.robust_optimum`), both verified on the same models."""
    from jaxworm.io import outputs
    from jaxworm.physics import factors as fct
    from jaxworm.plots.robust import ranking_bands
    from jaxworm.studies.analyses import robust as rb
    from jaxworm.studies.design import optimize as opt
    from jaxworm.studies.sweeps import budget

    from ._common import OPTIMIZE_ITERATIONS, ROBUST_OPTIMIZE_ITERATIONS

    n = _samples(args)
    # --iterations, where given, is both searches'; else each its own default
    iterations = ROBUST_OPTIMIZE_ITERATIONS if args.iterations is None else args.iterations
    nominal_iterations = OPTIMIZE_ITERATIONS if args.iterations is None else args.iterations
    cost = rb.search_budget(problem, n_models=n, iterations=iterations, verify=rb.VERIFY_ITERATES + 2,
                            conditioning=True)
    if args.nominal is None:
        cost = budget.combine("optimize", cost, opt.optimize_budget(problem, iterations=nominal_iterations,
                                                                       screen=args.screen, sweep_factors=budgets))
    cost = check_budget(args, cost)
    t = time.perf_counter()
    nominal_result = None
    if args.nominal is not None:
        nominal = _read_optimum(args.nominal, "nominal optimum")
        problems = fct.check_design(nominal.factor_dict, nominal.material, envelope=problem.envelope,
                                    load_N=problem.load_N)
        if problems:
            raise UsageError(f"--nominal {args.nominal}: its optimum " + "; ".join(problems))
    else:
        def log_nominal(row):
            print(f"[nominal {row['material']}] it {row['iteration']:3d} PD {row['power_density_W_per_kg']:.4f} W/kg "
                  f"{row['status']}", flush=True)

        nominal_result = opt.optimize_all(problem, iterations=nominal_iterations, learning_rate=args.lr,
                                          sweep_factors=budgets, seed=args.seed, screen=args.screen, log=log_nominal)
        if nominal_result["optimum"] is None:
            raise UsageError("the nominal optimisation found no buildable, steady optimum to start from")
        nominal = rb.candidate_from_optimum(nominal_result, "nominal optimum")
    missing = [k for k in nominal.factor_dict if k not in problem.names]
    if missing:
        raise UsageError(f"the nominal optimum moves factors the problem does not vary: {', '.join(missing)}")
    ensemble = rb.Ensemble.draw(n, seed=args.seed, placements=args.compliance == "placements")

    def log(row):
        xs = " ".join(f"{k[:6]}={row[k]:.3f}" for k in problem.names)
        print(f"[robust] it {row['iteration']:3d} {args.statistic} q={args.quantile:g} {row['statistic_W_per_kg']:.4f} "
              f"median {row['median_W_per_kg']:.4f} W/kg {'feasible' if row['feasible'] else ''} | {xs}", flush=True)

    res = rb.robust_optimum(problem, ensemble, nominal, quantile=args.quantile, kind=args.statistic,
                            conditioning=args.conditioning, iterations=iterations, learning_rate=args.lr, log=log,
                            progress=Progress(f"robust verification ({n} models)"))
    res["seconds"] = time.perf_counter() - t
    res["problem"] = opt.problem_dict(problem)
    res["robust_settings"] = {"samples": n, "quantile": args.quantile, "statistic": args.statistic,
                              "compliance": args.compliance, "conditioning": args.conditioning, "seed": args.seed}
    res["nominal_result"] = nominal_result
    res["nominal_source"] = str(args.nominal) if args.nominal else "optimised here"
    _write_json(args.out, res)
    plot = args.plot or figure_path(args, args.out)
    title = (f"prototype, nominal and robust optimum at {problem.load_N:g} N over {n} drawn models "
             f"(q = {args.quantile:g}, {args.statistic})")
    outputs.write_with(plot, lambda tmp: ranking_bands(res["rows"], tmp, title=title, dpi=args.dpi))
    q = f"p{100 * args.quantile:g}"
    print(f"\nverified by plain peak searches on the same {n} drawn models (effective sample size "
          f"{res['info']['effective_sample_size']:.1f}), {res['info']['simulated_steps']:.3g} simulated steps, "
          f"{res['seconds']:.0f} s:")
    print(f"{'design':16s} {q:>8s} {'smooth':>8s} {'median':>8s} {'nominal':>8s} {'p_best':>7s}  (W/kg)")
    for r in res["rows"]:
        print(f"{r['label']:16s} {r['power_density_quantile_W_per_kg']:8.4f} {r['statistic_W_per_kg']:8.4f} "
              f"{r['power_density_p50_W_per_kg']:8.4f} {r['power_density_nominal_W_per_kg']:8.4f} {r['p_best']:7.3f}")
    o = res["optimum"]
    print(("the robust optimum is the search's " + o["from"]) if res["improved"] else
          "the search found no design of a larger verified quantile than its start: the robust optimum is the "
          "nominal one")
    print(f"  {o['material']} tube, " + ", ".join(f"{k} {v:.3f}" for k, v in o["factors"].items()))
    print(f"wrote {args.out} and {plot}")
    return 0
