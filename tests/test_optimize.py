"""Gradient-based design: bounds, constraints, a short optimisation that improves, verification, CLI.

Short runs only (RunConfig(settle_s=0.03, n_measure=2)); the full study is results/optimize/.
"""

import dataclasses
import json
from pathlib import Path

import jax
import numpy as np
import pytest

from jaxworm.engine.plans import RunConfig
from jaxworm.studies.design import optimize as opt

CFG = RunConfig(settle_s=0.03, n_measure=2)
BOUNDS = {"stack_diameter": (0.9, 1.3), "stator_diameter": (0.8, 1.5)}


def test_sigmoid_map_round_trip_stays_inside_bounds():
    p = opt.Problem.make(BOUNDS, config=CFG, min_stall_load_N=700.0)
    var = opt._Vars(p)
    z = var.z0([1.0, 1.2], [120.0, 90.0])
    x, dx = var.x(z)
    f, df = var.f(z)
    np.testing.assert_allclose(x, [1.0, 1.2])
    np.testing.assert_allclose(f, [120.0, 90.0])
    for zz in (np.full(4, -50.0), np.full(4, 50.0)):
        x, _ = var.x(zz)
        assert np.all(x >= p.lo - 1e-12) and np.all(x <= p.hi + 1e-12)
    # the Jacobian of the map by differences
    h = 1e-6
    x1, _ = var.x(z + h)
    np.testing.assert_allclose((x1 - var.x(z)[0]) / h, dx, rtol=1e-4)


def test_augmented_lagrangian_term():
    pen, t = opt._al_term(-1.0, 0.0, 10.0)
    assert pen == 0.0 and t == 0.0  # inactive constraint
    pen, t = opt._al_term(0.1, 0.0, 10.0)
    assert pen == pytest.approx(0.05) and t == pytest.approx(1.0)
    # its derivative in g is t
    h = 1e-7
    p2, _ = opt._al_term(0.1 + h, 0.5, 10.0)
    p1, t1 = opt._al_term(0.1, 0.5, 10.0)
    assert (p2 - p1) / h == pytest.approx(t1, rel=1e-5)


def test_problem_validation():
    with pytest.raises(ValueError):
        opt.Problem.make({"stack_length": (1.2, 1.1)})
    with pytest.raises(ValueError):
        opt.Problem.make({"no_such_factor": (0.5, 2.0)})
    with pytest.raises(ValueError):
        opt.Problem.make(BOUNDS, material="unobtainium")
    with pytest.raises(ValueError):
        opt.Problem.make(BOUNDS, max_mass_kg=-1.0)


def test_short_optimisation_improves_and_is_verified(tmp_path, capsys):
    from jaxworm.cli import main

    out = tmp_path / "o.json"
    rc = main(["optimize", "--load", "500", "--material", "2A12", "--factors", "stack_diameter,stator_diameter",
               "--bounds", "stack_diameter=0.9:1.3", "--bounds", "stator_diameter=0.8:1.5",
               "--constraint", "mass<=0.9", "--iterations", "4", "--lr", "0.3", "--screen", "8",
               "--settle", "0.03", "--measure-periods", "2", "--settle-taus", "0", "--out", str(out)])
    assert rc == 0
    res = json.loads(out.read_text())
    path = res["materials"]["2A12"]["path"]
    assert len(path) == 4
    pd = [row["power_density_W_per_kg"] for row in path]
    assert max(pd[1:]) > pd[0]  # the steps go uphill
    for row in path:
        assert 0.9 <= row["stack_diameter"] <= 1.3 and 0.8 <= row["stator_diameter"] <= 1.5
    labels = [v["label"] for v in res["verified"]]
    assert labels[0] == "prototype" and "optimum 2A12" in labels and "sweep x1 2A12" in labels
    sw = res["materials"]["2A12"]["sweeps"][0]
    assert sw["runs"] <= res["materials"]["2A12"]["runs"]  # the same budget of simulated runs
    assert (tmp_path / "o.png").stat().st_size > 1000
    o = res["optimum"]
    assert o["mass_kg"] <= 0.9 + 1e-9 and np.isfinite(o["power_density_W_per_kg"])
    assert any(line.startswith("tube_material: 2A12") for line in res["reading"])
    # four iterations cannot show that the path stopped gaining: the result and the output say so
    conv = res["materials"]["2A12"]["convergence"]
    assert conv == {"window": opt.CONVERGENCE_WINDOW, "gain": None, "converged": False}  # JSON has no inf
    assert "not converged" in capsys.readouterr().out


