"""Rankings over the drawn models, the compliance placements, the likelihood, the robust optimum and the
design to a requirement. The statistics are checked on hand-made numbers; the runs are tiny (a few
periods at two frequencies), they check the machinery, not the physics."""

from __future__ import annotations

import csv
import json
import math

import numpy as np
import pytest

from jaxworm.engine.plans import RunConfig
from jaxworm.physics import factors as fct
from jaxworm.physics import stack
from jaxworm.physics.model import derive
from jaxworm.physics.prototype import PROTOTYPE
from jaxworm.studies.analyses import robust as rb
from jaxworm.studies.analyses import uncertainty as unc

TINY = RunConfig(settle_s=0.01, n_measure=2, start="rest")
GRID = (100.0, 200.0)
COND = (400.0, 500.0, 900.0)


# --- the compliance placements ------------------------------------------------------------------------

def _plate_coefficient(ratio: float, nu: float, edge: str) -> float:
    """c of delta = c (1 - nu^2) a^2 P / (E t^3) for an annular plate loaded along its bore, its rim
    clamped or simply supported: w = c0 + c1 r^2 + c2 ln r + c3 r^2 ln r, by its four edge conditions."""
    a, b, P, D = 1.0, ratio, 1.0, 1.0

    def w(r):
        return np.array([1.0, r * r, np.log(r), r * r * np.log(r)])

    def dw(r):
        return np.array([0.0, 2 * r, 1 / r, 2 * r * np.log(r) + r])

    def d2w(r):
        return np.array([0.0, 2.0, -1 / r**2, 2 * np.log(r) + 3])

    def d3w(r):
        return np.array([0.0, 0.0, 2 / r**3, 2 / r])

    def moment(r):
        return -D * (d2w(r) + nu / r * dw(r))

    def shear(r):
        return -D * (d3w(r) + d2w(r) / r - dw(r) / r**2)

    rows = [moment(b), shear(b), w(a), dw(a) if edge == "clamped" else moment(a)]
    c = np.linalg.solve(np.array(rows), np.array([0.0, -P / (2 * np.pi * b), 0.0, 0.0]))
    return abs(w(b) @ c - w(a) @ c) * 12 * D / (P * a * a)


def test_the_support_plate_range_is_the_rim_from_clamped_to_simply_supported():
    by = {e.field: e for e in unc.placement_ranges()}
    e = by["nut_support_roark_coefficient"]
    b_over_a = 0.5 * 11e-3 / PROTOTYPE.nut_support_outer_radius_m  # the screw's bore in the plate
    assert b_over_a == pytest.approx(0.275)
    clamped = _plate_coefficient(b_over_a, PROTOTYPE.nut_support_poisson_ratio, "clamped")
    simple = _plate_coefficient(b_over_a, PROTOTYPE.nut_support_poisson_ratio, "simple")
    assert clamped == pytest.approx(0.22, abs=0.01)  # Roark's 0.2, the prototype's, is the clamped rim
    assert e.low == PROTOTYPE.nut_support_roark_coefficient
    assert e.high == pytest.approx(e.low * simple / clamped, rel=2e-3)


def test_the_prototype_carries_no_alternative_compliance_and_the_new_ones_sit_in_series():
    assert PROTOTYPE.stack_base_compliance_m_per_N == 0.0 and PROTOTYPE.housing_joint_compliance_m_per_N == 0.0
    c = 5e-9
    m0, m1 = derive(PROTOTYPE), derive(PROTOTYPE.replace(housing_joint_compliance_m_per_N=c))
    assert 1.0 / float(m1.k_section) == pytest.approx(1.0 / float(m0.k_section) + c, rel=1e-12)
    # the stack's base in series with ceramic and bond layers, at every load of the polynomial's range
    kw = dict(ceramic_N_per_m=7.5e7, preload_N=300.0, k_i0_N_per_m=3.54e7, k_i1_per_m=2e4, springs_N_per_m=1e6)
    for load in (0.0, 500.0):
        bare = stack.equivalent_stiffness(load, **kw) - 1e6
        based = stack.equivalent_stiffness(load, **kw, base_compliance_m_per_N=c) - 1e6
        assert 1.0 / float(based) == pytest.approx(1.0 / float(bare) + c, rel=1e-12)
    # a larger stack's base is a larger interface
    d = fct.apply_factors(PROTOTYPE.replace(stack_base_compliance_m_per_N=c), {"stack_diameter": 1.25})
    assert float(d.stack_base_compliance_m_per_N) == pytest.approx(c / 1.25**2)


