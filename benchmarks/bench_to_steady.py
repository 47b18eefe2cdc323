"""Time to an operating point's steady speed: the engine's steady start beside solve_ivp from the same state.

    python benchmarks/bench_to_steady.py            # the four points of ``jaxworm validate``
    python benchmarks/bench_to_steady.py --quick    # two of them, a shorter reference run

What a user asks of an operating point is its steady speed, and what it costs is the time to get
there. Both solvers start from the same state -- every part at rest, both couplers wound to the
motors' stall torque (:func:`jaxworm.physics.model.initial_state`,
:func:`jaxworm.reference.ode.initial_state`) -- and integrate the same equations (the reference with
k_se at the face load, the equations jaxworm carries). The reference integrates the start-up as it
happens; the engine's steady start takes the slow coupler wind-ups to their periodic state by
projective acceleration (:func:`jaxworm.engine.loop.run_items`), which is the engine's
method and not the reference's.

1. **The reference's steady speed.** One long run per point (``solve_ivp``, by default RK45 at rtol
   1e-4, the setting ``benchmarks/bench_throughput.py`` finds at jaxworm's accuracy) over ``--taus``
   rotor-coupler time constants; its speed over the last ``n_measure`` periods is its steady speed
   v_inf (the difference of its last two windows is printed: the run's own residual).
2. **The engine.** The default steady start (:func:`jaxworm.engine.batch.run_points`, ``DEFAULT_BATCH`` lanes
   working through a queue) on a batch of the points repeated, in one pinned process per core
   (``benchmarks/bench_kernel.py``'s workers), median of ``--repeats`` timed calls, compile apart;
   each point's error e = |v - v_inf| / max(|v_inf|, 0.1 mm/s) (a point's value is the same alone or
   in any batch).
3. **Matched accuracy.** The tolerance is the largest of the engine's errors. The reference's time
   to the steady speed is the earliest period end after which the speed over every window of
   ``n_measure`` periods of its long run stays within that tolerance of v_inf; the reference is then
   run again from the same state for exactly that many periods and timed (one run a point, after a
   dropped warm-up). The engine's error holds its time-step error and its start's; the reference's
   own integration error is not counted against it (its steady speed is the yardstick), so the
   reference is favoured.

Both figures are printed: per operating point (to its steady speed) and per simulated second (the
same work). Results: ``results/benchmarks/to_steady[_quick].csv`` and ``.md``.
"""

from __future__ import annotations

import argparse
import sys
from pathlib import Path

sys.path.insert(0, str(Path(__file__).resolve().parent))

import _machine as mc  # noqa: E402
import bench_kernel as bk  # noqa: E402  (its pinned workers, and its batches of operating points)


def parse(argv):
    p = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    p.add_argument("--quick", action="store_true", help="two points, a batch of 256, reference over 8 time constants")
    p.add_argument("--batch", type=int, default=None, help="runs of the engine's batch, both workers (default 1024)")
    p.add_argument("--repeats", type=int, default=3, help="timed engine calls after the dropped first")
    p.add_argument("--taus", type=float, default=None,
                   help="length of the reference's long run in rotor-coupler time constants (default 12)")
    p.add_argument("--measure-periods", type=int, default=8, help="periods of the speed window")
    p.add_argument("--setting", default="RK45:1e-4", help="the reference's solver setting METHOD:RTOL")
    p.add_argument("--out-dir", type=Path, default=mc.RESULTS)
    args = p.parse_args(argv)
    method, _, rtol = args.setting.partition(":")
    try:
        ok_rtol = float(rtol) > 0.0
    except ValueError:
        ok_rtol = False
    if not method or not ok_rtol:
        p.error(f"--setting takes METHOD:RTOL with RTOL > 0, e.g. RK45:1e-4; got {args.setting!r}")
    if args.batch is not None and (args.batch < 2 or args.batch % 2):
        p.error("--batch must be an even number >= 2 (half of it in each worker)")
    if args.repeats < 1:
        p.error("--repeats must be >= 1")
    if args.taus is not None and not args.taus > 0.0:
        p.error("--taus must be > 0")
    if args.measure_periods < 2 or args.measure_periods % 2:
        p.error("--measure-periods must be an even number >= 2")
    return args