def _row(pd, feasible=True):
    return {"power_density_W_per_kg": pd, "feasible": feasible}


def test_convergence_is_the_best_iterates_gain_over_the_last_iterations():
    rising = [_row(1.0 + 0.01 * i) for i in range(40)]
    c = opt.convergence(rising, window=16)
    assert c["gain"] == pytest.approx((1.39 - 1.23) / 1.23) and not c["converged"]
    # a path that still moves about but no longer beats its best has converged
    plateau = rising[:20] + [_row(1.19 - 0.05 * (i % 3)) for i in range(20)]
    assert opt.convergence(plateau, window=16) == {"window": 16, "gain": 0.0, "converged": True}
    # a small gain is converged, one above CONVERGED_GAIN is not
    for factor, converged in ((0.5, True), (2.0, False)):
        last = _row(1.19 * (1.0 + factor * opt.CONVERGED_GAIN))
        assert opt.convergence(plateau + [last], window=16)["converged"] is converged
    # infeasible iterates do not count, however good
    assert opt.convergence(plateau + [_row(5.0, feasible=False)], window=16)["gain"] == 0.0
    # too short a path, or none feasible before the window, cannot tell; nothing feasible at all is NaN
    assert opt.convergence(rising[:16], window=16)["gain"] == float("inf")
    late = [_row(1.0, feasible=False)] * 20 + [_row(1.0)] * 20
    assert opt.convergence(late, window=30) == {"window": 30, "gain": float("inf"), "converged": False}
    c = opt.convergence([_row(1.0, feasible=False)] * 20, window=4)
    assert np.isnan(c["gain"]) and not c["converged"]
    with pytest.raises(ValueError, match="window"):
        opt.convergence(rising, window=0)


def test_the_commands_default_iterations_are_the_optimisers():
    from jaxworm.cli import _common, design_cmds

    assert _common.OPTIMIZE_ITERATIONS == opt.DEFAULT_ITERATIONS == opt.Options().iterations
    assert design_cmds.convergence_line({"window": 16, "gain": 0.0004, "converged": True}).startswith("converged")
    assert "NOT converged" in design_cmds.convergence_line({"window": 16, "gain": 0.02, "converged": False})
    for gain in (float("inf"), None):  # None: read back from a result's JSON
        assert design_cmds.convergence_line({"window": 16, "gain": gain, "converged": False}).startswith(
            "not converged: no feasible iterate before")


