"""``jaxworm grad``, ``optimize``, ``calibrate`` and ``pareto``: gradients and gradient-based design."""

from __future__ import annotations

import dataclasses
import json
import math
import sys
import time
from pathlib import Path

import numpy as np

from ._common import (
    OPTIMIZE_ITERATIONS,
    ROBUST_OPTIMIZE_ITERATIONS,
    Progress,
    UsageError,
    add_budget_options,
    add_design_options,
    add_direction,
    add_figure_options,
    add_run_options,
    check_budget,
    design_of,
    figure_path,
    frequencies_arg,
    loads_arg,
    nonnegative_float,
    nonnegative_int,
    number_list,
    number_text,
    output_file,
    parse_bounds,
    positive_float,
    positive_int,
    positive_load_arg,
    record,
    reserved,
    run_config,
    write_csv,
)

GRAD_COLUMNS = ("factor", "factor_value", "load_N", "power_density_W_per_kg", "d_power_density_d_factor",
                "finite_difference", "rel_diff")


def convergence_line(conv: dict) -> str:
    """One line on whether an optimisation had stopped gaining (:func:`jaxworm.studies.design.optimize.convergence`)."""
    w, gain = conv["window"], conv["gain"]
    if gain is None or not math.isfinite(gain):  # None: a gain read back from JSON, which has no inf or NaN
        why = ("no feasible iterate" if gain is not None and math.isnan(gain)
               else f"no feasible iterate before its last {w} iterations")
        return f"not converged: {why}; run again with more --iterations"
    said = f"the best iterate gained {100 * gain:.2f} % over the last {w} iterations"
    return f"converged: {said}" if conv["converged"] else f"NOT converged: {said}; run again with more --iterations"


#: The sub-commands of this module and their one-line help (``jaxworm --help`` lists them without
#: importing what they run).
COMMANDS = {
    "grad": "gradient of power density in the design factors",
    "optimize": "maximise power density with Adam (optax)",
    "calibrate": "fit [est.] parameters to measured speeds",
    "pareto": "Pareto front of power density against stall load",
}


def _settings(args, load_N=None):
    """(factors dict, material) from repeated --set FACTOR=VALUE, refused when the design cannot be built
    at the largest of ``load_N`` (:func:`jaxworm.cli._common.design_of`)."""
    from jaxworm.physics.factors import settings_factors

    design_of(args, load_N)  # raises ValueError naming every problem, or the binding limit
    factors, material = settings_factors(args.set)
    return {k: float(v) for k, v in factors.items()}, material


def _add_set(p):
    add_design_options(p, what="start from a modified design")


