"""Throughput of the batched JAX path against the SciPy reference, per simulation, at matched accuracy.

    python benchmarks/bench_throughput.py            # batches 1..4096, four operating points
    python benchmarks/bench_throughput.py --quick    # a short version (~2 min)

JAX: :func:`jaxworm.engine.batch.run_points` on batches of 1 to 4096 operating points (the four points of
``jaxworm validate``, repeated), every batch the same run length; for each batch size the first call
(compilation plus one run) is timed apart and dropped, then the median of ``--repeats`` calls is taken
(``evaluate`` returns numpy arrays, so every call has finished when it returns). The reference
(:func:`jaxworm.reference.ode.simulate_reference`) runs each point once per solver setting, on the same
protocol and window, after one dropped warm-up run; its per-simulation time is the median over the
points. Every timed reference run integrates the equations jaxworm integrates (k_se at the face
load; ``--stack-load elastic`` times the reference's default, k_se at the stack's elastic load, whose
right-hand side solves for that load by Newton passes and costs ~1.5x more a simulated second).
Accuracy: the error in steady mean speed of every setting (and of jaxworm at its default step)
against a tight run (LSODA, rtol 1e-10, absolute tolerances 1e-4 of the defaults) of the same
equations, relative to the speed or to 0.1 mm/s, whichever is larger (a point at stall moves a few
um/s); the tight run of the other stack load is printed beside it. Matched
accuracy: the fastest reference setting whose largest error over the points is no larger than
jaxworm's. Then the same runs as sweeps run them: the engine's queued kernel in one pinned process
per core (``benchmarks/bench_kernel.py``'s workers), each run as long as its own frequency needs, so
that comparison is per simulated second. Results: ``results/benchmarks/throughput[_quick].csv`` and ``.md``.
"""

from __future__ import annotations

import argparse
import sys
from pathlib import Path

sys.path.insert(0, str(Path(__file__).resolve().parent))

import _machine as mc  # noqa: E402
import bench_kernel as bk  # noqa: E402  (its pinned workers, and its batches of operating points)

TIGHT = {"method": "LSODA", "rtol": 1e-10, "atol_scale": 1e-4}
DEFAULT_SETTINGS = "RK45:1e-3,RK45:1e-4,RK45:1e-5,LSODA:1e-4,LSODA:1e-6"


def parse(argv):
    p = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    p.add_argument("--quick", action="store_true", help="short runs, batches up to 256, two points")
    p.add_argument("--batches", default=None, help="batch sizes, comma separated (default 1,4,...,4096)")
    p.add_argument("--repeats", type=int, default=None, help="timed calls per batch size after the dropped first")
    p.add_argument("--settle", type=float, default=None, help="settling time (s) of every run (default 0.05)")
    p.add_argument("--measure-periods", type=int, default=None, help="periods of the speed window (default 8)")
    p.add_argument("--settings", default=None,
                   help=f"reference solver settings METHOD:RTOL, comma separated (default {DEFAULT_SETTINGS})")
    p.add_argument("--stack-load", choices=("face", "elastic"), default="face",
                   help="equations of the timed reference runs (default face: those jaxworm integrates)")
    p.add_argument("--devices", type=int, default=None, help="CPU devices for jax (default: every core)")
    p.add_argument("--out-dir", type=Path, default=mc.RESULTS)
    return p.parse_args(argv)