def test_settling_margin_and_its_jacobian():
    # the last margin is 1 - K tau / T_settle, tau the rotor-coupler lag (~0.08 s for the prototype)
    from jaxworm.physics.model import derive
    from jaxworm.physics.prototype import PROTOTYPE
    from jaxworm.studies.sweeps.sweep import coupler_time_constant

    p = opt.Problem.make({"coupler_wire_diameter": (0.6, 1.8), "stator_diameter": (0.8, 1.5)},
                         config=RunConfig(settle_s=0.4))
    val, jac = opt._margins(PROTOTYPE, p, np.array([1.0, 1.0]))
    tau = float(coupler_time_constant(derive(PROTOTYPE)))
    assert 1.0 - val[-1] == pytest.approx(3.0 * tau / 0.4, rel=0.05)
    # a thinner wire (softer coupler) and a larger stator (steeper motor curve) settle more slowly
    assert jac[-1, 0] > 0 and jac[-1, 1] < 0
    h = 1e-5
    for j in range(2):
        e = np.eye(2)[j] * h
        fd = (opt._margins(PROTOTYPE, p, 1.0 + e)[0] - opt._margins(PROTOTYPE, p, 1.0 - e)[0]) / (2 * h)
        np.testing.assert_allclose(jac[:, j], fd, rtol=1e-5, atol=1e-8)
    # a thin wire with a big stator cannot settle in 0.4 s; the same design with the rule off is fine
    assert opt._margins(PROTOTYPE, p, np.array([0.6, 1.4]))[0][-1] < 0
    off = opt.Problem.make({"coupler_wire_diameter": (0.6, 1.8), "stator_diameter": (0.8, 1.5)},
                           config=RunConfig(settle_s=0.4), settle_taus=0.0)
    assert opt._margins(PROTOTYPE, off, np.array([0.6, 1.4]))[0][-1] == 1.0
    with pytest.raises(ValueError, match="settling"):
        opt.Problem.make(BOUNDS, config=RunConfig(settle_s=0.0))


def test_cli_rejects_bad_constraints(tmp_path):
    from jaxworm.cli import main

    out = tmp_path / "o.json"
    assert main(["optimize", "--constraint", "speed>3", "--out", str(out)]) == 2
    assert main(["optimize", "--bounds", "stack_length=1", "--out", str(out)]) == 2
    assert main(["optimize", "--factors", "bogus", "--out", str(out)]) == 2


def test_stall_load_bracketing():
    from jaxworm.studies.analyses.pareto import stall_load

    assert stall_load([500, 700, 900], [2e-3, 1e-3, 0.0]) == (pytest.approx(898.0), "inside")
    assert stall_load([700, 500], [0.0, 0.0]) == (500.0, "below")  # never moves: an upper bound
    assert stall_load([500, 700], [1e-3, 1e-3]) == (700.0, "beyond")  # still moves: a lower bound
    load, where = stall_load([500, 700, 900], [1e-3, 2e-6, -1e-3])  # slips back past the stall
    assert where == "inside" and 500 < load <= 700


def test_an_interrupted_optimize_resumes_from_its_finished_materials(tmp_path, monkeypatch):
    # the simulation is replaced by stand-ins: what is tested is the bookkeeping of the command
    from jaxworm.cli import main

    calls, die = [], {"in": "TC4"}

    def fake_optimize(problem, **kw):
        calls.append(problem.material)
        if problem.material == die["in"]:
            raise KeyboardInterrupt  # the run dies in this material
        row = {"iteration": 0, "stack_diameter": 1.1, "stator_diameter": 0.9, "frequency_Hz": 120.0,
               "power_density_W_per_kg": 2.0, "feasible": True}
        return {"path": [row], "best": row, "runs": 3}

    def fake_verify(points, problem, **kw):
        return [{**pt, "peak_frequency_Hz": 120.0, "power_density_W_per_kg": 2.0, "speed_mm_s": 1.0,
                 "mass_kg": 0.5, "status": "ok", "time_constant_s": 0.05, "settle_s": 0.4, "buildable": True,
                 "binding_limit": "", "min_margin": 0.1, "nearest_limit": "stator_in_casing"} for pt in points]

    monkeypatch.setattr(opt, "optimize", fake_optimize)
    monkeypatch.setattr(opt, "budget_sweep", lambda *a, **k: {"samples": 3, "runs": 3, "best": None})
    monkeypatch.setattr(opt, "verify", fake_verify)
    monkeypatch.setattr(opt.fct, "MATERIAL_NAMES", ("2A12", "TC4"))
    out = tmp_path / "o.json"
    partial = tmp_path / "o.json.partial"
    args = ["optimize", "--factors", "stack_diameter,stator_diameter", "--out", str(out)]
    assert main(args) == 130  # interrupted in TC4
    assert set(json.loads(partial.read_text())["materials"]) == {"2A12"} and not out.exists()
    # other settings do not take up the finished material of another problem
    assert main(args + ["--seed", "3"]) == 130
    assert calls == ["2A12", "TC4", "2A12", "TC4"]
    # the same command again: 2A12 is not run again
    assert main(args) == 130 and calls[-2:] == ["2A12", "TC4"]  # the seed-3 run replaced the partial file
    assert main(args) == 130 and calls[-1] == "TC4"
    die["in"] = None
    assert main(args) == 0 and calls[-1] == "TC4" and calls.count("2A12") == 3
    assert set(json.loads(out.read_text())["materials"]) == {"2A12", "TC4"} and not partial.exists()