def register(sub) -> None:
    from jaxworm.engine.defaults import DEFAULT_GRID_HZ  # not the engine itself: it imports jax

    p = sub.add_parser("grad", help=COMMANDS["grad"],
                       description="Gradient of the peak power density (over drive frequency) in the eight "
                       "continuous design factors at each load: central differences of relative step --rel-step "
                       "of the steady runs at the peak frequency (the envelope theorem), beside the check: central "
                       "differences of the peak itself, searched again at every design x (1 +- --check-step), "
                       "as `jaxworm performance --set` would give them.")
    p.add_argument("--load", type=loads_arg, required=True, metavar="N", help="load(s) in N, e.g. 500 or 300,500,700")
    _add_set(p)
    add_direction(p)
    p.add_argument("--rel-step", type=positive_float, default=1e-2, metavar="H",
                   help="relative step of the derivative (default 1e-2)")
    p.add_argument("--check-step", type=positive_float, default=None, metavar="H",
                   help="relative step of the check, the difference of the peak searched again (default: the "
                   "derivative's --rel-step, so that the two differ only by searching the peak again)")
    p.add_argument("--frequencies", type=frequencies_arg, default=None, metavar="LIST",
                   help=f"coarse frequency grid of the peak search, Hz (default {number_text(DEFAULT_GRID_HZ)})")
    p.add_argument("--out", type=output_file(".csv"), required=True, metavar="F.csv")
    add_run_options(p)
    p.set_defaults(func=_grad)

    p = sub.add_parser("optimize", help=COMMANDS["optimize"],
                       description="Maximise power density at one load over the continuous design factors "
                       "inside bounds and the drive frequency, for each tube material, optionally under a "
                       "stall-load or mass constraint (augmented Lagrangian); then verify the optimum by a "
                       "plain peak-over-frequency simulation next to the prototype and the best point of a "
                       "Latin-hypercube sweep of the same number of simulated runs.")
    p.add_argument("--load", type=positive_load_arg, default=500.0, metavar="N", help="load in N (default 500)")
    p.add_argument("--material", default=None, metavar="NAME",
                   help="one tube material (default: every known material, each optimised)")
    p.add_argument("--bounds", action="append", default=[], metavar="FACTOR=LO:HI",
                   help="search range of a factor (repeatable; defaults in "
                   "jaxworm.studies.design.optimize.DEFAULT_BOUNDS)")
    p.add_argument("--factors", default=None, metavar="LIST",
                   help="comma-separated factors to optimise (default: all eight continuous ones)")
    p.add_argument("--constraint", action="append", default=[], metavar="EXPR",
                   help="stall_load>=N or mass<=KG (repeatable)")
    p.add_argument("--iterations", type=positive_int, default=None, metavar="K",
                   help=f"Adam iterations, the length of its cosine-decay schedule (default {OPTIMIZE_ITERATIONS}; the "
                   "result says whether the best iterate still gained over the last ones). With --robust, given: "
                   f"both searches'; not given: {ROBUST_OPTIMIZE_ITERATIONS} for the robust search, "
                   f"{OPTIMIZE_ITERATIONS} for the nominal one")
    p.add_argument("--lr", type=positive_float, default=0.15, metavar="ETA",
                   help="Adam learning rate in the sigmoid-reparametrised variables (default 0.15, cosine decay)")
    p.add_argument("--screen", type=nonnegative_int, default=128, metavar="RUNS",
                   help="start Adam from the best of a Latin-hypercube screening of this many runs (counted in "
                   "the budget; 0 starts from the prototype; default 128)")
    p.add_argument("--sweep-budgets", default="1", metavar="LIST",
                   help="sweep budgets as multiples of the optimiser's simulated runs (default 1)")
    p.add_argument("--seed", type=nonnegative_int, default=0)
    from jaxworm.physics.choices import DEFAULT_ENVELOPE, ENVELOPES  # not the factors: they import jax

    p.add_argument("--envelope", choices=ENVELOPES, default=DEFAULT_ENVELOPE,
                   help="how the housing follows the parts: grow (default) or fixed (the paper's 49 mm envelope)")
    p.add_argument("--settle-taus", type=nonnegative_float, default=3.0, metavar="K",
                   help="only designs whose rotor-coupler time constant fits K times into the settling time "
                   "count (their runs are steady; default 3; 0 turns the constraint off)")
    add_direction(p)
    from .robust import add_robust_optimize_options

    add_robust_optimize_options(p)
    p.add_argument("--out", type=output_file(".json", what="result"), required=True, metavar="F.json")
    p.add_argument("--plot", type=output_file(".png", ".svg", ".pdf", what="figure"), default=None, metavar="F.png",
                   help="figure of the optimisation path (default: next to --out, in --format)")
    add_run_options(p)
    add_figure_options(p)
    p.set_defaults(func=_optimize)

    p = sub.add_parser("calibrate", help=COMMANDS["calibrate"],
                       description="Fit estimated Design fields (log space, Levenberg-Marquardt with "
                       "difference Jacobians) to measured speeds in a CSV with columns direction,load_N,"
                       "frequency_Hz,speed_mm_s; report fitted values, standard errors, correlations and "
                       "residuals. --make-data writes such a CSV from the model itself instead.")
    p.add_argument("--data", type=Path, default=None, metavar="F.csv", help="measured data to fit")
    p.add_argument("--params", default=None, metavar="LIST",
                   help="comma-separated Design fields to fit (default husm_free_speed_rpm,"
                   "bond_layer_stiffness_N_per_m)")
    p.add_argument("--start", action="append", default=[], metavar="FIELD=VALUE", help="starting value (repeatable)")
    p.add_argument("--iterations", type=positive_int, default=12, metavar="K")
    p.add_argument("--screen", type=nonnegative_int, default=32, metavar="K",
                   help="Latin-hypercube points (within 2x of the start either way) screened for LM starts; "
                   "0 starts from the given values only (default 32)")
    p.add_argument("--starts", type=positive_int, default=3, metavar="K",
                   help="LM runs: from the start and the best screened points (default 3)")
    p.add_argument("--out", type=output_file(".json", what="fit report"), default=None, metavar="F.json",
                   help="fit report (JSON)")
    p.add_argument("--make-data", type=output_file(".csv", what="data table"), default=None, metavar="F.csv",
                   help="write synthetic data from the model (prototype with --truth changes) and exit")
    p.add_argument("--truth", action="append", default=[], metavar="FIELD=VALUE",
                   help="with --make-data: Design fields of the design that produces the data (repeatable)")
    p.add_argument("--loads", type=loads_arg, default=np.array([300.0, 500.0, 700.0]), metavar="LIST",
                   help="with --make-data: loads in N (default 300,500,700)")
    p.add_argument("--frequencies", type=frequencies_arg, default=np.array([60.0, 100.0, 140.0, 180.0, 220.0]),
                   metavar="LIST", help="with --make-data: frequencies in Hz (default 60,100,140,180,220)")
    p.add_argument("--noise", type=nonnegative_float, default=0.0, metavar="REL",
                   help="with --make-data: relative Gaussian noise on the speeds (e.g. 0.02)")
    p.add_argument("--seed", type=nonnegative_int, default=0)
    add_direction(p)
    add_run_options(p)
    p.set_defaults(func=_calibrate)

    from jaxworm.studies.sweeps import defaults  # the front's defaults; the study itself imports jax

    p = sub.add_parser("pareto", help=COMMANDS["pareto"],
                       description="Latin-hypercube sample of the continuous factors (per tube material), "
                       "peak power density at --load and the stall load from the peak speed over --stall-loads; "
                       "writes every sample with its Pareto flag and a plot of the front.")
    p.add_argument("--load", type=positive_load_arg, default=defaults.PARETO_LOAD_N, metavar="N",
                   help=f"the load of the power density, N (default {defaults.PARETO_LOAD_N:g})")
    p.add_argument("--samples", type=positive_int, default=defaults.PARETO_SAMPLES, metavar="K",
                   help=f"designs per material (default {defaults.PARETO_SAMPLES})")
    p.add_argument("--materials", default=",".join(defaults.PARETO_MATERIALS), metavar="LIST",
                   help=f"tube materials, comma separated (default {','.join(defaults.PARETO_MATERIALS)})")
    p.add_argument("--stall-loads", type=loads_arg, default=np.array(defaults.PARETO_STALL_LOADS_N), metavar="LIST",
                   help=f"loads (N) that bracket the stall load (default {number_text(defaults.PARETO_STALL_LOADS_N)})")
    p.add_argument("--workers", type=positive_int, default=1, metavar="K", help="sweep worker processes")
    p.add_argument("--seed", type=nonnegative_int, default=0)
    p.add_argument("--optimum", type=Path, default=None, metavar="F.json", help="mark an optimize result on the plot")
    p.add_argument("--envelope", choices=ENVELOPES, default=DEFAULT_ENVELOPE,
                   help="how the housing follows the parts: grow (default) or fixed (the paper's 49 mm envelope)")
    add_direction(p)
    p.add_argument("--out", type=output_file(".csv"), required=True, metavar="F.csv")
    p.add_argument("--plot", type=output_file(".png", ".svg", ".pdf", what="figure"), default=None, metavar="F.png",
                   help="figure of the front (default: next to --out, in --format)")
    add_budget_options(p)
    add_figure_options(p)
    p.set_defaults(func=_pareto)


