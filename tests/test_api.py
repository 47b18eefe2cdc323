"""The notebook entry points of jaxworm.api: frozen results that agree with the library they call.

Short runs only: one run config (a steady start with at most 4 accelerated periods, speed over 2 periods,
a loose steadiness tolerance) serves every test, so the compiled kernels are shared.
"""

import dataclasses

import jax
import jax.numpy as jnp
import numpy as np
import pytest

import jaxworm
from jaxworm import api
from jaxworm.engine import batch, observables, peak
from jaxworm.engine.batch import broadcast_design
from jaxworm.engine.plans import RunConfig
from jaxworm.physics import factors as fct
from jaxworm.studies.design import gradients as grd
from jaxworm.studies.design import optimize as opt
from jaxworm.studies.sweeps import sweep as sw

CFG = RunConfig(settle_s=0.03, n_measure=2, accel_periods=4, steady_tol=0.2)
CONVERGED = RunConfig(n_measure=2, steady_tol=0.2)  # steady starts to convergence, a short window
GRID = (100.0, 150.0)


def _assert_frozen(result):
    field = dataclasses.fields(result)[0].name
    with pytest.raises(dataclasses.FrozenInstanceError):
        setattr(result, field, None)
    for f in dataclasses.fields(result):
        value = getattr(result, f.name)
        if isinstance(value, np.ndarray):
            assert not value.flags.writeable, f"{type(result).__name__}.{f.name} can be changed in place"


def _assert_statuses(names):
    names = np.ravel(np.asarray(names))
    assert names.size and all(isinstance(s, str) and s in jaxworm.STATUS_NAMES for s in names.tolist())


# --- the one status table -------------------------------------------------------------------------

def test_one_status_table_with_the_runs_codes_first_and_a_meaning_for_each():
    names = jaxworm.STATUS_NAMES
    assert names is observables.STATUS_NAMES and sw.STATUS_NAMES is names and sw.STATUS is observables.STATUS
    assert len(set(names)) == len(names)
    # the codes keep their values (new ones go last): a run's own statuses, then a design never
    # simulated, then a peak its cold check does not reproduce; only ok and not_steady are usable speeds
    assert names == ("ok", "not_steady", "clearance", "diverged", "nan", "step_too_large", "infeasible",
                     "start_dependent")
    assert tuple(jaxworm.STATUS_MEANINGS) == names
    assert all(isinstance(m, str) and len(m) > 10 for m in jaxworm.STATUS_MEANINGS.values())
    assert [observables.STATUS[n] for n in names] == list(range(len(names)))


def test_usable_statuses_are_the_same_on_host_and_in_a_trace():
    codes = np.array([-1, *range(len(observables.STATUS_NAMES))])
    want = np.array([c >= 0 and observables.STATUS_NAMES[c] in ("ok", "not_steady") for c in codes])
    assert observables.USABLE_STATUSES == ("ok", "not_steady")
    assert np.array_equal(observables.usable_status(codes), want)
    assert np.array_equal(np.asarray(jax.jit(observables.usable_status)(jnp.asarray(codes, jnp.int32))), want)


def test_the_exports_are_there():
    for name in api.__all__:
        assert getattr(jaxworm, name) is getattr(api, name)
        assert name in jaxworm.__all__
    for name in jaxworm.__all__:
        getattr(jaxworm, name)


# --- one point, a grid, the peak ------------------------------------------------------------------