def test_placing_the_compliance_keeps_the_loop_and_shares_it_on_the_simplex():
    n = 16
    placed, units, names = unc.draw_with_units(n, seed=2, placements=True)
    plain, plain_units, plain_names = unc.draw_with_units(n, seed=2, placements=False)
    assert names[:len(plain_names)] == plain_names and names[-4:] == [f"share_{p}" for p in unc.PLACES]
    np.testing.assert_array_equal(units[:, :len(plain_names)], plain_units)  # the same draw of the rest
    shares = units[:, -4:]
    np.testing.assert_allclose(shares.sum(axis=1), 1.0, rtol=1e-12)
    assert np.all(shares[:, 0] >= unc.BOND_FLOOR - 1e-12) and np.all(shares >= -1e-12)
    for a, b in zip(plain, placed):
        assert a.stack_length_m == b.stack_length_m and a.husm_free_speed_rpm == b.husm_free_speed_rpm
        before = unc.bond_layer_compliance(a) + unc.support_plate_compliance(a)
        after = (unc.bond_layer_compliance(b) + unc.support_plate_compliance(b) + b.housing_joint_compliance_m_per_N
                 + b.stack_base_compliance_m_per_N)
        assert after == pytest.approx(before, rel=1e-9)  # at the preload, the loop keeps its compliance
        assert b.nut_support_roark_coefficient <= 0.72 + 1e-12
    with pytest.raises(ValueError, match="summing to 1"):
        unc.place_compliance(PROTOTYPE, [0.5, 0.5, 0.5, 0.0])


# --- the likelihood and the weighted statistics --------------------------------------------------------

def test_the_likelihood_of_the_measured_points_by_hand():
    at_centre = {"speed_500N_mm_s": 2.2, "rated_load_N": 500.0, "stall_load_N": 750.0, "curve_top_load_N": 1000.0}
    assert unc.log_likelihood(at_centre) == 0.0
    one_sigma = dict(at_centre, speed_500N_mm_s=2.2 + (2.9 - 1.6) / 4, stall_load_N=800.0)
    assert unc.log_likelihood(one_sigma) == pytest.approx(-1.0)  # -1/2 for each point one sigma off
    censored = dict(at_centre, stall_load_N=np.inf, curve_top_load_N=800.0)  # still moving at 800 N
    assert unc.log_likelihood(censored) == pytest.approx(math.log(0.5 * math.erfc(1.0 / math.sqrt(2.0))))
    assert unc.log_likelihood(dict(at_centre, speed_500N_mm_s=np.nan)) == -np.inf
    w = unc.likelihood_weights([at_centre, one_sigma, dict(at_centre, rated_load_N=np.nan)])
    np.testing.assert_allclose(w, np.array([1.0, math.exp(-1.0), 0.0]) / (1.0 + math.exp(-1.0)))
    assert unc.effective_sample_size(np.ones(8)) == 8.0
    assert unc.effective_sample_size([1.0, 0.0, 0.0]) == 1.0
    np.testing.assert_array_equal(unc.hard_cut([at_centre, dict(at_centre, speed_500N_mm_s=1.5)]), [1.0, 0.0])


def test_curve_points_read_the_rated_and_the_stall_load():
    loads = np.array([300.0, 400.0, 500.0, 600.0, 700.0, 800.0])
    speeds = np.array([3.0, 2.6, 2.2, 1.4, 0.5, 0.0])  # mm/s: power peaks at 500 N, stall between 700 and 800 N
    p = unc.curve_points(loads, speeds)
    assert p["speed_500N_mm_s"] == 2.2
    assert 400.0 < p["rated_load_N"] < 600.0
    assert p["stall_load_N"] == pytest.approx(700.0 + (0.5 - 0.01) * 100.0 / 0.5)
    moving = unc.curve_points(loads, speeds + 1.0)
    assert moving["stall_load_N"] == np.inf and moving["curve_top_load_N"] == 800.0