def window_errors(positions, frequency_Hz: float, n_measure: int, v_inf: float):
    """The speed error (relative, as :func:`_machine.speed_error`) against ``v_inf`` of every window of
    ``n_measure`` periods of a run (its output position at each period end, ``positions[0..N]``), and
    the period each window ends at (``n_measure..N``)."""
    import numpy as np

    pos = np.asarray(positions, float)
    speeds = (pos[n_measure:] - pos[:-n_measure]) * frequency_Hz / n_measure  # window ending at period j
    return np.arange(n_measure, pos.size), np.array([mc.speed_error(v, v_inf) for v in speeds])


def settle_periods(positions, frequency_Hz: float, n_measure: int, v_inf: float, tol: float) -> int | None:
    """Fewest periods after which every window of ``n_measure`` periods of a run (see
    :func:`window_errors`) gives a speed within ``tol`` of ``v_inf``; None if even the last window is not."""
    return _settled_after(window_errors(positions, frequency_Hz, n_measure, v_inf)[1], n_measure, tol)


def _settled_after(err, n_measure: int, tol: float) -> int | None:
    import numpy as np

    bad = np.nonzero(err > tol)[0]
    if bad.size == 0:
        return n_measure
    if bad[-1] == err.size - 1:
        return None
    return int(bad[-1] + 1 + n_measure)