# --------------------------------------------------------------------------------------------------


def _grad(args) -> int:
    from jaxworm.engine import timestep
    from jaxworm.engine.peak import DEFAULT_GRID_HZ, DEFAULT_REFINE_POINTS
    from jaxworm.physics.factors import CONTINUOUS_FACTORS
    from jaxworm.studies.sweeps import budget

    factors, material = _settings(args, args.load)
    cfg = run_config(args)
    check = args.rel_step if args.check_step is None else args.check_step
    if args.rel_step >= 0.5 or check >= 0.5:
        raise UsageError("--rel-step and --check-step are relative steps, each below 0.5")
    design = design_of(args, args.load)
    grid = np.asarray(DEFAULT_GRID_HZ if args.frequencies is None else args.frequencies, float)
    dt, _ = timestep.valid_time_step(design, args.direction, grid, cfg.dt_s)
    k = len(CONTINUOUS_FACTORS)
    # the peak search, the derivative (1 + 2 (k + 1) runs) and the check (2 k peak searches), per load
    search = grid.size + DEFAULT_REFINE_POINTS
    runs = len(args.load) * (search * (1 + 2 * k) + 1 + 2 * (k + 1))
    cost = check_budget(args, budget.evaluate_budget("grad", runs, float(grid.min()), dt, cfg, chunk=64))
    with reserved({"--out": args.out}):
        return _grad_run(args, factors, material, cfg, check, cost)