def test_weighted_percentiles_invert_the_weighted_distribution():
    rng = np.random.default_rng(1)
    x = rng.normal(size=37)
    q = (5.0, 50.0, 95.0)
    np.testing.assert_array_equal(unc.weighted_percentiles(x, np.ones(x.size), q),
                                  np.percentile(x, q, method="inverted_cdf"))
    # integer weights are repeated values; a value of negligible weight moves no percentile
    np.testing.assert_array_equal(unc.weighted_percentiles([1.0, 2.0, 3.0], [1, 2, 1], q),
                                  np.percentile([1.0, 2.0, 2.0, 3.0], q, method="inverted_cdf"))
    assert unc.weighted_percentiles([0.0, 5.0, 6.0], [1e-30, 1.0, 1.0], 10.0)[0] == 5.0
    w = rng.uniform(size=x.size)
    p5, p50, p95 = unc.weighted_percentiles(x, w, q)
    assert p5 <= p50 <= p95
    x[3] = np.nan  # left out, as is a zero weight
    w[4] = 0.0
    keep = np.isfinite(x) & (w > 0)
    np.testing.assert_allclose(unc.weighted_percentiles(x, w, q), unc.weighted_percentiles(x[keep], w[keep], q))


def test_the_smooth_quantile_is_harrell_davis_and_its_derivative_the_weights():
    from scipy.stats import beta

    rng = np.random.default_rng(3)
    x = rng.gamma(2.0, size=12)
    n, q = x.size, 0.1
    order = np.argsort(x)
    edges = np.arange(n + 1) / n
    hd = np.diff(beta.cdf(edges, (n + 1) * q, (n + 1) * (1 - q))) @ x[order]  # Harrell & Davis (1982)
    value, grad = rb.statistic(x, np.ones(n), q, "quantile")
    assert value == pytest.approx(hd, rel=1e-12) and grad.sum() == pytest.approx(1.0)
    w = rng.uniform(0.2, 1.0, size=n)
    for kind in rb.STATISTICS:
        value, grad = rb.statistic(x, w, q, kind)
        h = 1e-6
        for i in range(n):
            up, down = x.copy(), x.copy()
            up[i] += h
            down[i] -= h
            fd = (rb.statistic(up, w, q, kind)[0] - rb.statistic(down, w, q, kind)[0]) / (2 * h)
            assert grad[i] == pytest.approx(fd, rel=1e-5, abs=1e-9), (kind, i)
    # mean - z sigma of two equal halves: mean 1, sigma 1
    value, _ = rb.statistic(np.array([0.0, 2.0]), np.ones(2), 0.1, "mean_sigma")
    assert value == pytest.approx(1.0 - 1.2815515655446004)


# --- what a ranking says, on hand-made numbers ----------------------------------------------------------

def _evaluation(pd, units=None, points=None):
    pd = np.asarray(pd, float)
    n_c, n_m = pd.shape
    labels = ["prototype"] + [f"d{i}" for i in range(1, n_c)]
    cands = tuple(rb.Candidate.of(lab) for lab in labels)
    units = np.linspace(0.0, 1.0, n_m, endpoint=False)[:, None] if units is None else np.asarray(units, float)
    ens = rb.Ensemble(tuple(PROTOTYPE for _ in range(n_m)), units, tuple(f"p{j}" for j in range(units.shape[1])))
    good = {"speed_500N_mm_s": 2.2, "rated_load_N": 500.0, "stall_load_N": 750.0, "curve_top_load_N": 1000.0}
    pts = tuple(good for _ in range(n_m)) if points is None else tuple(points)
    return rb.Evaluation(cands, 500.0, pd[:, 0].copy(), pd, np.full(pd.shape, 150.0), np.zeros(pd.shape, int), pts,
                         ens, {}, pd, pd[:, 0], np.ones(n_c))