def main(argv=None) -> int:
    args = parse(argv)
    ndev = mc.use_host_devices(args.devices)
    import numpy as np

    import jaxworm
    from jaxworm.engine import timestep
    from jaxworm.engine.batch import run_points
    from jaxworm.engine.plans import RunConfig
    from jaxworm.physics.model import derive
    from jaxworm.reference import ode as reference

    quick = args.quick
    batches = ([int(b) for b in args.batches.split(",")] if args.batches
               else [1, 16, 256] if quick else [1, 4, 16, 64, 256, 1024, 4096])
    repeats = args.repeats or (2 if quick else 3)
    settle = args.settle if args.settle is not None else (0.01 if quick else 0.05)
    n_measure = args.measure_periods or (4 if quick else 8)
    settings = [(s.split(":")[0], float(s.split(":")[1]))
                for s in (args.settings or ("RK45:1e-4,LSODA:1e-6" if quick else DEFAULT_SETTINGS)).split(",")]
    points = [mc.POINTS[1], mc.POINTS[2]] if quick else list(mc.POINTS)
    suffix = "_quick" if quick else ""

    info = mc.describe()
    print("machine:", mc.machine_line(info), flush=True)
    config = RunConfig(settle_s=settle, n_measure=n_measure, start="rest")
    print(f"protocol: from rest, settle {settle} s, speed over {n_measure} periods of each run's own frequency",
          flush=True)

    # --- jax, batched -------------------------------------------------------------------------------
    rows, jax_rows = [], []
    speeds_jax = None
    for b in batches:
        call = (*bk._inputs(tuple(points), b), config)
        res, first = mc.timed(run_points, *call)
        walls = [mc.timed(run_points, *call)[1] for _ in range(repeats)]
        run = mc.median(walls)
        steps = np.asarray(res["n_steps"], float)
        dt = float(res["dt_s"][0])
        simulated = float(np.sum(steps * res["dt_s"]))
        row = {"kind": "jax", "batch": b, "devices": ndev, "n_steps": int(steps.max()), "dt_s": dt,
               "simulated_s": simulated / b, "per_simulated_s": run / simulated,
               "first_call_s": first, "compile_s": max(first - run, 0.0),
               "run_s": run, "per_sim_s": run / b, "sims_per_s": b / run, "steps_per_s": float(steps.sum()) / run,
               "load_average": mc.load_now()}
        rows.append(row)
        jax_rows.append(row)
        if b >= len(points):
            speeds_jax = res["speed_m_per_s"][: len(points)]
        print(f"jax batch {b:5d}: compile {row['compile_s']:6.1f} s, run {run:8.3f} s, "
              f"{row['sims_per_s']:9.2f} sims/s, {row['steps_per_s']:.3g} sim-steps/s", flush=True)
    res = run_points(*bk._inputs(tuple(points), len(points)), config)
    if speeds_jax is None:
        speeds_jax = res["speed_m_per_s"]
    # each point's own periods, for the reference to run the same
    periods = [int(s) // timestep.steps_per_period(f, h)
               for s, h, (_, _, f) in zip(res["n_steps"], res["dt_s"], points, strict=True)]
    n_steps = int(np.max(res["n_steps"]))

    # --- jax, as sweeps run it: the queued kernel in one pinned process per core --------------------------
    # (bench_kernel's workers: each a batch of half the runs through the engine's 32-lane queue, from rest,
    # settled for the same time and measured over the same periods, each run in periods of its own frequency)
    from jaxworm.engine.batch import DEFAULT_BATCH

    engine_rows = []
    pool = bk.JaxwormWorkers(2)
    try:
        for b in batches:
            if b < 2:
                continue
            r = pool.measure(tuple(points), b // 2, DEFAULT_BATCH, settle, repeats, 2, n_measure)
            sims = 2 * (b // 2)  # half the batch in each worker
            simulated = float(np.sum(np.asarray(r["n_steps"]) * np.asarray(r["dt_s"])))
            row = {"kind": "jax_engine", "batch": sims, "workers": 2, "run_s": r["run_s"],
                   "compile_s": r["compile_s"], "per_sim_s": r["run_s"] / sims,
                   "per_simulated_s": r["run_s"] / simulated, "simulated_s": simulated / sims,
                   "sims_per_s": sims / r["run_s"], "steps_per_s": r["steps_per_s"],
                   "load_average": mc.load_now()}
            rows.append(row)
            engine_rows.append(row)
            print(f"jax engine batch {row['batch']:5d} (two pinned workers): run {r['run_s']:8.3f} s, "
                  f"{row['sims_per_s']:9.2f} sims/s, {row['steps_per_s']:.3g} sim-steps/s, "
                  f"{row['per_simulated_s']:.3g} s per simulated s", flush=True)
    finally:
        pool.close()

    # --- reference --------------------------------------------------------------------------------------
    models = [reference.model_floats(derive(jaxworm.PROTOTYPE, d)) for d, _, _ in points]
    reference.simulate_reference(models[0], points[0][1], points[0][2], n_periods=2, n_measure=2)  # warm-up
    # tight references of both meanings of the stack load: the reference settings below integrate the
    # default (elastic), jaxworm integrates the face-load equations, so each is scored against its own limit
    tight, tight_face = [], []
    for (d, load, f), p, k in zip(points, models, periods, strict=True):
        r = reference.simulate_reference(p, load, f, n_periods=k, n_measure=n_measure, **TIGHT)
        rf = reference.simulate_reference(p, load, f, n_periods=k, n_measure=n_measure, stack_load="face", **TIGHT)
        tight.append(r.speed_m_per_s)
        tight_face.append(rf.speed_m_per_s)
        print(f"tight reference {d} {load:g} N {f:g} Hz: {1e3 * r.speed_m_per_s:.6f} mm/s ({r.wall_s:.1f} s); "
              f"with k_se at the face load {1e3 * rf.speed_m_per_s:.6f} mm/s", flush=True)
    err_jax = [mc.speed_error(v, t) for v, t in zip(speeds_jax, tight_face, strict=True)]
    gap = [mc.speed_error(t, tf) for t, tf in zip(tight, tight_face, strict=True)]
    err_jax_elastic = [mc.speed_error(v, t) for v, t in zip(speeds_jax, tight, strict=True)]
    for (d, load, f), e, e_el, g in zip(points, err_jax, err_jax_elastic, gap, strict=True):
        rows.append({"kind": "jax_error", "point": f"{d} {load:g} N {f:g} Hz", "dt_s": dt, "max_error": e,
                     "error_vs_elastic_reference": e_el, "stack_load_gap": g})
    ref_rows = []
    for method, rtol in settings:
        walls, errs, nfev = [], [], []
        own_tight = tight_face if args.stack_load == "face" else tight
        for (_, load, f), p, k, t in zip(points, models, periods, own_tight, strict=True):
            r = reference.simulate_reference(p, load, f, n_periods=k, n_measure=n_measure, method=method,
                                             rtol=rtol, atol_scale=rtol / reference.DEFAULT_RTOL,
                                             stack_load=args.stack_load)
            walls.append(r.wall_s)
            errs.append(mc.speed_error(r.speed_m_per_s, t) if r.success else float("inf"))
            nfev.append(r.nfev)
        sim_s = float(np.mean([k / f for (_, _, f), k in zip(points, periods, strict=True)]))
        row = {"kind": "reference", "method": method, "rtol": rtol, "per_sim_s": mc.median(walls),
               "per_simulated_s": mc.median([w_ / (k / f) for w_, k, (_, _, f) in zip(walls, periods, points,
                                                                                     strict=True)]),
               "sims_per_s": 1.0 / mc.median(walls), "simulated_s": sim_s, "rhs_evals": int(np.median(nfev)),
               "max_error": max(errs), "errors": ";".join(f"{e:.3g}" for e in errs), "load_average": mc.load_now()}
        rows.append(row)
        ref_rows.append(row)
        print(f"reference {method} rtol {rtol:g}: {row['per_sim_s']:.2f} s per simulation, "
              f"{row['rhs_evals']} RHS evaluations, largest speed error {row['max_error']:.2e}", flush=True)

    # --- summary ---------------------------------------------------------------------------------------
    e_jax = max(err_jax)
    best_jax = min(jax_rows, key=lambda r: r["per_sim_s"])
    big_jax = max(jax_rows, key=lambda r: r["batch"])
    matched = [r for r in ref_rows if r["max_error"] <= e_jax]
    match = min(matched, key=lambda r: r["per_sim_s"]) if matched else min(ref_rows, key=lambda r: r["max_error"])
    lsoda = next((r for r in ref_rows if r["method"] == reference.DEFAULT_METHOD
                  and r["rtol"] == reference.DEFAULT_RTOL), None)
    summary = {
        "jax_error": e_jax, "jax_best_batch": best_jax["batch"], "jax_best_per_sim_s": best_jax["per_sim_s"],
        "matched_setting": f"{match['method']} rtol {match['rtol']:g}", "matched_per_sim_s": match["per_sim_s"],
        "matched_error": match["max_error"], "matched_is_as_accurate": bool(matched),
        "ratio_best_batch": match["per_sim_s"] / best_jax["per_sim_s"],
        "ratio_largest_batch": match["per_sim_s"] / big_jax["per_sim_s"],
        "ratio_vs_validate_setting": (lsoda["per_sim_s"] / best_jax["per_sim_s"]) if lsoda else None,
    }
    if engine_rows:  # per simulated second: the engine's runs are each as long as their own frequency needs
        best_engine = min(engine_rows, key=lambda r: r["per_simulated_s"])
        summary.update({"engine_best_batch": best_engine["batch"],
                        "engine_best_per_simulated_s": best_engine["per_simulated_s"],
                        "ratio_engine": match["per_simulated_s"] / best_engine["per_simulated_s"]})
    for k, v in summary.items():
        print(f"{k}: {v}")
    print(f"=> at matched accuracy the batched JAX path (batch {best_jax['batch']}) is "
          f"{summary['ratio_best_batch']:.0f} x faster per simulation than solve_ivp ({summary['matched_setting']}); "
          f"{summary['ratio_largest_batch']:.0f} x at batch {big_jax['batch']}", flush=True)

    args.out_dir.mkdir(parents=True, exist_ok=True)
    mc.write_csv(args.out_dir / f"throughput{suffix}.csv", rows)
    equations = "face load, the equations jaxworm integrates" if args.stack_load == "face" else "elastic stack load"
    md = [f"# Throughput{' (quick)' if quick else ''}", "", f"Machine: {mc.machine_line(info)}.", "",
          f"Protocol: the points {', '.join(f'{d} {ld:g} N {f:g} Hz' for d, ld, f in points)}; settle "
          f"{settle} s from rest, speed over {n_measure} periods, each run in periods of its own frequency "
          f"(the longest {n_steps} steps of {dt:.3g} s). JAX: first call (compile + run) dropped, median of "
          f"{repeats}; `run_points` over {ndev} CPU device(s). Reference: one run per point after a dropped "
          "warm-up, the same periods, median over points.", "",
          mc.markdown_table(["batch", "compile s", "run s", "s per sim", "s per simulated s", "sims/s",
                             "sim-steps/s", "load avg"],
                            [[r["batch"], mc.fmt(r["compile_s"]), mc.fmt(r["run_s"]), mc.fmt(r["per_sim_s"]),
                              mc.fmt(r["per_simulated_s"]), mc.fmt(r["sims_per_s"]), mc.fmt(r["steps_per_s"]),
                              r["load_average"]]
                             for r in jax_rows]), "",
          mc.markdown_table(["solve_ivp", "rtol", "s per sim", "s per simulated s", "RHS evals",
                             "largest speed error", "errors per point", "jax (best batch) x faster"],
                            [[r["method"], mc.fmt(r["rtol"]), mc.fmt(r["per_sim_s"]), mc.fmt(r["per_simulated_s"]),
                              r["rhs_evals"], mc.fmt(r["max_error"]), r["errors"],
                              mc.fmt(r["per_sim_s"] / best_jax["per_sim_s"])]
                             for r in ref_rows]), "",
          f"jaxworm at its default step ({dt:.3g} s): largest speed error {e_jax:.2g} (per point "
          f"{';'.join(f'{e:.3g}' for e in err_jax)}) against the tight reference ({TIGHT['method']} rtol "
          f"{TIGHT['rtol']:g}) of its own equations (k_se at the face load); against the default reference "
          f"(k_se at the elastic stack load) {';'.join(f'{e:.3g}' for e in err_jax_elastic)}, the two "
          f"references differing by {';'.join(f'{g:.3g}' for g in gap)}. Each solve_ivp setting integrates "
          f"k_se at the {equations}, and is scored against the tight run of those equations. Errors are "
          "relative to the speed or 0.1 mm/s, whichever is larger.", "",
          f"**Matched accuracy**: {summary['matched_setting']} (error {match['max_error']:.2g}"
          f"{'' if matched else ', no setting tested was as loose as jaxworm'}) takes "
          f"{match['per_sim_s']:.3g} s per simulation; the batched JAX path takes "
          f"{best_jax['per_sim_s']:.3g} s at batch {best_jax['batch']}: **{summary['ratio_best_batch']:.0f} x** "
          f"faster ({summary['ratio_largest_batch']:.0f} x at batch {big_jax['batch']}).", ""]
    if engine_rows:
        md += ["## As sweeps run it", "",
               "The same runs (the same step and equations, from rest, settled as long and measured over as many "
               f"periods) through the engine's queued kernel (`jaxworm.engine.batch.run_points`, {DEFAULT_BATCH} "
               "lanes) in one pinned process per core, each half of the batch (`benchmarks/bench_kernel.py`'s "
               "workers); each run is as long as its own frequency needs, so the comparison is per simulated "
               "second.", "",
               mc.markdown_table(["batch", "run s", "s per sim", "s per simulated s", "sims/s", "sim-steps/s",
                                  "load avg"],
                                 [[r["batch"], mc.fmt(r["run_s"]), mc.fmt(r["per_sim_s"]), mc.fmt(r["per_simulated_s"]),
                                   mc.fmt(r["sims_per_s"]), mc.fmt(r["steps_per_s"]), r["load_average"]]
                                  for r in engine_rows]), "",
               f"**Matched accuracy, as sweeps run it**: {summary['matched_setting']} takes "
               f"{match['per_simulated_s']:.3g} s per simulated second; the engine takes "
               f"{summary['engine_best_per_simulated_s']:.3g} s at batch {summary['engine_best_batch']}: "
               f"**{summary['ratio_engine']:.0f} x** faster.", ""]
    (args.out_dir / f"throughput{suffix}.md").write_text("\n".join(md))
    print(f"wrote {args.out_dir / f'throughput{suffix}.csv'} and .md")
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