def _grad_run(args, factors, material, cfg, check, cost) -> int:
    from jaxworm.physics.factors import CONTINUOUS_FACTORS
    from jaxworm.studies.design import gradients as grd

    k = len(CONTINUOUS_FACTORS)
    t = time.perf_counter()
    kw = dict(material=material, direction=args.direction, config=cfg, frequencies_Hz=args.frequencies,
              envelope=args.envelope)
    res = grd.peak_gradients(args.load, factors, rel_step=args.rel_step, **kw)
    chk = grd.peak_differences(args.load, factors, rel_step=check, **kw)
    rows = []
    for i, load in enumerate(res["load_N"]):
        for j, name in enumerate(res["names"]):
            g = float(res["d_power_density"][i, j])
            c = float(chk["d_power_density"][i, j]) if j < k else float("nan")  # the peak is flat in frequency
            rows.append({"factor": name, "factor_value": float(res["theta"][i, j]), "load_N": float(load),
                         "power_density_W_per_kg": float(res["power_density_W_per_kg"][i]),
                         "d_power_density_d_factor": g, "finite_difference": c,
                         "rel_diff": (g - c) / abs(c) if c != 0 else float("nan")})
    write_csv(args.out, rows, record(args, {"run_config": cfg, "check_step": check}, budget=cost,
                                     run={"wall_s": time.perf_counter() - t}), columns=GRAD_COLUMNS)
    print(f"derivative at the peak frequency (rel. step {args.rel_step:g}) vs the difference of the peak searched "
          f"again (step {check:g}); peak frequencies {', '.join(f'{f:g}' for f in res['theta'][:, -1])} Hz; "
          f"{time.perf_counter() - t:.0f} s")
    print(f"{'factor':24s} {'value':>8s} {'load':>6s} {'PD W/kg':>8s} {'dPD/dx':>10s} {'peak FD':>10s} {'rel':>8s}")
    for r in rows:
        print(f"{r['factor']:24s} {r['factor_value']:8.4g} {r['load_N']:6.0f} {r['power_density_W_per_kg']:8.4f} "
              f"{r['d_power_density_d_factor']:10.4g} {r['finite_difference']:10.4g} {r['rel_diff']:8.2%}")
    print(f"wrote {args.out}")
    return 0


def _parse_constraints(items):
    kw = {}
    for text in items:
        t = text.replace(" ", "")
        for prefix, key, unit in (("stall_load>=", "min_stall_load_N", "N"), ("mass<=", "max_mass_kg", "kg")):
            if t.startswith(prefix):
                try:
                    value = float(t[len(prefix):])
                except ValueError:
                    value = float("nan")
                if not (math.isfinite(value) and value > 0):
                    raise UsageError(f"constraint {text!r}: {prefix}{unit.upper()} needs a number > 0 {unit}")
                kw[key] = value
                break
        else:
            raise UsageError(f"unknown constraint {text!r}: use stall_load>=N or mass<=KG")
    return kw