def test_a_ranking_by_hand():
    pd = [[1.0, 1.0, 1.0, 1.0],   # the prototype
          [3.0, 2.0, 0.5, 2.0],   # best twice, one bad model
          [2.0, 2.0, 1.5, 1.5],   # never below 1.5: robust
          [np.nan, 1.0, 1.0, 1.0]]  # an unusable run counts 0
    ev = _evaluation(pd)
    rows = {r["label"]: r for r in rb.summarise(ev, "none")}
    assert sum(r["p_best"] for r in rows.values()) == pytest.approx(1.0)
    # d1 best in models 0 and 3; in model 1 d1 and d2 tie (a half each); d2 best in model 2
    assert rows["d1"]["p_best"] == pytest.approx(2.5 / 4) and rows["d2"]["p_best"] == pytest.approx(1.5 / 4)
    assert rows["d1"]["p_beats_prototype"] == pytest.approx(0.75) and rows["d3"]["p_beats_prototype"] == 0.0
    assert rows["d2"]["robust_rank"] == 1 and rows["d1"]["nominal_rank"] == 1
    assert rows["d3"]["usable_share"] == pytest.approx(0.75)
    for r in rows.values():
        assert r["power_density_p5_W_per_kg"] <= r["power_density_p50_W_per_kg"] <= r["power_density_p95_W_per_kg"]
    pr = {(p["first"], p["second"]): p for p in rb.pairs(ev, "none")}
    assert pr[("d1", "d2")]["p_first_beats_second"] == pytest.approx(0.5) and pr[("d1", "d2")]["p_tie"] == 0.25
    # weights: a model that does not reproduce the measurements drops out of the likelihood and the cut
    bad = {"speed_500N_mm_s": 0.1, "rated_load_N": 300.0, "stall_load_N": 400.0, "curve_top_load_N": 1000.0}
    good = ev.points[0]
    ev2 = _evaluation(pd, points=[good, good, bad, good])
    rows2 = {r["label"]: r for r in rb.summarise(ev2, "likelihood")}
    assert rows2["d1"]["p_best"] == pytest.approx(2.5 / 3, rel=1e-6)
    table = rb.conditioning_table(ev2)
    assert {r["conditioning"] for r in table} == set(unc.CONDITIONINGS)
    assert {r["effective_sample_size"] for r in table if r["conditioning"] == "hard_cut"} == {3.0}


def test_the_attribution_finds_the_parameter_that_decides():
    n = 64
    u = np.random.default_rng(0).uniform(size=(n, 3))
    winner = u[:, 1] >= np.median(u[:, 1])  # parameter p1 decides whether d1 or d2 is best
    pd = np.stack([np.ones(n), np.where(winner, 3.0, 2.0), np.where(winner, 2.0, 3.0)])
    rows = rb.attribution(_evaluation(pd, units=u), "none", draws=400)
    assert rows[0]["parameter"] == "p1" and rows[0]["score"] == pytest.approx(1.0) and rows[0]["decides"]
    assert {rows[0]["best_low"], rows[0]["best_high"]} == {"d1", "d2"}
    assert not any(r["decides"] for r in rows[1:]) and all(r["score"] < 0.5 for r in rows[1:])


def test_the_attribution_can_find_a_deciding_parameter_among_many():
    # the random halves must be enough to resolve the corrected threshold 0.05 / k: with 55 drawn
    # parameters, 1000 halves could give no p-value below 1 / 1001, above 0.05 / 55
    n, k = 256, 55
    u = np.random.default_rng(1).uniform(size=(n, k))
    winner = u[:, 7] >= np.median(u[:, 7])
    pd = np.stack([np.ones(n), np.where(winner, 3.0, 2.0), np.where(winner, 2.0, 3.0)])
    rows = rb.attribution(_evaluation(pd, units=u), "none")
    assert rows[0]["parameter"] == "p7" and rows[0]["decides"] and rows[0]["p_value"] < 0.05 / k
    assert sum(r["decides"] for r in rows) == 1