def _two_hills(f):
    # speed (m/s) against frequency: a low hill at 100 Hz and a higher one at 220 Hz
    lf = np.log(np.asarray(f, float))
    return 1e-3 * (np.exp(-((lf - np.log(100.0)) / 0.15) ** 2) + 2.0 * np.exp(-((lf - np.log(220.0)) / 0.15) ** 2))


@pytest.mark.parametrize("rescan", [False, True])
def test_frequency_rescan_leaves_a_lower_hill(monkeypatch, rescan):
    # Adam started on the lower hill of a two-hill speed curve climbs that hill; the coarse rescans
    # every outer_every iterations move it to the higher one. The runs are replaced by the curve
    # (the design factor does not matter to it): what is tested is the optimiser's logic.
    from jaxworm.studies.design import gradients as grd

    def sensitivities(base, theta, push, load_N, *, config, **kw):
        f = theta[:, -1]
        v = _two_hills(f)
        dv = np.zeros_like(theta)
        dv[:, -1] = (_two_hills(f * (1 + 1e-5)) - _two_hills(f * (1 - 1e-5))) / (2e-5 * f)
        load = np.asarray(load_N, float)
        return {"power_density_W_per_kg": load * v, "d_power_density": load[:, None] * dv, "speed_m_per_s": v,
                "d_speed": dv, "mass_kg": np.ones(f.size), "d_mass": np.zeros_like(theta),
                "status": np.zeros(f.size, int), "runs": 3 * f.size}

    def plain_values(base, theta, push, load_N, **kw):
        return {"speed_m_per_s": _two_hills(theta[:, -1]), "status": np.zeros(theta.shape[0], int)}

    monkeypatch.setattr(grd, "sensitivities", sensitivities)
    monkeypatch.setattr(grd, "plain_values", plain_values)
    p = opt.Problem.make({"stack_diameter": (0.9, 1.3)}, config=RunConfig(settle_s=0.4), settle_taus=0.0)
    res = opt.optimize(p, iterations=24, learning_rate=0.1, f0=100.0, rescan=rescan)
    f_end = res["path"][-1]["frequency_Hz"]
    if rescan:
        assert res["frequency_jumps"][0]["to_Hz"] > 200.0
        assert f_end == pytest.approx(220.0, rel=0.03)
        assert res["best"]["power_density_W_per_kg"] == pytest.approx(1.0, rel=0.01)  # 500 N x 2 mm/s / 1 kg
    else:
        assert not res["frequency_jumps"] and f_end == pytest.approx(100.0, rel=0.03)