def _optimize(args) -> int:
    from jaxworm.physics import factors as fct
    from jaxworm.studies.design import optimize as opt

    bounds = dict(opt.DEFAULT_BOUNDS)
    user = parse_bounds(args.bounds)
    bounds.update(user)
    if args.factors:
        names = [n.strip() for n in args.factors.split(",") if n.strip()]
        bad = [n for n in names if n not in fct.CONTINUOUS_FACTORS]
        if bad:
            raise UsageError(f"unknown factor(s) {bad}; known: {', '.join(fct.CONTINUOUS_FACTORS)}")
        bounds = {n: bounds[n] for n in names}
    try:
        budgets = [float(b) for b in number_list(args.sweep_budgets, name="sweep budget")]
    except UsageError as exc:
        raise UsageError(f"--sweep-budgets: {exc}") from None
    if any(not b >= 0 for b in budgets):
        raise UsageError(f"--sweep-budgets are multiples >= 0 of the optimiser's runs, got {args.sweep_budgets!r}")
    try:
        problem = opt.Problem.make(bounds, load_N=args.load, material=args.material, direction=args.direction,
                                   config=run_config(args), settle_taus=args.settle_taus, envelope=args.envelope,
                                   **_parse_constraints(args.constraint))
    except ValueError as e:
        raise UsageError(str(e)) from None
    if args.robust:
        from .robust import optimize_robust

        nominal = {} if args.nominal is None else {"--nominal": args.nominal}
        with reserved({"--out": args.out, "--plot": args.plot or figure_path(args, args.out)}, inputs=nominal):
            return optimize_robust(args, problem, budgets=budgets)
    if args.iterations is None:
        args.iterations = OPTIMIZE_ITERATIONS
    check_budget(args, opt.optimize_budget(problem, iterations=args.iterations, screen=args.screen,
                                              sweep_factors=budgets))
    # each finished material is kept beside --out; a rerun of the same command picks them up
    partial = args.out.with_name(args.out.name + ".partial")
    plot = args.plot or figure_path(args, args.out)
    with reserved({"--out": args.out, "--plot": plot, f"the finished materials of --out {args.out}": partial}):
        return _optimize_run(args, problem, budgets, partial, plot)


def _optimize_run(args, problem, budgets, partial, plot) -> int:
    from jaxworm.io import outputs
    from jaxworm.plots.design import optimize_path
    from jaxworm.studies.design import optimize as opt

    settings = {"problem": opt.problem_dict(problem), "iterations": args.iterations, "lr": args.lr,
                "screen": args.screen, "seed": args.seed, "sweep_budgets": budgets}
    done = {}
    if partial.exists():
        try:
            saved = json.loads(partial.read_text())
        except ValueError:
            saved = {}
        if saved.get("settings") == json.loads(json.dumps(settings, default=_json_default)):
            done = saved.get("materials", {})
            print(f"resuming: {', '.join(done) or 'nothing'} already done ({partial})", flush=True)

    def keep(mat, res):
        done[mat] = res
        outputs.write_text(partial, json.dumps({"settings": settings, "materials": done}, default=_json_default))

    def log(row):
        xs = " ".join(f"{n[:6]}={row[n]:.3f}" for n in problem.names)
        extra = f" stall v={1e3 * row['stall_speed_m_per_s']:.3f} mm/s" if "stall_speed_m_per_s" in row else ""
        print(f"[{row['material']}] it {row['iteration']:3d} PD {row['power_density_W_per_kg']:.4f} W/kg "
              f"f {row['frequency_Hz']:.1f} Hz m {row['mass_kg']:.3f} kg {row['status']}{extra} | {xs}", flush=True)

    t = time.perf_counter()
    res = opt.optimize_all(problem, iterations=args.iterations, learning_rate=args.lr, sweep_factors=budgets,
                           seed=args.seed, screen=args.screen, log=log, done=dict(done), on_material=keep)
    res["seconds"] = time.perf_counter() - t
    # the result, then its figure
    outputs.write_json(args.out, res, default=_json_default)
    plot = args.plot or figure_path(args, args.out)
    outputs.write_with(plot, lambda tmp: optimize_path(res, tmp, dpi=args.dpi))
    partial.unlink(missing_ok=True)  # every output is written: the finished materials are no longer needed
    for mat, r in res["materials"].items():
        jumps = ", ".join(f"{j['from_Hz']:.0f} -> {j['to_Hz']:.0f} Hz after iteration {j['after_iteration']}"
                          for j in r.get("frequency_jumps", []))
        print(f"{mat}: {r['runs']} simulated runs" + (f"; frequency rescans moved {jumps}" if jumps else ""))
        # a material finished before the result carried its convergence: from its path
        print("  " + convergence_line(r.get("convergence") or opt.convergence(r["path"])))
    print(f"\nplain peak-over-frequency verification at {args.load:g} N ({res['seconds']:.0f} s in all):")
    print(f"{'design':28s} {'PD W/kg':>8s} {'f* Hz':>6s} {'mass kg':>8s} {'tau s':>6s} {'settle s':>8s} "
          f"{'status':>10s}  limits (jaxworm check)")
    for v in res["verified"]:
        stall = f"  stall-load speed {v['stall_load_speed_mm_s']:.3f} mm/s" if "stall_load_speed_mm_s" in v else ""
        built = (f"buildable, margin {v['min_margin']:.3g} ({v['nearest_limit']})" if v["buildable"]
                 else f"not buildable: {v['binding_limit']}")
        print(f"{v['label']:28s} {v['power_density_W_per_kg']:8.4f} {v['peak_frequency_Hz']:6.0f} {v['mass_kg']:8.3f} "
              f"{v['time_constant_s']:6.3f} {v['settle_s']:8.2f} {v['status']:>10s}  {built}{stall}")
    if res["reading"]:
        print("\nwhat the optimum says:")
        for line in res["reading"]:
            print("  " + line)
    print(f"wrote {args.out} and {plot}")
    return 0