def main(argv=None) -> int:
    args = parse(argv)
    import numpy as np

    import jaxworm
    from jaxworm.engine.batch import DEFAULT_BATCH, coupler_time_constant
    from jaxworm.physics.model import derive, direction_weight
    from jaxworm.reference import ode as reference

    quick = args.quick
    points = [mc.POINTS[1], mc.POINTS[2]] if quick else list(mc.POINTS)
    batch = args.batch or (256 if quick else 1024)
    taus = args.taus or (8.0 if quick else 12.0)
    n_measure = args.measure_periods
    method, rtol = args.setting.split(":")[0], float(args.setting.split(":")[1])
    suffix = "_quick" if quick else ""
    info = mc.describe()
    uptime_before = bk._uptime()
    print("machine:", mc.machine_line(info), flush=True)
    print("uptime:", uptime_before, flush=True)

    # --- the engine, steady start, two pinned workers -----------------------------------------------------
    pool = bk.JaxwormWorkers(2)
    try:
        r = pool.measure(tuple(points), batch // 2, DEFAULT_BATCH, 0.0, args.repeats, 2, n_measure, "steady")
    finally:
        pool.close()
    sims = 2 * (batch // 2)
    steps = np.asarray(r["n_steps"], float)
    dts = np.asarray(r["dt_s"], float)
    engine = {"per_point_s": r["run_s"] / sims, "simulated_s": float(np.mean(steps * dts)),
              "steps": float(np.mean(steps)), "steps_per_s": r["steps_per_s"], "compile_s": r["compile_s"],
              "load_average": mc.load_now()}
    v_engine = r["speed_m_per_s"][: len(points)]
    t_engine = (steps * dts)[: len(points)]  # the first worker's first runs are the points, in order
    print(f"engine, steady start: {sims} runs in {r['run_s']:.3f} s ({engine['per_point_s'] * 1e3:.3f} ms a point, "
          f"{engine['steps']:.3g} steps and {engine['simulated_s']:.3f} s simulated a point on average, "
          f"{engine['steps_per_s']:.3g} steps/s)", flush=True)

    # --- the reference: its steady speed, then its time to it --------------------------------------------
    models = [reference.model_floats(derive(jaxworm.PROTOTYPE, direction_weight(d))) for d, _, _ in points]
    kw = dict(method=method, rtol=rtol, atol_scale=rtol / reference.DEFAULT_RTOL, stack_load="face")
    reference.simulate_reference(models[0], points[0][1], points[0][2], n_periods=4, n_measure=2, **kw)  # warm-up
    rows = []
    for (d, load, f), p, v_eng, t_eng in zip(points, models, v_engine, t_engine, strict=True):
        tau = float(coupler_time_constant(derive(jaxworm.PROTOTYPE, direction_weight(d))))
        n_long = int(np.ceil(taus * tau * f)) + n_measure
        long = reference.simulate_reference(p, load, f, n_periods=n_long, n_measure=n_measure, **kw)
        pos = long.period_end_positions_m
        v_inf = long.speed_m_per_s
        v_prev = (pos[-1 - n_measure // 2] - pos[-1 - n_measure - n_measure // 2]) * f / n_measure
        rows.append({"point": f"{d} {load:g} N {f:g} Hz", "frequency_Hz": f, "tau_s": tau, "long_periods": n_long,
                     "long_wall_s": long.wall_s, "v_inf_m_per_s": v_inf,
                     "long_residual": mc.speed_error(v_prev, v_inf), "engine_m_per_s": v_eng,
                     "engine_error": mc.speed_error(v_eng, v_inf), "engine_simulated_s": float(t_eng),
                     "_pos": pos, "_p": p, "_load": load})
        print(f"reference {d} {load:g} N {f:g} Hz: {n_long} periods ({taus:g} tau) in {long.wall_s:.1f} s, steady "
              f"{1e3 * v_inf:.6f} mm/s (residual {rows[-1]['long_residual']:.1e}); engine {1e3 * v_eng:.6f} mm/s, "
              f"error {rows[-1]['engine_error']:.2e}", flush=True)
    tol = max(row["engine_error"] for row in rows)
    curves = []
    for row in rows:
        f = row["frequency_Hz"]
        ends, err = window_errors(row.pop("_pos"), f, n_measure, row["v_inf_m_per_s"])
        curves.append((ends / f, err))
        k = _settled_after(err, n_measure, tol)
        p, load = row.pop("_p"), row.pop("_load")
        reached = k is not None
        k = row["long_periods"] if k is None else k
        timed = reference.simulate_reference(p, load, f, n_periods=k, n_measure=n_measure, **kw)
        row.update({"reference_periods": k, "reached": reached, "reference_simulated_s": k / f,
                    "reference_wall_s": timed.wall_s, "reference_per_simulated_s": timed.wall_s / (k / f),
                    "reference_error": mc.speed_error(timed.speed_m_per_s, row["v_inf_m_per_s"]),
                    "reference_rhs_evals": timed.nfev})
        print(f"reference {row['point']}: within {tol:.2e} after {k} periods ({k / f:.3f} s simulated"
              f"{'' if reached else ', not reached in the long run: a lower bound'}), {timed.wall_s:.2f} s", flush=True)

    ref_per_point = float(np.mean([row["reference_wall_s"] for row in rows]))
    ref_per_sim_s = float(np.median([row["reference_per_simulated_s"] for row in rows]))
    engine_per_sim_s = engine["per_point_s"] / engine["simulated_s"]
    summary = {"tolerance": tol, "engine_per_point_s": engine["per_point_s"], "reference_per_point_s": ref_per_point,
               "ratio_per_point": ref_per_point / engine["per_point_s"],
               "engine_per_simulated_s": engine_per_sim_s, "reference_per_simulated_s": ref_per_sim_s,
               "ratio_per_simulated_s": ref_per_sim_s / engine_per_sim_s,
               "all_reached": all(row["reached"] for row in rows)}
    for key, val in summary.items():
        print(f"{key}: {val}")
    print(f"=> to the steady speed, from the same state and at matched accuracy ({tol:.2g}): the engine "
          f"{summary['ratio_per_point']:.0f} x faster per operating point than solve_ivp ({method} rtol {rtol:g}); "
          f"{summary['ratio_per_simulated_s']:.0f} x per simulated second", flush=True)

    args.out_dir.mkdir(parents=True, exist_ok=True)
    csv_rows = [dict(row, kind="point") for row in rows]
    csv_rows.append(dict(kind="engine", batch=sims, workers=2, repeats=args.repeats, run_s=r["run_s"], **engine))
    csv_rows.append(dict(kind="summary", **summary))
    mc.write_csv(args.out_dir / f"to_steady{suffix}.csv", csv_rows)
    cmd = "python benchmarks/bench_to_steady.py" + (" --quick" if quick else "")
    md = [f"# Time to the steady speed{' (quick)' if quick else ''}: the engine's steady start beside solve_ivp", "",
          f"    {cmd}", "",
          f"Machine: {mc.machine_line(info)}.", "",
          f"`uptime` before: `{uptime_before}`; after: `{bk._uptime()}`.", "",
          "Both start from the same state (at rest, the couplers wound to stall torque) and integrate the same "
          "equations (k_se at the face load). The reference's steady speed v_inf is the last "
          f"{n_measure}-period window of a {taus:g}-time-constant run ({method} rtol {rtol:g}); the engine runs "
          f"its default steady start, {sims} runs (the points repeated) in two pinned workers of {DEFAULT_BATCH} "
          f"lanes, median of {args.repeats}, compile apart. Matched accuracy: the tolerance is the engine's "
          f"largest error against v_inf ({tol:.2g}); the reference is timed over the fewest periods after which every "
          f"{n_measure}-period window of its long run stays within it, run again from the start to exactly that "
          "length. Errors are relative to the speed or 0.1 mm/s, whichever is larger.", "",
          mc.markdown_table(["point", "v_inf mm/s", "long run residual", "engine mm/s", "engine error",
                             "reference periods to tolerance", "reference simulated s", "reference s",
                             "reference error at that length"],
                            [[row["point"], f"{1e3 * row['v_inf_m_per_s']:.6f}", mc.fmt(row["long_residual"]),
                              f"{1e3 * row['engine_m_per_s']:.6f}", mc.fmt(row["engine_error"]),
                              f"{row['reference_periods']}{'' if row['reached'] else ' (not reached)'}",
                              mc.fmt(row["reference_simulated_s"]), mc.fmt(row["reference_wall_s"]),
                              mc.fmt(row["reference_error"])] for row in rows]), "",
          mc.markdown_table(["", "s per operating point", "simulated s per point", "s per simulated s"],
                            [["engine, steady start", mc.fmt(engine["per_point_s"]), mc.fmt(engine["simulated_s"]),
                              mc.fmt(engine_per_sim_s)],
                             [f"solve_ivp {method} rtol {rtol:g}", mc.fmt(ref_per_point),
                              mc.fmt(float(np.mean([row["reference_simulated_s"] for row in rows]))),
                              mc.fmt(ref_per_sim_s)]]), "",
          f"**To the steady speed, per operating point: {summary['ratio_per_point']:.0f} x** (the reference's mean "
          "over the points against the engine's batch per point); per simulated second, the same work: "
          f"{summary['ratio_per_simulated_s']:.0f} x. The engine's steps per point: {engine['steps']:.3g} on "
          f"average ({engine['steps_per_s']:.3g} design-steps/s over both workers; load average "
          f"{engine['load_average']} after).", ""]
    (args.out_dir / f"to_steady{suffix}.md").write_text("\n".join(md))
    _figure(args.out_dir / f"to_steady{suffix}.png", rows, curves, tol, f"{method} rtol {rtol:g}")
    print(f"wrote {args.out_dir / f'to_steady{suffix}.csv'}, .md and .png")
    return 0


def _figure(path: Path, rows: list[dict], curves: list, tol: float, setting: str) -> None:
    """Each point's reference speed error over its run (by the end of each window) beside the engine's."""
    import matplotlib
    import numpy as np

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    fig, ax = plt.subplots(figsize=(7.5, 4.5))
    for row, (t, err) in zip(rows, curves, strict=True):
        line, = ax.semilogy(t, np.maximum(err, 1e-8), lw=1.2, label=f"{row['point']}: solve_ivp")
        ax.plot(row["engine_simulated_s"], max(row["engine_error"], 1e-8), "o", color=line.get_color(), ms=7)
        ax.axvline(row["reference_simulated_s"], color=line.get_color(), lw=0.8, ls=":")
    ax.axhline(tol, color="k", lw=0.8, ls="--", label=f"tolerance: the engine's largest error ({tol:.2g})")
    ax.plot([], [], "o", color="0.4", label="engine, steady start (simulated time of its run)")
    ax.set_xlabel("simulated time from the start (s); v_inf is each run's last window, so its error ends at 0")
    ax.set_ylabel("speed error against the steady speed")
    ax.set_title(f"Time to the steady speed: {setting} integrating the start-up, the engine's steady start", fontsize=9)
    ax.grid(alpha=0.3, which="both")
    ax.legend(fontsize=7)
    fig.tight_layout()
    fig.savefig(path, dpi=120)
    plt.close(fig)


if __name__ == "__main__":
    raise SystemExit(main())