def test_pareto_front_is_the_non_dominated_settled_designs(tmp_path):
    import csv

    from jaxworm.cli import main

    out = tmp_path / "p.csv"
    rc = main(["pareto", "--load", "500", "--samples", "3", "--materials", "2A12",
               "--stall-loads", "700,1000,1500,2500", "--out", str(out)])
    assert rc == 0
    rows = list(csv.DictReader(out.open()))
    assert len(rows) == 3 and {"stall_load_N", "power_density_W_per_kg", "pareto", "stall_bracket"} <= set(rows[0])
    good = [r for r in rows if r["stall_bracket"] == "inside" and r["status"] == "ok"]
    front = [r for r in rows if r["pareto"] == "True"]
    assert good and all(r in good for r in front)

    def dominates(a, b):
        pa, sa, pb, sb = (float(a["power_density_W_per_kg"]), float(a["stall_load_N"]),
                          float(b["power_density_W_per_kg"]), float(b["stall_load_N"]))
        return pa >= pb and sa >= sb and (pa > pb or sa > sb)

    for r in good:
        assert (r in front) != any(dominates(o, r) for o in good)
    assert (tmp_path / "p.png").stat().st_size > 1000


# --- the optimiser as init/step: the same path as the loop before the split, and states that resume --------

#: The path of the synthetic problem below as the optimiser computed it before it became init/step
#: (one loop in optimize()): every iterate's row, the frequency jumps and the run count.
PATH_BEFORE_SPLIT = Path(__file__).with_name("data") / "optimize_path_before_split.json"


def _synthetic_speed(theta, load):
    # two hills in frequency (the lower one moves with the stator factor), a level that rises with the
    # stack factor, and a stall near 900 N x the stack factor
    x0, x1, f = theta[:, 0], theta[:, 1], theta[:, -1]
    lf = np.log(f)
    hills = np.exp(-((lf - np.log(100.0 * x1)) / 0.2) ** 2) + 1.6 * np.exp(-((lf - np.log(210.0)) / 0.15) ** 2)
    level = 1.0 + 0.8 * (x0 - 1.0) - 0.6 * (x1 - 1.0) ** 2
    return 1e-3 * level * hills * (1.0 - np.asarray(load, float) / (900.0 * x0))


def _synthetic_mass(theta):
    return 0.4 + 0.3 * theta[:, 0] ** 2 + 0.2 * theta[:, 1]


def _synthetic_status(theta):
    from jaxworm.engine.observables import STATUS

    return np.where(theta[:, 0] > 1.15, STATUS["diverged"], STATUS["ok"])  # a region where the runs fail


def _central(fn, theta, h=1e-6):
    d = np.zeros_like(theta)
    for j in range(theta.shape[1]):
        step = h * np.abs(theta[:, j])
        up, dn = theta.copy(), theta.copy()
        up[:, j] += step
        dn[:, j] -= step
        d[:, j] = (fn(up) - fn(dn)) / (2 * step)
    return d


def _sensitivities(base, theta, push, load_N, *, config, **kw):
    theta = np.asarray(theta, float)
    load = np.broadcast_to(np.asarray(load_N, float), (theta.shape[0],))
    v, m = _synthetic_speed(theta, load), _synthetic_mass(theta)
    return {"power_density_W_per_kg": load * v / m,
            "d_power_density": _central(lambda t: load * _synthetic_speed(t, load) / _synthetic_mass(t), theta),
            "speed_m_per_s": v, "d_speed": _central(lambda t: _synthetic_speed(t, load), theta), "mass_kg": m,
            "d_mass": _central(_synthetic_mass, theta), "status": _synthetic_status(theta),
            "runs": (2 * theta.shape[1] + 1) * theta.shape[0]}


def _plain_values(base, theta, push, load_N, **kw):
    theta = np.asarray(theta, float)
    load = np.broadcast_to(np.asarray(load_N, float), (theta.shape[0],))
    return {"speed_m_per_s": _synthetic_speed(theta, load), "status": _synthetic_status(theta)}


def _synthetic_margins(base, problem, x):
    x = np.asarray(x, float)
    val = np.array([1.26 - x[0], x[1] - 0.84, 1.0 - 0.4 * x[0] * x[1]])
    return val, np.array([[-1.0, 0.0], [0.0, 1.0], [-0.4 * x[1], -0.4 * x[0]]])