def _json_default(x):
    if isinstance(x, (np.floating, np.integer)):
        return x.item()
    if isinstance(x, np.ndarray):
        return x.tolist()
    if isinstance(x, (np.bool_,)):
        return bool(x)
    return str(x)


def _design_fields(items, what: str, *, positive: bool) -> dict:
    """``FIELD=VALUE`` items as {Design field: value}; unknown fields and non-numbers refused."""
    from jaxworm.physics.design import Design

    known = {f.name for f in dataclasses.fields(Design)}
    out = {}
    for text in items:
        k, sep, v = text.partition("=")
        k = k.strip()
        if not sep or not k:
            raise UsageError(f"{what} is FIELD=VALUE, got {text!r}")
        if k not in known:
            raise UsageError(f"{what} {text!r}: unknown Design field {k!r} (see jaxworm/design.py)")
        try:
            value = float(v)
        except ValueError:
            raise UsageError(f"{what} is FIELD=VALUE with a number, got {text!r}") from None
        if not math.isfinite(value) or (positive and not value > 0):
            raise UsageError(f"{what} {text!r}: needs a finite number{' > 0' if positive else ''}")
        if k in out:
            raise UsageError(f"{what} sets {k} twice")
        out[k] = value
    return out


def _read_data(path: Path):
    """The calibration data of ``path``, every cell checked (:data:`jaxworm.io.inputs.CALIBRATION`: one
    line naming the first bad cell)."""
    from jaxworm.io.inputs import CALIBRATION
    from jaxworm.studies.design import calibrate as cal

    from ._common import read_input

    if not path.is_file():
        raise UsageError(f"no such data file: {path}")
    frame = read_input(path, CALIBRATION).frame
    return cal.Data(frame["direction"].to_numpy(str), frame["load_N"].to_numpy(float),
                    frame["frequency_Hz"].to_numpy(float), frame["speed_mm_s"].to_numpy(float))


def _check_runs(args, frequencies, design, cfg, n_rows: int, directions, *, fit: bool, n_params: int = 0):
    """Validity of the frequencies for ``design`` and the budget of ``n_rows`` runs (a fit: many times)."""
    from jaxworm.engine import timestep
    from jaxworm.studies.sweeps import budget

    for direction in sorted(set(directions)):
        dt, _ = timestep.valid_time_step(design, direction, frequencies, cfg.dt_s,
                                       what="frequency_Hz" if fit else "drive frequency")
    f_low = float(np.min(frequencies))
    if fit:
        b = budget.calibrate_budget(n_rows, f_low, dt, cfg, n_params=n_params, iterations=args.iterations,
                                    screen=args.screen, starts=args.starts)
    else:
        b = budget.evaluate_budget("calibrate", n_rows, f_low, dt, cfg)
    check_budget(args, b)