def test_read_candidates_takes_the_best_buildable_designs_of_a_grid_and_any_design_list(tmp_path):
    grid = tmp_path / "grid.csv"
    rows = ["stack_length,tube_material,load_N,power_density_W_per_kg,status",
            "1.2,2A12,500,3.0,ok", "1.4,45_steel,500,4.0,not_steady", "1.1,45_steel,500,2.0,ok",
            "0.8,45_steel,500,1.0,ok", "1.3,45_steel,300,9.0,ok"]
    grid.write_text("\n".join(rows) + "\n")
    cands, _ = rb.read_candidates(grid, load_N=500.0, top=2)
    assert [c.label for c in cands] == ["grid 1", "grid 2"]
    assert cands[0].factor_dict == {"stack_length": 1.2} and cands[0].material == "2A12"
    assert cands[1].factor_dict == {"stack_length": 1.1} and cands[1].material is None
    with pytest.raises(ValueError, match="no design at 700 N"):
        rb.read_candidates(grid, load_N=700.0)
    listed = tmp_path / "designs.csv"
    listed.write_text("label,thread_lead,nut_diameter\nA,1.2,1.0\nB,0.9,1.1\n")
    cands, _ = rb.read_candidates(listed, load_N=500.0)
    assert [c.label for c in cands] == ["A", "B"] and cands[1].factor_dict == {"thread_lead": 0.9, "nut_diameter": 1.1}
    listed.write_text("thread_lead\n1.2\n9.0\n")
    with pytest.raises(ValueError, match="column thread_lead, row 2.*outside the factor's model range"):
        rb.read_candidates(listed, load_N=500.0)
    listed.write_text("tube_material\nwood\n")
    with pytest.raises(ValueError, match="not a known material"):
        rb.read_candidates(listed, load_N=500.0)


# --- tiny runs ------------------------------------------------------------------------------------------

def test_evaluate_runs_designs_times_models_as_the_engine_does():
    """One batched run: each candidate in the nominal model and in every drawn one equals the engine's
    own peak search of that design (the batcher's runs are their own), and the measured points come
    from the prototype's curve in each model."""
    from jaxworm.engine.peak import peak_over_frequency
    from jaxworm.studies.sweeps.sweep import DEFAULT_BATCH

    ens = rb.Ensemble.draw(2, seed=1, placements=True)
    cands = [rb.PROTOTYPE_CANDIDATE, rb.Candidate.of("longer", {"stack_length": 1.2}, "2A12")]
    ev = rb.evaluate(cands, 500.0, ens, config=TINY, grid_Hz=GRID, refine_points=0, condition_loads_N=COND)
    assert ev.power_density.shape == (2, 2) and ev.nominal.shape == (2,)
    import jax

    designs = [c.design(m) for c in cands for m in (PROTOTYPE, *ens.models)]
    batch = jax.tree_util.tree_map(lambda *xs: np.asarray(xs, float), *designs)
    ref = peak_over_frequency(batch, 1.0, np.full(len(designs), 500.0), GRID, TINY, refine_points=0,
                              batch=DEFAULT_BATCH)
    pd = np.where(np.isfinite(ref["speed_m_per_s"]), ref["power_density_W_per_kg"], np.nan).reshape(2, 3)
    np.testing.assert_array_equal(ev.nominal, pd[:, 0])
    np.testing.assert_array_equal(ev.power_density, pd[:, 1:])
    assert all(set(unc.MEASURED_POINTS) <= set(p) for p in ev.points)
    assert ev.info["simulated_steps"] > 0