def test_simulate_agrees_with_run_points():
    run = jaxworm.simulate(load_N=500.0, frequency_Hz=135.0, config=CFG)
    ref = batch.run_points(broadcast_design(jaxworm.PROTOTYPE, 1), [1.0], [500.0], [135.0], CFG)
    _assert_frozen(run)
    assert isinstance(run, jaxworm.Run) and run.status == observables.STATUS_NAMES[ref["status"][0]]
    _assert_statuses([run.status])
    for key, ref_key, scale in (("speed_mm_s", "speed_m_per_s", 1e3), ("power_W", "power_W", 1.0),
                                ("power_density_W_per_kg", "power_density_W_per_kg", 1.0),
                                ("mass_kg", "mass_kg", 1.0), ("steadiness", "steadiness", 1.0),
                                ("dt_s", "dt_s", 1.0)):
        assert getattr(run, key) == pytest.approx(scale * ref[ref_key][0], rel=1e-12, abs=0.0), key
    assert run.n_steps == ref["n_steps"][0] and isinstance(run.n_steps, int)
    assert run.speed_mm_s > 0.0 and run.direction == "push"


def test_a_design_given_as_settings_is_the_factors_on_the_prototype():
    settings = {"stack_length": 1.2, "tube_material": "TC4"}
    by_settings = jaxworm.simulate(settings, load_N=400.0, frequency_Hz=120.0, direction="pull", config=CFG)
    design = fct.apply_factors(jaxworm.PROTOTYPE, {"stack_length": 1.2}, "TC4")
    by_design = jaxworm.simulate(design, load_N=400.0, frequency_Hz=120.0, direction="pull", config=CFG)
    assert by_settings == by_design
    mass = float(jaxworm.derive(design, 0.0).total_mass_kg)
    assert by_settings.mass_kg == pytest.approx(mass, rel=1e-12)
    assert mass != pytest.approx(float(jaxworm.derive(jaxworm.PROTOTYPE, 0.0).total_mass_kg), rel=1e-3)


def test_evaluate_grid_is_every_load_by_every_frequency():
    loads, freqs = [300.0, 500.0], [100.0, 135.0, 170.0]
    grid = jaxworm.evaluate_grid(loads_N=loads, frequencies_Hz=freqs, config=CFG)
    _assert_frozen(grid)
    assert grid.speed_mm_s.shape == (2, 3) and grid.status.shape == (2, 3)
    _assert_statuses(grid.status)
    ll, ff = np.meshgrid(loads, freqs, indexing="ij")
    ref = batch.run_points(broadcast_design(jaxworm.PROTOTYPE, 6), np.ones(6), ll.ravel(), ff.ravel(), CFG)
    np.testing.assert_allclose(grid.speed_mm_s, 1e3 * ref["speed_m_per_s"].reshape(2, 3), rtol=1e-12)
    np.testing.assert_allclose(grid.power_density_W_per_kg, ref["power_density_W_per_kg"].reshape(2, 3), rtol=1e-12)
    assert grid.status.tolist() == np.reshape(observables.status_names(ref["status"]), (2, 3)).tolist()
    frame = grid.to_frame()
    assert len(frame) == 6 and list(frame["load_N"]) == [300.0] * 3 + [500.0] * 3
    assert list(frame["frequency_Hz"]) == freqs * 2
    np.testing.assert_allclose(frame["speed_mm_s"], grid.speed_mm_s.ravel(), rtol=0)
    # a point of the grid is the same run as alone
    one = jaxworm.simulate(load_N=500.0, frequency_Hz=135.0, config=CFG)
    assert grid.speed_mm_s[1, 1] == pytest.approx(one.speed_mm_s, rel=1e-12)


def test_peak_agrees_with_the_engines_peak_search():
    p = jaxworm.peak(loads_N=[300.0, 500.0], grid_Hz=GRID, config=CFG)
    ref = peak.peak_over_frequency(broadcast_design(jaxworm.PROTOTYPE, 2), np.ones(2), [300.0, 500.0], GRID, CFG)
    _assert_frozen(p)
    _assert_statuses(p.status)
    for key, ref_key, scale in (("best_frequency_Hz", "best_frequency_Hz", 1.0), ("speed_mm_s", "speed_m_per_s", 1e3),
                                ("power_W", "power_W", 1.0), ("power_density_W_per_kg", "power_density_W_per_kg", 1.0),
                                ("mass_kg", "mass_kg", 1.0)):
        np.testing.assert_allclose(getattr(p, key), scale * ref[ref_key], rtol=1e-12, err_msg=key)
    assert p.status.tolist() == observables.status_names(ref["status"])
    assert np.all((p.best_frequency_Hz >= min(GRID)) & (p.best_frequency_Hz <= max(GRID)))
    frame = p.to_frame()
    assert list(frame["load_N"]) == [300.0, 500.0] and list(frame["status"]) == p.status.tolist()