def _synthetic_problem():
    # the stall and mass constraints, the physical margins, failed runs and frequency jumps all take part
    return opt.Problem.make(BOUNDS, config=RunConfig(settle_s=0.4), settle_taus=0.0, min_stall_load_N=940.0,
                            max_mass_kg=0.95)


@pytest.fixture
def synthetic(monkeypatch):
    """The optimiser's runs and margins replaced by analytic functions: the logic is under test."""
    from jaxworm.studies.design import gradients as grd

    monkeypatch.setattr(grd, "sensitivities", _sensitivities)
    monkeypatch.setattr(grd, "plain_values", _plain_values)
    monkeypatch.setattr(opt, "_margins", _synthetic_margins)
    return _synthetic_problem()


SYNTHETIC_RUN = dict(iterations=30, learning_rate=0.12, outer_every=5, x0={"stack_diameter": 1.05}, f0=[100.0, 100.0])


def _numbers(rows, drop=("seconds",)):
    return [{k: v for k, v in row.items() if k not in drop} for row in rows]


#: How far the optimiser's path may lie from the recorded one. The path was recorded on another CPU,
#: whose rounding differs in the last bits (FMA contraction, vector width, the BLAS kernel): that acts
#: like a start a few ulps away, and the augmented-Lagrangian steps amplify such a perturbation to
#: ~2e-7 of a value's scale in 30 iterations (a start 4 ulps away, checked below). A change of the
#: algorithm as small as 1e-5 in the learning rate moves the path by more than 1e-5 (checked below).
PATH_RTOL = 1e-6


def _path(problem, **change):
    # the loop before the split kept its penalty fixed (mu_growth 1), and its rows had no "mu"
    res = opt.optimize(problem, **{**SYNTHETIC_RUN, "mu_growth": 1.0, **change})
    assert all(row["mu"] == res["path"][0]["mu"] for row in res["path"])
    return {"path": _numbers(res["path"], drop=("seconds", "mu")), "frequency_jumps": res["frequency_jumps"],
            "runs": res["runs"]}


def _deviation(new, old) -> float:
    """Largest difference of a number between two paths, over the largest magnitude of its key."""
    diff, scale = {}, {}
    for a, b in zip(new["path"] + new["frequency_jumps"], old["path"] + old["frequency_jumps"]):
        for k, v in b.items():
            if isinstance(v, float):
                diff[k] = max(diff.get(k, 0.0), abs(a[k] - v))
                scale[k] = max(scale.get(k, 0.0), abs(v))
    return max((diff[k] / scale[k] for k in diff if scale[k] > 0), default=0.0)


def test_same_path_as_the_loop_before_the_split(synthetic):
    ref = json.loads(PATH_BEFORE_SPLIT.read_text())
    got = _path(synthetic)
    assert got["runs"] == ref["runs"] and len(got["path"]) == len(ref["path"])
    assert len(got["frequency_jumps"]) == len(ref["frequency_jumps"])
    statuses = [row["status"] for row in ref["path"]]
    assert "diverged" in statuses and ref["frequency_jumps"]  # the reference takes every branch
    for new, old in zip(got["path"] + got["frequency_jumps"], ref["path"] + ref["frequency_jumps"]):
        assert new.keys() == old.keys()
        for k, v in old.items():
            if not isinstance(v, float):
                assert new[k] == v, k
    assert _deviation(got, ref) <= PATH_RTOL


def test_the_recorded_paths_tolerance_covers_rounding_and_not_a_change(synthetic):
    got = _path(synthetic)
    x0 = SYNTHETIC_RUN["x0"]["stack_diameter"]
    nudged = _path(synthetic, x0={"stack_diameter": x0 + 4 * float(np.spacing(x0))})
    assert 0.0 < _deviation(nudged, got) <= PATH_RTOL / 2
    changed = _path(synthetic, learning_rate=SYNTHETIC_RUN["learning_rate"] * (1 + 1e-5))
    assert _deviation(changed, got) > 10 * PATH_RTOL