def test_the_robust_objectives_gradient_is_its_central_difference():
    """The statistic's gradient assembled from every model's differences (one batch) against the central
    difference of the statistic itself, each side's models run anew by plain runs at the same frequencies."""
    from jaxworm.studies.design import gradients as grd
    from jaxworm.studies.design import optimize as opt

    ens = rb.Ensemble.draw(4, seed=0, placements=True)
    weights = np.array([0.4, 0.3, 0.2, 0.1])
    p = opt.Problem.make({"housing_thickness": (0.5, 2.0), "stack_length": (0.6, 1.8)}, load_N=400.0,
                         config=TINY, settle_taus=0.0)
    x = np.array([0.9, 1.15])
    f = np.array([110.0, 130.0, 120.0, 140.0])
    h = 1e-2
    # the smooth quantile's weights depend on the models' order alone, which the steps keep: the two agree
    # to rounding; mean - z sigma is not linear in the values, so its difference carries an O(h^2) term
    tolerance = {"quantile": 1e-9, "mean_sigma": 1e-3}
    bases = rb.model_bases(ens.models)
    fmap = grd.FactorMap(p.names, p.envelope)
    cap = grd.step_bounds(grd.designs_at(bases, np.c_[np.tile(x, (4, 1)), f], to_design=fmap), np.ones(4), TINY)

    def pd_at(xx, ff):  # every model's run by plain runs, each at the step its centre run takes
        res = grd.plain_values(bases, np.c_[np.tile(xx, (4, 1)), ff], 1.0, 400.0, to_design=fmap, config=TINY,
                               dt_cap_s=cap * f / ff)
        return res["power_density_W_per_kg"]

    runs = {"centre": pd_at(x, f)}
    for j in range(2):
        e = np.zeros(2)
        e[j] = h * x[j]
        runs[j] = (pd_at(x + e, f), pd_at(x - e, f), 2 * e[j])
    e = np.zeros(4)
    e[1] = h * f[1]
    runs["f"] = (pd_at(x, f + e), pd_at(x, f - e), 2 * e[1])
    for kind in rb.STATISTICS:
        value, g_x, g_f, r = rb.robust_gradient(p, ens.models, weights, x, f, quantile=0.25, kind=kind, rel_step=h)
        assert np.all(np.isfinite(r["power_density_W_per_kg"]))

        def stat(pd, kind=kind):
            return rb.statistic(pd, weights, 0.25, kind)[0]

        assert stat(runs["centre"]) == pytest.approx(value, rel=1e-12)
        for j in range(2):
            up, down, width = runs[j]
            assert g_x[j] == pytest.approx((stat(up) - stat(down)) / width, rel=tolerance[kind], abs=1e-9), (kind, j)
        up, down, width = runs["f"]
        assert g_f[1] == pytest.approx((stat(up) - stat(down)) / width, rel=tolerance[kind], abs=1e-9), kind


def test_robust_command_writes_its_tables(tmp_path, capsys):
    from jaxworm.cli import main

    grid = tmp_path / "grid.csv"
    grid.write_text("stack_length,tube_material,load_N,power_density_W_per_kg,status\n"
                    "1.2,2A12,500,3.0,ok\n1.1,45_steel,500,2.0,ok\n0.9,45_steel,500,1.0,ok\n")
    out = tmp_path / "rob"
    argv = ["robust", str(grid), "--load", "500", "--top", "2", "--samples", "2", "--frequencies", "100,200",
            "--refine", "0", "--measure-periods", "2", "--accel-periods", "0", "--workers", "1", "--out", str(out)]
    assert main([*argv[:7], "3", *argv[8:]]) == 2  # not a power of two
    assert main(argv) == 0
    printed = capsys.readouterr().out
    assert "one batched run" in printed and "simulated steps" in printed and "wall time" in printed
    with open(out / "robust.csv") as fh:
        rows = list(csv.DictReader(fh))
    assert [r["label"] for r in rows] == ["grid 1", "grid 2", "prototype"]
    assert set(rb.ROBUST_COLUMNS) <= set(rows[0]) and set(fct.CONTINUOUS_FACTORS) <= set(rows[0])
    for r in rows:
        assert float(r["power_density_p5_W_per_kg"]) <= float(r["power_density_p50_W_per_kg"]) <= float(
            r["power_density_p95_W_per_kg"])
    assert sum(float(r["p_best"]) for r in rows) == pytest.approx(1.0)
    with open(out / "pairs.csv") as fh:
        assert len(list(csv.DictReader(fh))) == 3
    for name in ("attribution.csv", "conditioning.csv", "models.csv", "runs.csv", "statistics.csv", "robust.png",
                 "summary.json", "manifest.json"):
        assert (out / name).is_file(), name
    summary = json.loads((out / "summary.json").read_text())
    assert summary["samples"] == 2 and set(summary["effective_sample_size"]) == set(unc.CONDITIONINGS)
    assert not (out / ".chunks").exists()