# --- the sweep, the gradient, the optimiser -------------------------------------------------------

def test_sweep_factor_agrees_with_run_sweep_and_names_infeasible_designs():
    values = [1.0, 3.0]  # a 3 x lead loses self-locking: not simulated
    s = jaxworm.sweep_factor("thread_lead", values, loads_N=[300.0, 500.0], grid_Hz=GRID, config=CFG)
    ref = sw.run_sweep(sw.one_factor_cases("thread_lead", values), [300.0, 500.0], "push", grid=GRID, config=CFG)
    _assert_frozen(s)
    _assert_statuses(s.status)
    assert s.speed_mm_s.shape == (2, 2)
    np.testing.assert_allclose(s.speed_mm_s.ravel(), 1e3 * ref.speed_m_per_s, rtol=1e-12)
    np.testing.assert_allclose(s.best_frequency_Hz.ravel(), ref.best_frequency_Hz, rtol=1e-12)
    np.testing.assert_allclose(s.power_density_W_per_kg.ravel(), ref.power_density_W_per_kg, rtol=1e-12)
    assert s.status[1].tolist() == ["infeasible", "infeasible"] and np.all(np.isnan(s.speed_mm_s[1]))
    assert "infeasible" not in s.status[0].tolist()
    # the table has the rows of jaxworm sweep's CSV
    frame = s.to_frame()
    rows = ref.rows()
    assert list(frame.columns[:len(sw.CSV_COLUMNS)]) == list(sw.CSV_COLUMNS) and len(frame) == len(rows)
    for got, want in zip(frame.to_dict("records"), rows, strict=True):
        for k, v in want.items():
            assert (got[k] == v) or (isinstance(v, float) and np.isnan(v) and np.isnan(got[k])), k


def test_sweep_factor_over_materials_holds_the_other_factors():
    s = jaxworm.sweep_factor("tube_material", ["2A12", "TC4"], loads_N=[500.0], fixed={"stack_length": 1.1},
                             grid_Hz=GRID, config=CFG)
    assert s.values.tolist() == ["2A12", "TC4"] and s.to_frame()["factor_value"].tolist() == ["2A12", "TC4"]
    want = [float(jaxworm.derive(fct.apply_factors(jaxworm.PROTOTYPE, {"stack_length": 1.1}, m), 1.0).total_mass_kg)
            for m in ("2A12", "TC4")]
    np.testing.assert_allclose(s.mass_kg[:, 0], want, rtol=1e-12)


def test_gradient_agrees_with_peak_gradients():
    settings = {"stack_length": 1.1}
    g = jaxworm.gradient(settings, load_N=500.0, grid_Hz=GRID, config=CFG)
    ref = grd.peak_gradients([500.0], {"stack_length": 1.1}, frequencies_Hz=np.array(GRID), config=CFG)
    _assert_frozen(g)
    _assert_statuses(g.status)
    assert g.factors == fct.CONTINUOUS_FACTORS and g.d_power_density.shape == (1, len(fct.CONTINUOUS_FACTORS))
    np.testing.assert_allclose(g.d_power_density, ref["d_power_density"][:, :-1], rtol=1e-12)
    np.testing.assert_allclose(g.d_power_density_d_frequency, ref["d_power_density"][:, -1], rtol=1e-12)
    np.testing.assert_allclose(g.best_frequency_Hz, ref["peak"]["best_frequency_Hz"], rtol=1e-12)
    assert g.factor_values[fct.CONTINUOUS_FACTORS.index("stack_length")] == pytest.approx(1.1)
    frame = g.to_frame()
    assert list(frame["factor"]) == list(fct.CONTINUOUS_FACTORS)
    np.testing.assert_allclose(frame["d_power_density_d_factor"], g.d_power_density[0], rtol=0)