def test_stepping_from_a_saved_state_continues_exactly(synthetic):
    import pickle

    options = opt.Options(iterations=12, learning_rate=0.12, outer_every=5)
    state = opt.init(synthetic, {"stack_diameter": 1.05}, f0=[100.0, 100.0], options=options)
    straight = state
    for _ in range(12):
        straight = opt.step(synthetic, straight)
    part = state
    for _ in range(5):
        part = opt.step(synthetic, part)
    z_before = part.z.copy()
    again = opt.step(synthetic, part)
    np.testing.assert_array_equal(part.z, z_before)  # step leaves its input alone
    assert part.iteration == 5 and len(part.path) == 5 and again.iteration == 6
    resumed = pickle.loads(pickle.dumps(part))  # a state saved to disk and read back
    for _ in range(7):
        resumed = opt.step(synthetic, resumed)
    assert _numbers(resumed.path) == _numbers(straight.path)
    np.testing.assert_array_equal(resumed.z, straight.z)
    np.testing.assert_array_equal(resumed.lam_user, straight.lam_user)
    np.testing.assert_array_equal(resumed.lam_phys, straight.lam_phys)
    assert resumed.runs == straight.runs and resumed.jumps == straight.jumps
    assert _numbers([resumed.best]) == _numbers([straight.best])
    for a, b in zip(jax.tree_util.tree_leaves(resumed.adam), jax.tree_util.tree_leaves(straight.adam)):
        np.testing.assert_array_equal(np.asarray(a), np.asarray(b))
    assert np.any(straight.lam_user > 0)  # the multipliers moved: the outer updates took part
    # optimize() is the same loop
    res = opt.optimize(synthetic, iterations=12, learning_rate=0.12, outer_every=5, x0={"stack_diameter": 1.05},
                       f0=[100.0, 100.0])
    assert _numbers(res["path"]) == _numbers(straight.path) and res["runs"] == straight.runs


def test_the_penalty_grows_where_a_constraint_stalls_and_the_budget_is_then_met(synthetic):
    # a mass budget below the unconstrained optimum's mass, which the objective pulls against: with a
    # fixed penalty the multiplier grows by mu g per update only and the run ends over the budget; with
    # the penalty growing where the violation does not fall to a quarter between updates, it ends
    # within the budget, with feasible iterates, at a higher power density
    problem = dataclasses.replace(synthetic, min_stall_load_N=None, max_mass_kg=0.95)
    run = {**SYNTHETIC_RUN, "f0": [100.0]}
    fixed = opt.optimize(problem, **run, mu_growth=1.0)
    grown = opt.optimize(problem, **run)
    tol = opt.Options().tol
    assert fixed["path"][-1]["g_mass"] > tol
    assert fixed["penalty"]["mu_last"] == fixed["penalty"]["mu_first"] == 10.0
    assert grown["path"][-1]["g_mass"] <= tol and grown["path"][-1]["feasible"]
    assert grown["penalty"]["mu_last"] > grown["penalty"]["mu_first"]
    mus = [row["mu"] for row in grown["path"]]
    assert all(b >= a for a, b in zip(mus, mus[1:]))  # the penalty only grows, at multiplier updates
    changed = [i for i in range(1, len(mus)) if mus[i] != mus[i - 1]]
    assert all(i % run["outer_every"] == 0 for i in changed)
    best_fixed = fixed["best"]["power_density_W_per_kg"] if fixed["best"] else 0.0
    assert grown["best"]["power_density_W_per_kg"] > best_fixed


def test_a_penalty_already_met_does_not_grow(synthetic):
    # no constraint binds: the violation stays at zero and the penalty where it started
    problem = dataclasses.replace(synthetic, min_stall_load_N=None, max_mass_kg=5.0)
    res = opt.optimize(problem, **{**SYNTHETIC_RUN, "f0": [100.0]})
    assert all(row["g_mass"] < 0 for row in res["path"])
    assert res["penalty"]["mu_last"] == 10.0