def _calibrate(args) -> int:
    import jaxworm
    from jaxworm.io import outputs
    from jaxworm.io.tables import write_sidecar
    from jaxworm.studies.design import calibrate as cal

    cfg = run_config(args)
    if args.make_data is not None:
        truth = _design_fields(args.truth, "--truth", positive=False)
        design = jaxworm.PROTOTYPE.replace(**truth) if truth else jaxworm.PROTOTYPE
        _check_runs(args, args.frequencies, design, cfg, args.loads.size * args.frequencies.size, [args.direction],
                    fit=False)
        with reserved({"--make-data": args.make_data}, inputs={"--data": args.data}):
            data = cal.synthetic_data(design, args.loads, args.frequencies, direction=args.direction,
                                      noise_rel=args.noise, seed=args.seed, config=cfg)
            outputs.write_with(args.make_data, lambda tmp: cal.write_data(tmp, data))
            write_sidecar(args.make_data, record(args, {"run_config": cfg, "truth": truth}, seed=args.seed))
        print(f"wrote {len(data.load_N)} rows from the model ({truth or 'the prototype'}, noise {args.noise:g}) "
              f"to {args.make_data}")
        return 0
    if args.data is None:
        raise UsageError("give --data F.csv (or --make-data F.csv)")
    start = _design_fields(args.start, "--start", positive=True)
    data = _read_data(args.data)
    backward = np.flatnonzero(data.speed_mm_s < 0.0)
    if backward.size:
        print(f"note: {backward.size} row(s) of {args.data} have a negative speed (first: line {backward[0] + 2}); "
              "speed_mm_s is the advance against the load, which self-locking clamps keep >= 0 in both "
              "directions: is a sign flipped?", file=sys.stderr)
    if np.nanmax(np.abs(data.speed_mm_s)) < 0.05:
        print(f"note: every speed in {args.data} is below 0.05 mm/s; speed_mm_s is in mm/s (the prototype runs "
              "at ~1-4 mm/s): speeds in m/s fit to a bound", file=sys.stderr)
    params = [p.strip() for p in args.params.split(",")] if args.params else list(cal.DEFAULT_PARAMETERS)
    cal.check_params(params, jaxworm.PROTOTYPE)
    design = jaxworm.PROTOTYPE.replace(**start) if start else jaxworm.PROTOTYPE
    _check_runs(args, data.frequency_Hz, design, cfg, len(data.load_N), map(str, data.direction), fit=True,
                n_params=len(params))

    def log(row):
        vals = " ".join(f"{p}={row[p]:.5g}" for p in params)
        print(f"start {row['start']} it {row['iteration']:2d} rms {row['rms_mm_s']:.4f} mm/s | {vals}", flush=True)

    with reserved({"--out": args.out} if args.out is not None else {}, inputs={"--data": args.data}):
        return _calibrate_fit(args, data, params, start, cfg, log)


def _calibrate_fit(args, data, params, start, cfg, log) -> int:
    from jaxworm.engine.observables import STATUS_NAMES
    from jaxworm.io import outputs
    from jaxworm.studies.design import calibrate as cal

    t = time.perf_counter()
    res = cal.fit(data, params=params, start=start, config=cfg, iterations=args.iterations,
                  screen=args.screen, starts=args.starts, seed=args.seed, log=log)
    res["seconds"] = time.perf_counter() - t
    for i, st in enumerate(res["starts"]):
        print(f"start {i}: rms {st['rms_mm_s']:.4f} mm/s from " + " ".join(f"{p}={st['start'][p]:.4g}" for p in params)
              + (f"; stopped: {st['stopped']}" if st["stopped"] else ""))
    print(f"\nfitted ({len(data.load_N)} rows, rms residual {res['rms_mm_s']:.4f} mm/s, {res['seconds']:.0f} s):")
    for p in params:
        print(f"  {p:32s} {res['fitted'][p]:.6g}  (start {res['start'][p]:.6g}, {_fit_error_text(res, p)})")
    for p, side in res["at_bound"].items():
        print(f"note: {p} ended on its {side} bound ({res['fitted'][p] / res['start'][p]:.3g} x its start): the "
              "data would take it further, so it is not determined; widen the bound by changing its --start",
              file=sys.stderr)
    if res["dof"] <= 0:
        print(f"note: {len(data.load_N)} rows for {len(params) - len(res['at_bound'])} free parameter(s) leave no "
              "degree of freedom: the residual cannot tell the errors; add rows", file=sys.stderr)
    print("correlations:")
    for p, row in zip(params, res["correlation"]):
        print(f"  {p:32s} " + " ".join(f"{c:6.2f}" for c in row))
    print("residuals (mm/s):")
    for r in res["residuals"]:
        note = "" if r["status"] == 0 else f"  (model run {STATUS_NAMES[int(r['status'])]})"
        print(f"  {r['direction']} {r['load_N']:6.0f} N {r['frequency_Hz']:6.0f} Hz  data {r['speed_mm_s']:.4f}  "
              f"model {r['model_mm_s']:.4f}  residual {r['residual_mm_s']:+.4f}{note}")
    if args.out is not None:
        outputs.write_json(args.out, res, default=_json_default)
        print(f"wrote {args.out}")
    return 0


