"""Gradients of the number jaxworm reports: differences of the steady runs, their centre the reported run.

Short steady starts (a few accelerated periods) keep the mechanics tests fast; the check of the default
derivative against central differences of the peak itself, as ``performance --set`` gives it, runs the
default settings with the runs converged 5x tighter, at one load
(``test_the_gradient_is_the_slope_of_the_reported_peak``);
the fuller check is ``scripts/check_gradients.py`` (results/gradients/check.md).
"""

import csv

import jax
import numpy as np
import pytest

import jaxworm
from jaxworm.engine import batch, timestep
from jaxworm.engine.peak import peak_over_frequency
from jaxworm.engine.plans import RunConfig
from jaxworm.studies.design import gradients as grd

#: Short steady starts: the mechanics of the differences, not converged speeds.
CFG = RunConfig(n_measure=2, accel_periods=4, settle_periods=1, steady_tol=0.5)


@pytest.fixture(scope="module")
def fd_two_loads():
    """The derivative at the prototype, 500 and 700 N."""
    return grd.factor_gradients([500.0, 700.0], [140.0, 100.0], config=CFG)


def test_the_centre_is_the_run_the_batcher_makes_of_the_point(fd_two_loads):
    r = fd_two_loads
    assert r["d_power_density"].shape == (2, 9) and r["names"][-1] == "frequency_Hz"
    assert np.all(np.isfinite(r["d_power_density"])) and np.all(r["d_ok"])
    ev = batch.run_points(batch.broadcast_design(jaxworm.PROTOTYPE, 2), [1.0, 1.0], [500.0, 700.0], [140.0, 100.0],
                          CFG)
    # the same run, in the same number of lanes: bit for bit
    np.testing.assert_array_equal(r["speed_m_per_s"], ev["speed_m_per_s"])
    np.testing.assert_array_equal(r["dt_s"], ev["dt_s"])
    pd = r["load_N"] * r["speed_m_per_s"] / r["mass_kg"]
    np.testing.assert_allclose(r["power_density_W_per_kg"], pd, rtol=1e-12)


def test_every_run_of_a_point_keeps_its_steps_per_period():
    # the frequency rows scale the centre's step bound so that N = ceil(1 / (f dt)) stays; the factor
    # rows take the centre's bound itself (a thicker stack would otherwise take a smaller step)
    theta = np.array([[1.0] * 8 + [140.0]])
    base = grd.base_batch(None, 1)
    bound = grd.step_bounds(grd.designs_at(base, theta, to_design=grd.FactorMap()), [1.0], CFG)[0]
    n = timestep.steps_per_period(140.0, bound)
    for f2 in (140.0 * (1 + 1e-2), 140.0 * (1 - 1e-2)):
        assert timestep.steps_per_period(f2, bound) != n  # a plain difference would change N...
        assert timestep.steps_per_period(f2, bound * 140.0 / f2) == n  # ...the scaled bound keeps it
    rows = np.array([[1.0] * 6 + [1.01, 1.0, 140.0], [1.0] * 8 + [141.4]])
    res = grd.plain_values(grd.base_batch(None, 2), rows, 1.0, [500.0, 500.0], to_design=grd.FactorMap(),
                           config=CFG, dt_cap_s=[bound, bound * 140.0 / 141.4])
    np.testing.assert_array_equal(np.round(1.0 / (rows[:, -1] * res["dt_s"])), [n, n])


@pytest.mark.parametrize("h", [0.1, 0.12])
def test_a_large_difference_step_stays_within_every_runs_own_limit(h):
    # at a 10 or 12 % step the lower frequency's scaled bound, 0.9 / 0.9 or 0.9 / 0.88 of the centre's
    # critical step (the first equal to it up to rounding), and a
    # side design with a smaller critical step than the centre's bound would pass their own limits: the
    # point then takes more steps per period, the same for every one of its runs
    theta = np.array([[1.0] * 8 + [150.8]])
    base = grd.base_batch(None, 1)
    r = grd.central_differences(base, theta, 1.0, [500.0], to_design=grd.FactorMap(), rel_step=h, config=CFG)
    assert np.all(np.isfinite(r["d_power_density"]))
    rows = [theta[0].copy()]
    for j in range(9):
        for sgn in (1.0, -1.0):
            t = theta[0].copy()
            t[j] *= 1.0 + sgn * h
            rows.append(t)
    rows = np.array(rows)
    crit = batch.critical_time_steps(grd.designs_at(grd.base_batch(None, len(rows)), rows,
                                                    to_design=grd.FactorMap()), np.ones(len(rows)))
    n = timestep.steps_per_period(150.8, r["dt_s"][0])
    dt = 1.0 / (rows[:, -1] * n)  # every run's step at the point's steps per period
    assert np.all(dt <= crit)
    centre_bound = grd.step_bounds(grd.designs_at(base, theta, to_design=grd.FactorMap()), [1.0], CFG)[0]
    assert n >= timestep.steps_per_period(150.8, centre_bound)