def test_design_to_a_requirement_reaches_the_speed_in_a_plain_run(tmp_path):
    from jaxworm.engine.peak import peak_over_frequency
    from jaxworm.studies.analyses import requirement as rq
    from jaxworm.studies.design import optimize as opt

    p = opt.Problem.make({"housing_thickness": (0.5, 2.0), "stack_length": (0.8, 1.6)}, load_N=500.0, config=TINY,
                         settle_taus=0.0)
    req = rq.Requirement(1.0)
    res = rq.design(p, req, materials=["2A12"], iterations=3, screen_runs=8, grid_Hz=GRID)
    d = res["design"]
    assert d is not None, res["why"]
    assert d["buildable"] and not fct.check_design(d["factors"], d["material"], load_N=500.0)
    assert d["mass_kg"] < float(rq.measure(PROTOTYPE, ["stack_length"], [1.0])[0])  # lighter than the prototype
    design = fct.apply_factors(PROTOTYPE, d["factors"], d["material"])
    import jax

    one = jax.tree_util.tree_map(lambda x: np.asarray([x], float), design)
    run = peak_over_frequency(one, 1.0, [500.0], GRID, TINY)
    assert 1e3 * float(run["speed_m_per_s"][0]) >= req.speed_mm_s
    # an impossible requirement says why
    res = rq.design(p, rq.Requirement(50.0), materials=["2A12"], iterations=2, screen_runs=4, grid_Hz=GRID)
    assert res["design"] is None and "reach" in res["why"]


def test_the_robust_optimum_is_verified_beside_the_nominal_one_on_the_same_models():
    """The robust optimum's verified quantile is at least the nominal optimum's on the same models: the
    search starts from the nominal optimum, and the verified best of its iterates and its start is kept."""
    from jaxworm.studies.design import optimize as opt

    ens = rb.Ensemble.draw(2, seed=0, placements=True)
    p = opt.Problem.make({"housing_thickness": (0.5, 2.0), "stack_length": (0.6, 1.8)}, load_N=500.0, config=TINY,
                         settle_taus=0.0)
    nominal = rb.Candidate.of("nominal", {"housing_thickness": 0.8, "stack_length": 1.2}, "2A12")
    res = rb.robust_optimum(p, ens, nominal, quantile=0.25, conditioning="none", iterations=2, verify_config=TINY,
                            grid_Hz=GRID, refine_points=0)
    proto, nom, robust = res["rows"]
    assert [r["label"] for r in res["rows"]] == ["prototype", "nominal optimum", "robust optimum"]
    assert robust["power_density_quantile_W_per_kg"] >= nom["power_density_quantile_W_per_kg"]
    assert res["optimum"]["material"] == "2A12" and set(res["optimum"]["factors"]) == set(p.names)
    for r in res["rows"]:
        assert r["power_density_p5_W_per_kg"] <= r["power_density_p50_W_per_kg"] <= r["power_density_p95_W_per_kg"]
    assert len(res["search"]["path"]) == 2 and res["info"]["simulated_steps"] > 0
    # what jaxworm robust reads back as an optimum
    assert rb.candidate_from_optimum({"optimum": res["optimum"]}).factor_dict == {
        k: v for k, v in res["optimum"]["factors"].items() if v != 1.0}


def _slippery_model():
    """The prototype with a lower thread friction (a drawn model's): a lead factor the prototype's
    thread locks with (1.55) does not lock in it."""
    import dataclasses

    return dataclasses.replace(PROTOTYPE, thread_friction=0.06)


def test_scenario_margins_are_each_limits_smallest_over_the_models():
    from jaxworm.physics import limits
    from jaxworm.studies.design import optimize as opt

    models = [*rb.Ensemble.draw(4, seed=0, placements=True).models, _slippery_model()]
    p = opt.Problem.make({"thread_lead": (0.6, 1.6), "stack_diameter": (0.9, 1.3)}, load_N=500.0, config=TINY,
                         settle_taus=0.0)
    x = np.array([1.55, 1.1])
    val, jac = opt.scenario_margins(rb.model_bases(models), p, x)
    each = [opt.limit_margins(m, p, x) for m in models]
    vals = np.stack([e[0] for e in each])
    np.testing.assert_allclose(val, vals.min(axis=0), rtol=1e-12)
    worst = vals.argmin(axis=0)
    np.testing.assert_allclose(jac, np.stack([each[w][1][j] for j, w in enumerate(worst)]), rtol=1e-12, atol=1e-15)
    lock = limits.NAMES.index("self_locking")
    assert opt.limit_margins(PROTOTYPE, p, x)[0][lock] > 0 > val[lock] and worst[lock] == len(models) - 1