def test_optimize_agrees_with_the_library_and_is_verified():
    # the optimiser counts only ``ok`` runs, which a steady start cut at four periods is not
    bounds = {"stack_diameter": (0.9, 1.3)}
    o = jaxworm.optimize(load_N=500.0, material="2A12", bounds=bounds, iterations=2, config=CONVERGED, settle_taus=0)
    problem = opt.Problem.make(bounds, load_N=500.0, material="2A12", config=CONVERGED, settle_taus=0)
    ref = opt.optimize(problem, iterations=2)
    _assert_frozen(o)
    _assert_statuses(o.path_status)
    assert o.factors == ("stack_diameter",) and o.path_factor_values.shape == (2, 1) and o.runs == ref["runs"]
    np.testing.assert_allclose(o.path_power_density_W_per_kg, [r["power_density_W_per_kg"] for r in ref["path"]],
                               rtol=1e-12)
    assert o.found and ref["best"] is not None  # the loose steady_tol makes the short runs ok
    assert o.power_density_W_per_kg == pytest.approx(ref["best"]["power_density_W_per_kg"], rel=1e-12)
    assert 0.9 <= o.factor_values[0] <= 1.3 and o.status == "ok"
    settings = o.settings()
    assert settings["tube_material"] == "2A12" and settings["stack_diameter"] == o.factor_values[0]
    check = jaxworm.peak(settings, loads_N=[500.0], config=CONVERGED)
    assert o.verified_power_density_W_per_kg == pytest.approx(check.power_density_W_per_kg[0], rel=1e-12)
    _assert_statuses([o.verified_status])
    assert len(o.to_frame()) == 2


# --- bad input ------------------------------------------------------------------------------------