def test_the_derivative_agrees_with_a_smaller_step():
    # differences of relative step 1e-2 against 5e-3 on the dominant components, converged runs at 500 N:
    # they differ by the speed's curvature, O(h^2) (the stator factor scales the motor torque as Du^5.6: its
    # slope is the most curved, 13 % apart here), and by the steady runs' own convergence error over 2 h
    cfg = RunConfig()
    r = grd.factor_gradients([500.0], [150.0], config=cfg)
    fine = grd.central_differences(grd.base_batch(None, 1), r["theta"], 1.0, r["load_N"], to_design=grd.FactorMap(),
                                   rel_step=5e-3, config=cfg)
    a, b = r["d_power_density"][:, :-1], fine["d_power_density"][:, :-1]
    scale = np.max(np.abs(b), axis=1, keepdims=True)
    big = np.abs(b) > 0.2 * scale
    assert big.sum() >= 4, b
    assert np.all(np.abs(a - b)[big] <= 0.2 * np.abs(b)[big]), (a, b)
    assert np.all(np.sign(a[big]) == np.sign(b[big]))


def test_mass_derivative_is_exact():
    # mass is linear in the miscellaneous mass and smooth in the rest: differences are exact
    r = grd.field_gradients(None, [500.0], [140.0], fields=("misc_mass_kg", "tube_density_kg_per_m3"), config=CFG)
    assert r["d_mass"][0, 0] == pytest.approx(1.0, rel=1e-9)
    from jaxworm.physics import geometry

    d = jaxworm.PROTOTYPE
    exact = jax.grad(lambda rho: geometry.total_mass_kg(d.replace(tube_density_kg_per_m3=rho)))(
        d.tube_density_kg_per_m3)
    assert r["d_mass"][0, 1] == pytest.approx(float(exact), rel=1e-7)


def test_the_peak_gradient_is_taken_at_the_reported_peak():
    grid = (103.0, 147.0, 210.0)
    r = grd.peak_gradients([500.0], config=CFG, frequencies_Hz=grid)
    one = batch.broadcast_design(jaxworm.PROTOTYPE, 1)
    peak = peak_over_frequency(one, 1.0, [500.0], grid, CFG, **grd.GRADIENT_SEARCH)
    assert r["theta"][0, -1] == peak["best_frequency_Hz"][0]
    # the centre run is the plain run at f* (performance's), the search's own run there started warm
    plain = batch.run_points(one, 1.0, [500.0], [peak["best_frequency_Hz"][0]], CFG)
    assert r["speed_m_per_s"][0] == plain["speed_m_per_s"][0]
    assert r["speed_m_per_s"][0] == pytest.approx(peak["speed_m_per_s"][0], rel=2e-3)


@pytest.mark.slow
def test_the_gradient_is_the_slope_of_the_reported_peak():
    """``grad --load 500`` against central differences of ``performance --set F=1+-h`` (the peak searched
    again at each design): within 5 % for every factor whose derivative exceeds 0.05 W/kg per unit."""
    # every peak is found to ~wind_tol of itself, and a difference divides that error by 2h = 0.02: the
    # runs are converged 5x tighter than the default's so that what is checked is the slope, not the noise
    cfg = RunConfig(wind_tol=2e-5)
    g = grd.peak_gradients([500.0], config=cfg)
    p = grd.peak_differences([500.0], config=cfg)
    d, ref = g["d_power_density"][0, :-1], p["d_power_density"][0]
    big = np.abs(ref) > 0.05
    assert big.sum() >= 4, ref
    assert np.all(np.abs(d - ref)[big] <= 0.05 * np.abs(ref)[big]), list(zip(p["names"], d, ref))