def _fit_error_text(res, p) -> str:
    se = res["std_error_rel"][p]
    if p in res["at_bound"]:
        return f"on its {res['at_bound'][p]} bound: no std. error"
    if not np.isfinite(se):
        return "std. error undetermined"
    return f"std. error {100 * se:.2f} %"


def _pareto(args) -> int:
    from jaxworm.engine.defaults import DEFAULT_GRID_HZ, DEFAULT_REFINE_POINTS
    from jaxworm.physics import factors as fct
    from jaxworm.studies.analyses import pareto
    from jaxworm.studies.sweeps import budget
    from jaxworm.studies.sweeps.sweep import SWEEP_CONFIG

    mats = [m.strip() for m in args.materials.split(",")]
    for m in mats:
        if m not in fct.MATERIAL_NAMES:
            raise UsageError(f"unknown material {m!r} in --materials {args.materials!r}; known: "
                             f"{', '.join(fct.MATERIAL_NAMES)}")
    if len(set(mats)) != len(mats):
        raise UsageError(f"--materials names a material twice: {args.materials!r}")
    optimum = None
    if args.optimum is not None:
        from jaxworm.io.inputs import InputError
        from jaxworm.studies.analyses.grid_report import read_optimum

        try:
            optimum = read_optimum(args.optimum)["optimum"]
        except InputError as exc:
            raise UsageError(f"--optimum {args.optimum}: not an optimize result ({exc})") from None
    config = SWEEP_CONFIG  # a steady start: it runs until its wind-ups are at rest, with no settling time to set
    plan = pareto.ParetoPlan(load_N=args.load, samples=args.samples, materials=mats, stall_loads_N=args.stall_loads,
                             direction=args.direction, seed=args.seed, config=config, envelope=args.envelope)
    # what the counts alone cost, before the designs are drawn; then the plan's estimate
    runs = len(DEFAULT_GRID_HZ) + DEFAULT_REFINE_POINTS + config.check_runs
    check_budget(args, budget.size_budget("pareto", designs=args.samples * len(mats), loads=len(plan.loads_N),
                                          runs_per_point=runs,
                                          periods=config.n_measure + 1))
    cost = check_budget(args, budget.plan_budget(plan.sweep_plan(), "pareto"))
    plot = args.plot or figure_path(args, args.out)
    with reserved({"--out": args.out, "--plot": plot}, inputs={"--optimum": args.optimum}):
        return _pareto_run(args, plan, optimum, plot, cost)


def _pareto_run(args, plan, optimum, plot, cost) -> int:
    from jaxworm.io import outputs
    from jaxworm.plots.design import pareto_front as plot_front
    from jaxworm.studies.analyses import pareto

    t = time.perf_counter()
    res = pareto.pareto_front(plan, workers=args.workers, progress=Progress("pareto"))
    write_csv(args.out, res.rows, record(args, {"plan": plan}, seed=args.seed, budget=cost,
                                         run={"wall_s": time.perf_counter() - t}),
              columns=res.columns)
    front = res.front
    print(f"{len(res.rows)} designs, {len(front)} on the front ({time.perf_counter() - t:.0f} s):")
    print(f"{'material':10s} {'stall N':>8s} {'PD W/kg':>8s} {'mass kg':>8s}  factors")
    for r in front:
        print(f"{r['material']:10s} {r['stall_load_N']:8.0f} {r['power_density_W_per_kg']:8.4f} {r['mass_kg']:8.3f}  "
              + " ".join(f"{n[:6]}={r[n]:.2f}" for n in plan.names))
    outputs.write_with(plot, lambda tmp: plot_front(res.rows, front, tmp, load_N=args.load, dpi=args.dpi,
                                                    candidates=res.candidates, optimum=optimum))
    print(f"wrote {args.out} and {plot}")
    return 0