def test_optimize_reports_the_convergence_of_its_own_path(synthetic):
    res = opt.optimize(synthetic, **{**SYNTHETIC_RUN, "iterations": 100})
    assert res["convergence"] == opt.convergence(res["path"])
    assert res["convergence"]["converged"]  # the synthetic optimum is reached within 100 iterations
    short = opt.optimize(synthetic, **{**SYNTHETIC_RUN, "iterations": opt.CONVERGENCE_WINDOW})
    assert not short["convergence"]["converged"]


def test_a_state_belongs_to_its_problem(synthetic):
    state = opt.init(synthetic, f0=[120.0, 120.0], options=opt.Options(iterations=2))
    other = opt.Problem.make({"stack_diameter": (0.9, 1.3)}, config=RunConfig(settle_s=0.4), settle_taus=0.0)
    with pytest.raises(ValueError, match="another problem"):
        opt.step(other, state)
    with pytest.raises(ValueError):
        opt.Options(outer_every=0)
    with pytest.raises(ValueError, match="mu"):
        opt.init(synthetic, f0=120.0, mu=0.0)


def test_every_limit_is_a_constraint_of_the_optimiser():
    """The optimiser's physical constraints are the limits of jaxworm.physics.limits (their margins, and
    the settling margin last), with their derivatives in the factors."""
    from jaxworm import PROTOTYPE
    from jaxworm.physics import limits

    p = opt.Problem.make({"nut_diameter": (0.8, 1.3), "stack_diameter": (0.9, 1.3)}, config=CFG, settle_taus=0.0)
    val, jac = opt._margins(PROTOTYPE, p, np.array([1.2, 1.0]))
    assert val.size == len(limits.NAMES) + 1 and jac.shape == (val.size, 2)
    i = limits.NAMES.index("screw_in_stack_bore")
    # 12 mm + 1 mm in an 11.14 mm bore: (11.143 - 13) / 11.143; a larger screw less margin, a larger stack more
    assert val[i] == pytest.approx(1.0 - 13.0 / 11.142857, rel=1e-6) and jac[i, 0] < 0 < jac[i, 1]
    np.testing.assert_allclose(val[:-1], np.asarray(limits.margin_array(
        __import__("jaxworm").physics.factors.apply_factors(PROTOTYPE, {"nut_diameter": 1.2}))), rtol=1e-12)
    assert opt.problem_dict(p)["envelope"] == "grow" and opt.problem_dict(p)["safety_factor"] == 1.5


@pytest.mark.parametrize("given", [None, 7])
def test_optimize_robust_takes_each_searchs_own_iterations_unless_given(tmp_path, monkeypatch, given):
    # the budgets are computed with the iterations each search would run, then refused (--max-steps 1)
    from jaxworm.cli import _common, main
    from jaxworm.studies.analyses import robust as rb

    seen = {}

    def spy(name, fn):
        def wrapped(*a, **k):
            seen[name] = k["iterations"]
            return fn(*a, **k)
        return wrapped

    monkeypatch.setattr(rb, "search_budget", spy("robust", rb.search_budget))
    monkeypatch.setattr(opt, "optimize_budget", spy("nominal", opt.optimize_budget))
    args = ["optimize", "--robust", "--samples", "16", "--max-steps", "1", "--out", str(tmp_path / "r.json")]
    assert main(args + ([] if given is None else ["--iterations", str(given)])) == 2
    want = ((_common.ROBUST_OPTIMIZE_ITERATIONS, _common.OPTIMIZE_ITERATIONS) if given is None
            else (given, given))
    assert (seen["robust"], seen["nominal"]) == want
    assert not (tmp_path / "r.json").exists()