def test_bad_inputs():
    with pytest.raises(ValueError):
        grd.factor_gradients([500.0], [-1.0], config=CFG)
    with pytest.raises(ValueError):
        grd.FieldMap(("no_such_field",))
    with pytest.raises(ValueError):
        grd.factor_gradients([500.0], [140.0], {"no_such_factor": 1.0}, config=CFG)
    with pytest.raises(ValueError):
        grd.factor_gradients([500.0], [140.0], config=CFG, method="magic")


def test_grad_cli(tmp_path):
    from jaxworm.cli import main

    out = tmp_path / "g.csv"
    rc = main(["grad", "--load", "500", "--accel-periods", "4", "--measure-periods", "2", "--frequencies",
               "100,140,180", "--out", str(out)])
    assert rc == 0
    rows = list(csv.DictReader(open(out)))
    assert [r["factor"] for r in rows][-1] == "frequency_Hz" and len(rows) == 9
    assert set(rows[0]) == {"factor", "factor_value", "load_N", "power_density_W_per_kg", "d_power_density_d_factor",
                            "finite_difference", "rel_diff"}
    assert all(np.isfinite(float(r["d_power_density_d_factor"])) for r in rows)
    assert all(np.isfinite(float(r["finite_difference"])) for r in rows[:-1])  # the peak searched again
    from jaxworm.io.tables import read_metadata

    meta = read_metadata(out)  # its provenance beside it
    assert meta["settings"]["options"]["load"] == [500.0] and meta["budget"]["runs"] > 0 and meta["time_utc"]
    assert main(["grad", "--load", "500", "--set", "bogus=2", "--out", str(out)]) == 2


def test_a_load_without_a_peak_is_named(capsys, monkeypatch):
    """At a load no frequency survives there is no peak to differentiate: the error says which load and
    why, not that the frequencies or loads were out of range (fault injection: the peak search's runs at
    700 N are replaced by blown-up ones; no load inside the model's range blows the prototype up)."""
    from jaxworm.cli import main
    from jaxworm.engine.observables import STATUS

    real = grd.peak_over_frequency

    def blown_at_700(designs, push, loads, *args, **kwargs):
        res = dict(real(designs, push, loads, *args, **kwargs))
        bad = np.asarray(loads, float) == 700.0
        res["best_frequency_Hz"] = np.where(bad, np.nan, res["best_frequency_Hz"])
        res["status"] = np.where(bad, STATUS["nan"], res["status"])
        return res

    monkeypatch.setattr(grd, "peak_over_frequency", blown_at_700)
    rc = main(["grad", "--load", "500,700", "--accel-periods", "4", "--measure-periods", "2", "--frequencies", "100",
               "--out", "unused.csv"])
    err = capsys.readouterr().err
    assert rc == 2 and "700 N (nan)" in err and "gave a usable run" in err and "finite" not in err


def test_material_is_applied_to_every_point():
    r = grd.factor_gradients([700.0], [100.0], material="2A12", config=CFG)
    assert np.all(np.isfinite(r["d_power_density"]))
    assert r["mass_kg"][0] < float(jaxworm.PROTOTYPE.misc_mass_kg) + 0.82  # the aluminium tube is lighter


def test_a_difference_whose_one_side_is_outside_the_model_is_taken_from_the_other():
    # the free speed 0.5 % above the fixed 86 r/min rated speed: its run at -1 % is a motor curve that
    # does not fall (outside the model, never run), so the derivative is the forward difference of the
    # centre and the +1 % run, and flagged as no clean central difference
    fmap = grd.FieldMap(("husm_free_speed_rpm",))
    base = grd.base_batch(None, 1)
    theta = np.array([[86.43, 140.0]])
    r = grd.central_differences(base, theta, 1.0, [300.0], to_design=fmap, config=CFG, columns=[0])
    bound = grd.step_bounds(grd.designs_at(base, theta, to_design=fmap), [1.0], CFG)
    step = 0.01 * 86.43
    rows = np.array([[86.43, 140.0], [86.43 + step, 140.0]])
    plain = grd.plain_values(grd.base_batch(None, 2), rows, 1.0, [300.0, 300.0], to_design=fmap, config=CFG,
                             dt_cap_s=np.repeat(bound, 2))
    forward = (plain["speed_m_per_s"][1] - plain["speed_m_per_s"][0]) / step
    assert np.isfinite(r["d_speed"][0, 0]) and r["d_speed"][0, 0] == pytest.approx(forward, rel=1e-12)
    assert not r["d_ok"][0, 0]