BAD = [
    (lambda: jaxworm.simulate(load_N=500, frequency_Hz=135, direction="sideways"), "direction"),
    (lambda: jaxworm.simulate(load_N=-1, frequency_Hz=135), "load_N"),
    (lambda: jaxworm.simulate(load_N=500, frequency_Hz=0), "frequency_Hz"),
    (lambda: jaxworm.simulate({"stack_lenght": 1.2}, load_N=500, frequency_Hz=135), "stack_lenght"),
    (lambda: jaxworm.simulate({"stack_length": 0.0}, load_N=500, frequency_Hz=135), "design"),
    (lambda: jaxworm.simulate("prototype", load_N=500, frequency_Hz=135), "design"),
    (lambda: jaxworm.simulate(load_N=500, frequency_Hz=135, config={"n_measure": 2}), "config"),
    (lambda: jaxworm.evaluate_grid(loads_N=[500], frequencies_Hz=[100, 0]), "frequencies_Hz"),
    (lambda: jaxworm.evaluate_grid(loads_N=[-5, 500], frequencies_Hz=[100]), "loads_N"),
    (lambda: jaxworm.evaluate_grid(loads_N=[500], frequencies_Hz=[100], direction=1.0), "direction"),
    (lambda: jaxworm.evaluate_grid(loads_N=[], frequencies_Hz=[100]), "loads_N"),
    (lambda: jaxworm.peak(loads_N=[500], direction="sideways"), "direction"),
    (lambda: jaxworm.peak(loads_N=[-500]), "loads_N"),
    (lambda: jaxworm.peak(loads_N=[500], grid_Hz=[0.0, 100.0]), "grid_Hz"),
    (lambda: jaxworm.sweep_factor("no_such_factor", [1.0], loads_N=[500]), "factor"),
    (lambda: jaxworm.sweep_factor("stack_length", [1.0, 0.0], loads_N=[500]), "values"),
    (lambda: jaxworm.sweep_factor("tube_material", ["unobtainium"], loads_N=[500]), "values"),
    (lambda: jaxworm.sweep_factor("stack_length", [1.0], loads_N=[-1]), "loads_N"),
    (lambda: jaxworm.sweep_factor("stack_length", [1.0], loads_N=[500], direction="sideways"), "direction"),
    (lambda: jaxworm.sweep_factor("stack_length", [1.0], loads_N=[500], fixed={"bogus": 2.0}), "fixed"),
    (lambda: jaxworm.sweep_factor("stack_length", [1.0], loads_N=[500], grid_Hz=[100.0, 0.0]), "grid_Hz"),
    (lambda: jaxworm.gradient({"no_such_factor": 1.2}, load_N=500), "no_such_factor"),
    (lambda: jaxworm.gradient(load_N=-500), "load_N"),
    (lambda: jaxworm.gradient(load_N=500, direction="sideways"), "direction"),
    (lambda: jaxworm.gradient(load_N=500, grid_Hz=[0.0]), "grid_Hz"),
    (lambda: jaxworm.gradient(load_N=500, method="guess"), "method"),
    (lambda: jaxworm.optimize(load_N=-500), "load_N"),
    (lambda: jaxworm.optimize(load_N=0), "load_N"),
    (lambda: jaxworm.optimize(load_N=500, direction="sideways"), "direction"),
    (lambda: jaxworm.optimize(load_N=500, material="unobtainium"), "material"),
    (lambda: jaxworm.optimize(load_N=500, bounds={"no_such_factor": (0.5, 2.0)}), "no_such_factor"),
    (lambda: jaxworm.optimize(load_N=500, bounds={"stack_length": (1.2, 1.1)}), "stack_length"),
    (lambda: jaxworm.optimize(load_N=500, iterations=0), "iterations"),
    # a Design given whole is checked as factor settings are: finite fields, every physical limit
    (lambda: jaxworm.simulate(jaxworm.PROTOTYPE.replace(stack_length_m=-0.01), load_N=500, frequency_Hz=135),
     "stack length must be > 0"),
    (lambda: jaxworm.peak(jaxworm.PROTOTYPE.replace(stack_length_m=float("nan")), loads_N=[500]),
     "stack_length_m must be finite"),
    (lambda: jaxworm.evaluate_grid(jaxworm.PROTOTYPE.replace(thread_lead_m=0.01), loads_N=[500],
                                   frequencies_Hz=[100]), "self-locking"),
    # frequencies outside the model's range, and runs no notebook would wait for (a jitted run cannot be
    # interrupted: at 0.001 Hz one period is 6e8 steps)
    (lambda: jaxworm.simulate(load_N=500, frequency_Hz=1e9), "frequency_Hz"),
    (lambda: jaxworm.simulate(load_N=500, frequency_Hz=0.001), "max_run_steps"),
    (lambda: jaxworm.evaluate_grid(loads_N=[500], frequencies_Hz=[100, 0.001]), "max_run_steps"),
    (lambda: jaxworm.peak(loads_N=[500], grid_Hz=[0.001, 100]), "max_run_steps"),
    (lambda: jaxworm.peak(loads_N=[500], grid_Hz=[100, 1e9]), "grid_Hz"),
    (lambda: jaxworm.sweep_factor("stack_length", [1.0], loads_N=[500], grid_Hz=[100, 1e9]), "grid_Hz"),
    (lambda: jaxworm.sweep_factor("stack_length", [1.0], loads_N=[500], grid_Hz=[0.001, 100]), "max_run_steps"),
    (lambda: jaxworm.gradient(load_N=500, grid_Hz=[1e9]), "grid_Hz"),
    (lambda: jaxworm.gradient(load_N=500, grid_Hz=[0.001, 100]), "max_run_steps"),
]


@pytest.mark.parametrize("call,word", BAD, ids=[f"{i}-{w}" for i, (_, w) in enumerate(BAD)])
def test_bad_input_raises_value_error_naming_the_argument(call, word):
    with pytest.raises(ValueError, match=word):
        call()