def test_a_robust_search_takes_the_limits_in_every_drawn_model():
    """A start that the nominal model can build but a drawn one cannot is moved inside the limits of
    both before the search runs; a start inside them is kept."""
    from jaxworm.physics import limits
    from jaxworm.studies.design import optimize as opt

    p = opt.Problem.make({"thread_lead": (0.6, 1.6), "stack_length": (0.6, 1.8)}, load_N=500.0, config=TINY,
                         settle_taus=0.0)
    objective = rb.power_density_objective(np.ones(2))
    lock = limits.NAMES.index("self_locking")
    x = np.array([1.55, 1.0])
    assert opt.limit_margins(_slippery_model(), p, x)[0][lock] < 0 < opt.limit_margins(PROTOTYPE, p, x)[0][lock]
    res = rb.search(p, [PROTOTYPE, _slippery_model()], objective, {"thread_lead": 1.55}, iterations=1, rescan=False,
                    grid_Hz=GRID)
    start = res["start"]
    assert start["moved"] and start["given"] == {"thread_lead": 1.55, "stack_length": 1.0}
    x_start = np.array([start["thread_lead"], start["stack_length"]])
    margin = opt.limit_margins(_slippery_model(), p, x_start)[0][lock]
    assert margin == pytest.approx(rb.START_MARGIN, abs=1e-6)  # the nearest design: on the margin, not past it
    assert start["stack_length"] == pytest.approx(1.0, abs=1e-6)  # the lead alone decides the locking
    assert res["path"][0]["min_margin"] > 0 and res["path"][0]["feasible"]
    # the same start is kept where every model locks the thread
    res = rb.search(p, [PROTOTYPE, PROTOTYPE], objective, {"thread_lead": 1.55}, iterations=1, rescan=False,
                    grid_Hz=GRID)
    assert not res["start"]["moved"] and res["start"]["thread_lead"] == 1.55


def test_within_limits_is_the_nearest_design_that_keeps_them():
    # one limit, the unit disc's outside: 1 - |x|^2 >= margin
    def margins(x):
        return np.array([1.0 - x @ x]), -2.0 * x[None, :]

    lo, hi = np.full(2, -2.0), np.full(2, 2.0)
    x = rb.within_limits(margins, np.array([0.9, 0.6]), lo, hi, margin=0.1)
    np.testing.assert_allclose(x, np.array([0.9, 0.6]) * np.sqrt(0.9) / np.hypot(0.9, 0.6), rtol=1e-6)
    np.testing.assert_array_equal(rb.within_limits(margins, np.array([0.1, 0.2]), lo, hi, margin=0.1), [0.1, 0.2])
    # a limit no design in the box keeps: the start as given
    np.testing.assert_array_equal(rb.within_limits(lambda x: (np.array([-1.0 - x @ x]), -2.0 * x[None, :]),
                                                   np.array([0.3, 0.3]), lo, hi), [0.3, 0.3])


def test_a_robust_search_keeps_its_iterates_inside_the_limits():
    """Steps that an objective pulls past a drawn model's limit are projected back inside it."""
    from jaxworm.studies.design import optimize as opt

    p = opt.Problem.make({"thread_lead": (0.6, 1.6), "stack_length": (0.6, 1.8)}, load_N=500.0, config=TINY,
                         settle_taus=0.0)

    def longer_lead(r, x):  # rises with the lead, whatever the runs say
        return float(x[0]), np.array([1.0, 0.0]), np.zeros(2), [], {}

    res = rb.search(p, [PROTOTYPE, _slippery_model()], rb.Objective(longer_lead), {"thread_lead": 1.3},
                    iterations=4, rescan=False, grid_Hz=GRID, learning_rate=0.5)
    leads = [row["thread_lead"] for row in res["path"]]
    assert leads[-1] > leads[0]  # the objective moved it up to the limit ...
    assert all(row["min_margin"] > 0 and row["feasible"] for row in res["path"])  # ... and no further
