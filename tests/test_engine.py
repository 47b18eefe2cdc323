"""The engine: the steady start against long runs from rest, the slow-mode acceleration, honest status."""

import dataclasses

import jax
import jax.numpy as jnp
import numpy as np
import pytest

import jaxworm
from jaxworm.engine import batch as engine
from jaxworm.engine import loop, observables, peak, search, steady, timestep
from jaxworm.engine.plans import RunConfig
from jaxworm.studies.sweeps.sweep import Case, Settling, case_designs

STEADY = RunConfig(n_measure=4)
#: The reference: from rest, settled for 20 rotor-coupler time constants.
LONG = Settling(taus=20.0, max_s=10.0, flag_taus=3.0)


def _projective(change_of, w0, gamma0=2.0, gamma_max=50.0, periods=400, tol=1e-9):
    """Projective acceleration of a scalar map as the engine does it: the list of states visited."""
    w, prev, g, seen = w0, 0.0, gamma0, [w0]
    for _ in range(periods):
        ch = change_of(w)
        g = float(steady.acceleration_factor(jnp.asarray(ch), jnp.asarray(prev), jnp.asarray(g), gamma_max))
        w = w + g * ch
        prev = ch
        seen.append(w)
        if abs(g * ch) < tol:
            break
    return np.array(seen)


def test_acceleration_reaches_the_fixed_point_of_a_slow_relaxation_in_a_few_periods():
    # a first-order relaxation contracting by q = 0.98 per period needs ~1000 periods to close to 1e-9;
    # the accelerated map reaches the same fixed point, exactly, in a few dozen
    limit, q = 0.37, 0.98
    path = _projective(lambda w: (1.0 - q) * (limit - w), 1.5)
    assert path[-1] == pytest.approx(limit, abs=1e-8)
    assert len(path) < 60


def test_acceleration_follows_an_even_drift_and_stops_at_its_end():
    # a wind-up that falls at a constant rate until it meets its fixed point (a kink, as the motor's
    # rated speed gives): the factor grows while the drift lasts and falls back where it ends
    def change(w):
        return -0.003 if w > 0.44 else 0.5 * (0.435 - w)

    path = _projective(change, 1.2, gamma_max=30.0)
    assert path[-1] == pytest.approx(0.435, abs=1e-6)
    assert len(path) < 0.25 * (1.2 - 0.44) / 0.003  # far fewer periods than the drift's own ~250
    assert np.all(path > 0.435 - 0.1)  # no wild overshoot past the end of the drift


@pytest.mark.parametrize("change, previous, gamma, expected", [
    (0.5, 1.0, 2.0, 2.0),  # r = 0.5: 1 - q = 0.25, the factor for a contraction of 0.5 is 2
    (0.9, 1.0, 2.0, 3.0),  # r = 0.9: wants 10, grows by at most 1.5 per period
    (1.3, 1.0, 8.0, 1.0),  # speeding up: not a first-order relaxation, no acceleration
    (-0.5, 1.0, 4.0, 1.3333333333333333),  # overshoot: the factor falls
    (0.3, 0.0, 5.0, 5.0),  # no change before: kept
])
def test_acceleration_factor_follows_the_measured_ratio(change, previous, gamma, expected):
    got = steady.acceleration_factor(jnp.asarray(change), jnp.asarray(previous), jnp.asarray(gamma), 50.0)
    assert float(got) == pytest.approx(expected)


@pytest.fixture(scope="module")
def comparison():
    """A handful of designs and operating points: steady start beside a long run from rest."""
    cases = [Case.of({}), Case.of({"stack_length": 1.4}), Case.of({"coupler_wire_diameter": 1.3}),
             Case.of({"nut_diameter": 0.8})]
    loads = [500.0, 300.0, 700.0, 500.0]
    freqs = [135.0, 150.0, 90.0, 110.0]
    designs = case_designs(cases)
    w = np.ones(len(cases))
    steady = engine.run_points(designs, w, loads, freqs, STEADY, batch=8)
    rest = engine.run_points(designs, w, loads, freqs, dataclasses.replace(STEADY, start="rest", settle_s=0.0),
                             settling=LONG, batch=8)
    return steady, rest


def test_steady_start_agrees_with_a_long_run_from_rest(comparison):
    steady, rest = comparison
    assert np.all(rest["status"] == 0)
    ok = steady["status"] == 0
    assert ok.sum() >= 3
    np.testing.assert_allclose(steady["speed_m_per_s"][ok], rest["speed_m_per_s"][ok], rtol=3e-3)


def test_steady_start_costs_a_fraction_of_the_long_run(comparison):
    steady, rest = comparison
    assert np.all(steady["n_steps"] < 0.6 * rest["n_steps"])
    assert steady["n_steps"].sum() < 0.3 * rest["n_steps"].sum()


def test_a_point_that_drifts_for_hundreds_of_periods_is_found_or_flagged():
    # the prototype at 300 N / 103 Hz: its wind-ups fall at an even rate for ~250 periods (2.4 s, 30
    # rotor-coupler time constants) before they settle; an extrapolation of a first-order relaxation
    # stopped 5 % short and called it ok. The reference runs from rest for 60 time constants.
    d = case_designs([Case.of({})])
    steady = engine.run_points(d, [1.0], [300.0], [103.0], STEADY)
    ref = engine.run_points(d, [1.0], [300.0], [103.0], dataclasses.replace(STEADY, start="rest", settle_s=0.0),
                            settling=Settling(taus=60.0, max_s=10.0, flag_taus=3.0))
    assert ref["status"][0] == 0
    error = abs(steady["speed_m_per_s"][0] / ref["speed_m_per_s"][0] - 1.0)
    assert error < 3e-3 or jaxworm.STATUS_NAMES[steady["status"][0]] != "ok"
    assert steady["n_steps"][0] < 0.3 * ref["n_steps"][0]


def test_an_unsettled_run_is_not_reported_ok(prototype):
    # from rest with 30 ms of settling the prototype is still far from its steady speed: the
    # convergence measure (drift of the window times the relaxation still to come) must say so
    short = dataclasses.replace(STEADY, start="rest", settle_s=0.03)
    res = engine.run_points(case_designs([Case.of({})]), [1.0], [500.0], [135.0], short)
    ref = engine.run_points(case_designs([Case.of({})]), [1.0], [500.0], [135.0],
                            dataclasses.replace(short, settle_s=0.0), settling=LONG)
    error = abs(res["speed_m_per_s"][0] / ref["speed_m_per_s"][0] - 1.0)
    assert error > 0.01  # the premise: the short run is off
    assert jaxworm.STATUS_NAMES[res["status"][0]] == "not_steady"
    assert res["steadiness"][0] > 0.3 * error


def test_a_drive_period_of_too_few_steps_is_never_reported_ok():
    # at 2e4 Hz the prototype's step leaves 30 steps a period: the drive is not resolved (the commands
    # refuse such frequencies; a caller of the engine gets the status, not a speed marked ok)
    f = np.array([135.0, 2e4])
    res = engine.run_points(case_designs([Case.of({})] * 2), np.ones(2), [300.0] * 2, f, STEADY)
    assert np.all(np.ceil(1.0 / (f * res["dt_s"]) - 1e-9)[1] < timestep.MIN_STEPS_PER_PERIOD)
    assert [jaxworm.STATUS_NAMES[c] for c in res["status"]] == ["ok", "step_too_large"]


def test_every_lane_records_its_own_plan(prototype):
    res = engine.run_points(case_designs([Case.of({})] * 3), np.ones(3), [500.0] * 3, [50.0, 135.0, 300.0], STEADY)
    m = jaxworm.derive(prototype, 1.0)
    dt = float(timestep.default_time_step(m))
    for f, steps in zip([50.0, 135.0, 300.0], res["n_steps"]):
        n = timestep.steps_per_period(f, dt)
        assert steps % n == 0  # whole periods of its own frequency


def _seven_runs():
    """Seven runs of three designs at loads and frequencies that make their lengths differ."""
    cases = [Case.of({}), Case.of({"coupler_wire_diameter": 1.4}), Case.of({"stack_length": 1.3})] * 3
    loads = np.array([100.0, 300.0, 500.0, 700.0, 200.0, 400.0, 600.0])
    freqs = np.array([300.0, 150.0, 210.0, 135.0, 250.0, 180.0, 300.0])
    return case_designs(cases[:7]), loads, freqs


def test_lanes_working_through_a_queue_give_each_run_its_own_record():
    # two lanes take seven runs of different lengths one after another (a lane that finishes takes
    # the next run at once); every run's record equals that of the same run alone in the same two
    # lanes (another lane count is another compiled kernel: the test below compares two)
    cfg = RunConfig(n_measure=2, accel_periods=8)
    designs, loads, freqs = _seven_runs()
    queued = engine.run_points(designs, np.ones(7), loads, freqs, cfg, batch=2)
    assert len(set(queued["n_steps"])) > 3  # runs of different lengths, so lanes were refilled
    for i in range(7):
        one = engine.run_points(engine.take(designs, [i]), [1.0], loads[i:i + 1], freqs[i:i + 1], cfg, batch=2)
        for key in ("speed_m_per_s", "steadiness", "status", "n_steps", "accel_periods"):
            assert one[key][0] == queued[key][i], (i, key)


def test_the_engines_lane_count_and_half_of_it_give_the_same_runs_bit_for_bit():
    # a point's value must not depend on how many lanes a kernel call has (results made at one lane
    # count stand for another): the same seven queued runs, steady starts at the sweeps' settings, in
    # DEFAULT_BATCH lanes and in half as many (a vector width that is compiled separately)
    cfg = RunConfig(n_measure=4, accel_periods=8)
    designs, loads, freqs = _seven_runs()
    push = np.array([1.0, 1.0, 0.0, 1.0, 0.0, 1.0, 1.0])
    full = engine.run_points(designs, push, loads, freqs, cfg, batch=engine.DEFAULT_BATCH)
    half = engine.run_points(designs, push, loads, freqs, cfg, batch=engine.DEFAULT_BATCH // 2)
    assert np.all(np.isfinite(full["speed_m_per_s"])) and np.ptp(full["speed_m_per_s"]) > 0.0
    assert set(half) == set(full) and {"speed_m_per_s", "steadiness", "status", "n_steps"} <= set(full)
    for key in full:
        np.testing.assert_array_equal(half[key], full[key], err_msg=key)


def test_a_queue_runs_only_its_first_n_items():
    cfg = RunConfig(n_measure=2, accel_periods=4)
    designs = case_designs([Case.of({})] * 4)
    m, crit = engine.derive_all(designs, np.ones(4))
    x = jnp.log(jnp.full((4, 1), 300.0))
    spec = search.Spec(x, jnp.ones(4, jnp.int32), jnp.zeros(4), jnp.zeros(4), jnp.zeros(4, jnp.int32))
    items = loop.Item(m, crit, jnp.full(4, jnp.inf), jnp.full(4, 500.0), spec)
    rec = engine._queue(items, np.int32(2), 0.0, (0.0, 0.0, 0.0), 0.01, 0.01,
                        config=cfg.static_part(), lanes=2, max_runs=1)
    steps = np.asarray(rec.steps)
    assert np.all(steps[:2] > 0) and np.all(steps[2:] == 0)
    assert steps[0] == steps[1]


def test_a_design_outside_the_model_is_not_run_and_is_reported_infeasible():
    # a motor whose free speed is below its rated speed (its torque rising with speed: the run runs away)
    # and a field that is not a number (no step count: a period that never ends) are never run
    p = jaxworm.PROTOTYPE
    rows = [p, p.replace(husm_free_speed_rpm=85.0), p.replace(stack_length_m=float("nan")), p]
    designs = jax.tree_util.tree_map(lambda *x: np.stack(x), *rows)
    infeasible = engine.observables.STATUS["infeasible"]
    load = np.full(4, 300.0)
    for r in (engine.run_points(designs, np.ones(4), load, np.full(4, 135.0), STEADY),
              peak.peak_over_frequency(designs, np.ones(4), load, [103.0, 147.0], STEADY, refine_points=1)):
        assert r["status"].tolist() == [0, infeasible, infeasible, 0]
        assert np.all(np.isnan(r["speed_m_per_s"][1:3])) and np.all(np.isfinite(r["speed_m_per_s"][[0, 3]]))
        steps = r["n_steps"] if "n_steps" in r else r["steps"]
        assert np.all(steps[1:3] == 0) and steps[0] == steps[3] > 0
    assert r["runs"].tolist()[1:3] == [0, 0]  # the peak search's


def test_designs_are_derived_in_blocks_each_row_as_alone(monkeypatch):
    # 40 rows (35 distinct) derived in blocks of DERIVE_BLOCK: two calls of one compiled derivation,
    # and every row bit for bit as derived alone (in a block of its own)
    designs = case_designs([Case.of({"stack_length": 0.8 + 0.01 * (i % 35)}) for i in range(40)])
    push = np.ones(40)
    calls = []
    real = engine._derive_block

    def counted(d, w):
        calls.append(np.asarray(w).shape[0])
        return real(d, w)

    monkeypatch.setattr(engine, "_derive_block", counted)
    before = real._cache_size()
    m, crit = engine.derive_all(designs, push)
    assert calls == [engine.DERIVE_BLOCK, engine.DERIVE_BLOCK] and real._cache_size() <= max(before, 1)
    for i in (0, 7, 34, 39):
        m1, c1 = engine.derive_all(engine.take(designs, [i]), push[:1])
        assert c1[0] == crit[i]
        for a, b in zip(jax.tree_util.tree_leaves(m1), jax.tree_util.tree_leaves(m), strict=True):
            np.testing.assert_array_equal(np.asarray(a)[0], np.asarray(b)[i])


def test_single_runs_and_peak_searches_share_one_kernel(prototype):
    # a single run (one cell, no refinement) runs in the kernel of the default peak search
    from jaxworm.engine.batch import broadcast_design
    cfg = RunConfig(n_measure=2, accel_periods=4)
    designs = broadcast_design(prototype, 2)
    engine.run_items(designs, np.ones(2), np.full(2, 500.0), np.full((2, 6), 135.0), 6, cfg, max_refine=8)
    before = engine.compiled_variants()
    one = engine.run_points(designs, np.ones(2), np.full(2, 500.0), np.full(2, 135.0), cfg)
    assert engine.compiled_variants() == before
    assert np.all(np.isfinite(one["speed_m_per_s"]))


# --- the peak search: a climb over the coarse grid, then Brent's steps ----------------------------

def _search(curve, grid_x, settled=None, *, tol=0.03, gain_tol=0.0, max_refine=8):
    """Drive one point's search (jaxworm.engine.search) on a synthetic curve of ln f: the runs it made.

    ``curve`` maps x to (speed, usable); ``settled`` (default: usable) to whether a run is ok.
    """
    grid_x = jnp.asarray(grid_x, float)
    spec = search.Spec(grid_x, jnp.int32(grid_x.size), jnp.asarray(tol), jnp.asarray(gain_tol), jnp.int32(max_refine))
    step = jax.jit(search.next_run)
    st, runs = search.start(spec), []
    while int(st.stage) != search.DONE and len(runs) < grid_x.size + max_refine:
        x = float(st.x_next)
        v, ok = curve(x)
        good = ok if settled is None else settled(x)
        runs.append((x, v, ok))
        st = step(st, spec, jnp.asarray(x), jnp.asarray(v), jnp.asarray(ok), jnp.asarray(good))
    return runs


def _cells(values):
    """A curve that is ``values`` on the cells 0, 1, ... (nan: an unusable run), for the climb alone."""
    values = np.asarray(values, float)
    return lambda x: (float(values[int(round(x))]) if np.isfinite(values[int(round(x))]) else -1.0,
                      bool(np.isfinite(values[int(round(x))])))


@pytest.mark.parametrize("curve", [
    [1, 2, 3, 4, 5, 6, 7],  # rising: walks to the top end
    [7, 6, 5, 4, 3, 2, 1],  # falling: walks to the low end
    [1, 3, 5, 4, 2, 1, 0],  # peak beside the middle cell
    [1, 2, np.nan, np.nan, np.nan, 3, 2],  # a hole of unusable runs between the middle and the peak
    [np.nan, np.nan, np.nan, np.nan, np.nan, 1, np.nan],  # nothing usable in the middle
    [5, np.nan, np.nan, np.nan, np.nan, np.nan, np.nan],
])
def test_the_climb_finds_the_best_cell_of_a_curve_that_rises_then_falls(curve):
    curve = np.asarray(curve, float)
    runs = _search(_cells(curve), np.arange(curve.size), max_refine=0)
    ran = {int(round(x)) for x, _, _ in runs}
    best = int(np.nanargmax(curve))
    assert best in ran
    # it stopped with the best cell flanked by usable lower runs or grid ends, past any unusable ones
    for side in (-1, 1):
        j = best + side
        while 0 <= j < curve.size and j in ran and not np.isfinite(curve[j]):
            j += side
        assert j < 0 or j >= curve.size or j in ran


def test_the_climb_walks_past_a_run_that_has_not_settled():
    # cell 2 is not_steady with a low speed (a run caught mid-relaxation): it must not end the walk
    curve = np.array([9.0, 7.0, 2.0, 5.0, 4.0, 3.0, 1.0])
    runs = _search(_cells(curve), np.arange(7), lambda x: int(round(x)) != 2, max_refine=0)
    assert {0, 1} <= {int(round(x)) for x, _, _ in runs}
    # with every run settled the same curve stops at cell 2, as a curve that rises and falls should
    assert 0 not in {int(round(x)) for x, _, _ in _search(_cells(curve), np.arange(7), max_refine=0)}


def test_the_climb_skips_frequencies_far_from_a_peak():
    # the middle cell of nine is 4; the best (cell 3) needs its neighbours 2 and 4, then it is done
    runs = _search(_cells([1, 2, 3, 5, 4, 3, 2, 1, 0]), np.arange(9), max_refine=0)
    assert sorted(int(round(x)) for x, _, _ in runs) == [2, 3, 4, 5]


@pytest.mark.parametrize("peak_x, width, skew", [(np.log(82.7), 0.12, 0.8), (np.log(151.7), 0.35, 0.0),
                                                  (np.log(60.0), 0.2, -0.6), (np.log(233.0), 0.5, 0.5)])
def test_the_search_converges_on_the_peak_between_grid_cells(peak_x, width, skew):
    # a lopsided peak (steeper on one side) between the cells of the default grid: the best run lands
    # within the tolerance of the maximum, and each run is a distinct frequency
    def curve(x):
        u = (x - peak_x) / width
        return float(1.0 / (1.0 + u**2 * (1.0 + skew * np.tanh(u)) ** 2)), True

    grid = np.log(peak.DEFAULT_GRID_HZ)
    runs = _search(curve, grid, tol=peak.DEFAULT_TOL)
    best_x = max(runs, key=lambda r: r[1])[0]
    assert abs(best_x - peak_x) <= peak.DEFAULT_TOL
    assert max(r[1] for r in runs) >= 1.0 - 3e-3
    xs = [r[0] for r in runs]
    assert len(set(np.round(xs, 12))) == len(xs)


def test_the_parabolas_promise_ends_the_refinement_of_a_flat_peak():
    def flat(x):
        return float(1.0 - 0.01 * (x - np.log(120.0)) ** 2), True

    grid = np.log(peak.DEFAULT_GRID_HZ)
    without = _search(flat, grid, gain_tol=0.0)
    with_gain = _search(flat, grid, gain_tol=peak.DEFAULT_GAIN_TOL)
    assert len(with_gain) < len(without)
    assert max(r[1] for r in with_gain) >= 1.0 - 1e-4


def test_a_search_of_one_cell_is_one_run():
    assert len(_search(lambda x: (1.0, True), [np.log(135.0)], max_refine=0)) == 1


@pytest.mark.slow
def test_a_point_searched_alone_equals_it_in_a_batch_and_under_another_cut():
    # each point's runs are its own (each lane its own search and warm starts): alone, in a batch of
    # five and in batches cut otherwise, the same numbers bit for bit for the same lane count
    cases = [Case.of({}), Case.of({"stator_diameter": 1.4}), Case.of({"stack_length": 1.3}),
             Case.of({"coupler_wire_diameter": 1.3}), Case.of({})]
    loads = np.array([500.0, 500.0, 300.0, 700.0, 300.0])
    designs = case_designs(cases)
    cfg = RunConfig(n_measure=2)
    keys = ("best_frequency_Hz", "speed_m_per_s", "status", "steadiness", "steps", "runs")
    whole = peak.peak_over_frequency(designs, np.ones(5), loads, config=cfg)
    for i in range(5):
        alone = peak.peak_over_frequency(engine.take(designs, [i]), [1.0], loads[i:i + 1], config=cfg)
        for key in keys:
            assert alone[key][0] == whole[key][i], (i, key)
    for cut in ([0, 1], [2, 3, 4]):
        part = peak.peak_over_frequency(engine.take(designs, cut), np.ones(len(cut)), loads[cut], config=cfg)
        for key in keys:
            np.testing.assert_array_equal(part[key], whole[key][cut])
    assert np.all(whole["runs"] >= 3) and np.all(whole["status"] <= 1)


@pytest.mark.parametrize("speed, remaining, best, expected", [
    (1.0, 0.02, np.nan, 0.003),  # the first run of a point may be its best
    (1.02, 0.0, 1.01, 0.003),  # faster than the best so far
    (1.0, 0.02, 1.01, 0.003),  # slower, but may be faster within its own remaining change
    (1.0, 0.005, 1.01, 0.01),  # slower even with it: it only ranks frequencies
    (1.0, np.inf, 1.01, 0.003),  # no window: no bound on what is to come
    (-1.0, 0.5, -0.4, 0.01),  # driven back by the load: -1 + |-1| 0.5 = -0.5 is still below -0.4
    (0.05, 0.02, np.nan, 0.01),  # stalled: below the floor of 0.1 the speed is nothing
    (-0.05, 0.02, np.nan, 0.01),
])
def test_a_run_that_may_be_its_points_best_is_asked_the_peak_tolerance(speed, remaining, best, expected):
    got = loop.asked_tol(jnp.asarray(speed), jnp.asarray(remaining), jnp.asarray(best), 0.01, 0.003, 0.1)
    assert float(got) == expected
    # a peak tolerance looser than the run's own asks nothing looser
    assert float(loop.asked_tol(jnp.asarray(speed), jnp.asarray(remaining), jnp.asarray(best), 0.01, 0.05)) == 0.01


def test_a_search_reports_ok_only_within_the_peak_tolerance():
    # the reported run of every point is ok only where its own remaining change is within peak_tol; set
    # at the median of what the runs give under steady_tol alone, it flags the points above it, and a
    # peak_tol no tighter than steady_tol changes nothing, bit for bit
    cases = [Case.of({}), Case.of({"stator_diameter": 1.3}), Case.of({"coupler_wire_diameter": 0.7})]
    designs = case_designs([c for c in cases for _ in range(2)])
    loads = np.tile([300.0, 700.0], 3)
    base = peak.peak_over_frequency(designs, np.ones(6), loads, config=STEADY)
    ok = base["status"] == 0
    assert ok.sum() >= 4
    tol = float(np.median(base["steadiness"][ok]))
    tight = peak.peak_over_frequency(designs, np.ones(6), loads, config=dataclasses.replace(STEADY, peak_tol=tol))
    now_ok = tight["status"] == 0
    moving = np.abs(tight["speed_m_per_s"]) >= observables.ADVANCE_FLOOR_M * tight["best_frequency_Hz"]
    assert np.all(tight["steadiness"][now_ok & moving] <= tol)
    assert now_ok.sum() < ok.sum()
    loose = peak.peak_over_frequency(designs, np.ones(6), loads,
                                     config=dataclasses.replace(STEADY, peak_tol=STEADY.steady_tol))
    for key in ("speed_m_per_s", "status", "steadiness", "steps"):
        np.testing.assert_array_equal(loose[key], base[key])
    with pytest.raises(ValueError, match="peak_tol"):
        RunConfig(peak_tol=0.0)


def _outcome(speed, status):
    return loop.Outcome(jnp.asarray(speed), jnp.asarray(0.001), jnp.int32(observables.STATUS[status]), jnp.int32(7),
                        jnp.int32(0), jnp.asarray(1e-6))


@pytest.mark.parametrize("best, cold, expected", [
    ((1.0, "ok"), (1.002, "ok"), (1.002, "ok")),  # they agree within 0.3 %: the cold run is reported
    ((1.0, "not_steady"), (1.002, "ok"), (1.002, "ok")),
    ((1.0, "ok"), (0.998, "not_steady"), (1.0, "ok")),  # they agree and only the best run is settled
    ((1.0, "not_steady"), (0.998, "not_steady"), (0.998, "not_steady")),
    ((1.0, "ok"), (0.9, "ok"), (0.9, "start_dependent")),  # they do not: the cold run, flagged
    ((1.0, "ok"), (1.1, "ok"), (1.1, "start_dependent")),
    ((1.0, "ok"), (0.9, "not_steady"), (0.9, "not_steady")),  # the cold run's own flag
    ((1.0, "ok"), (np.nan, "clearance"), (np.nan, "clearance")),
    ((0.05, "ok"), (0.01, "not_steady"), (0.05, "ok")),  # both stalled (below 0.1): nothing either way
    ((0.05, "ok"), (0.01, "ok"), (0.01, "ok")),
    ((0.05, "ok"), (0.2, "ok"), (0.2, "start_dependent")),  # only one stalled
])
def test_the_cold_check_of_a_peak_is_reported_and_flags_a_disagreement(best, cold, expected):
    got = loop.check_outcome(_outcome(*best), _outcome(*cold), jnp.asarray(1e6), 0.01, 0.003)  # floor 0.1 m/s
    np.testing.assert_equal(float(got.speed_m_per_s), expected[0])
    assert observables.STATUS_NAMES[int(got.status)] == expected[1]


@pytest.mark.slow
def test_a_peak_on_a_state_a_start_from_rest_does_not_reach_is_flagged():
    # a 1.2 x stator at 300 N has two periodic states below ~96 Hz: from rest at 89.8 Hz it runs at
    # ~1.69 mm/s, carried on from a run at a higher frequency at ~1.92 mm/s. The climb over (89.8, 110,
    # 140) Hz runs 110, 140 and then 89.8 Hz, each run from where the last ended, and finds the upper
    # state; the cold check reports the run a cold start gives at 89.8 Hz instead, flagged. Beside it in
    # one batch, the prototype (whose check agrees) is what it is alone.
    from jaxworm.studies.sweeps.sweep import SWEEP_CONFIG, one_factor_cases

    cases = one_factor_cases("stator_diameter", [1.2, 1.0])
    designs = case_designs(cases, envelope="fixed")
    grid, loads = (89.8, 110.0, 140.0), np.array([300.0, 500.0])
    unchecked = peak.peak_over_frequency(designs, np.ones(2), loads, grid, dataclasses.replace(SWEEP_CONFIG,
                                         confirm=False), refine_points=0)
    checked = peak.peak_over_frequency(designs, np.ones(2), loads, grid, SWEEP_CONFIG, refine_points=0)
    f = checked["best_frequency_Hz"][0]
    cold = engine.run_points(engine.take(designs, [0]), [1.0], [300.0], [f], SWEEP_CONFIG)
    assert f == pytest.approx(89.8, rel=1e-12) and unchecked["best_frequency_Hz"][0] == f
    assert unchecked["status"][0] == observables.STATUS["ok"]
    assert unchecked["speed_m_per_s"][0] > 1.1 * cold["speed_m_per_s"][0]
    assert cold["status"][0] == observables.STATUS["ok"]
    assert checked["status"][0] == observables.STATUS["start_dependent"]
    assert checked["speed_m_per_s"][0] == cold["speed_m_per_s"][0]
    assert checked["steps"][0] == unchecked["steps"][0] + cold["n_steps"][0]
    assert checked["runs"][0] == unchecked["runs"][0] + 1
    # the prototype's check agrees: the point is the cold run at the search's frequency, the operating
    # point alone, one run (the check) more
    f1 = checked["best_frequency_Hz"][1]
    single = engine.run_points(engine.take(designs, [1]), [1.0], [500.0], [f1], SWEEP_CONFIG)
    assert f1 == unchecked["best_frequency_Hz"][1] and checked["status"][1] == observables.STATUS["ok"]
    assert checked["speed_m_per_s"][1] == single["speed_m_per_s"][0]
    assert checked["speed_m_per_s"][1] == pytest.approx(unchecked["speed_m_per_s"][1], rel=SWEEP_CONFIG.peak_tol)
    assert checked["runs"][1] == unchecked["runs"][1] + 1
    alone = peak.peak_over_frequency(engine.take(designs, [1]), [1.0], loads[1:], grid, SWEEP_CONFIG, refine_points=0)
    for key in ("best_frequency_Hz", "speed_m_per_s", "status", "steps", "runs"):
        assert alone[key][0] == checked[key][1], key


def test_a_search_from_rest_makes_every_run_from_rest():
    # with start="rest" no run continues from another: each of the point's runs equals the same frequency
    # run on its own
    cfg = RunConfig(start="rest", settle_s=0.05, n_measure=2)
    d = case_designs([Case.of({})])
    res = peak.peak_over_frequency(d, [1.0], [500.0], (103.0, 147.0, 210.0), cfg, refine_points=1)
    k = res["runs"][0]
    single = engine.run_points(case_designs([Case.of({})] * k), np.ones(k), np.full(k, 500.0),
                               res["log_frequency_Hz"][0, :k], cfg)
    np.testing.assert_array_equal(single["speed_m_per_s"], res["log_speed_m_per_s"][0, :k])


def test_a_peak_search_over_no_points_returns_empty_columns():
    res = peak.peak_over_frequency(jaxworm.engine.broadcast_design(jaxworm.PROTOTYPE, 0), np.ones(0), np.ones(0))
    assert res["status"].shape == (0,) and res["speed_m_per_s"].shape == (0,)


def test_run_points_derives_every_distinct_design_once(monkeypatch, prototype):
    """The lumped parameters of a design are derived once per call, however many runs it has."""
    from jaxworm.engine import batch as eb
    from jaxworm.engine.batch import broadcast_design
    from jaxworm.engine.plans import RunConfig

    calls = []
    real = eb._unique_rows

    def counted(designs, push):
        first, inverse = real(designs, push)
        calls.append(first.size)  # the distinct rows derived
        return first, inverse

    monkeypatch.setattr(eb, "_unique_rows", counted)
    lanes = 2
    cfg = RunConfig(settle_s=0.01, n_measure=2, start="rest")
    longer = case_designs([Case.of({"stack_length": 1.1})])
    designs = jax.tree_util.tree_map(lambda a, b: np.concatenate([np.broadcast_to(a, (4,)), b]),
                                     broadcast_design(prototype, 4), longer)
    freq = np.array([300.0, 150.0, 250.0, 200.0, 350.0])
    push = np.array([1.0, 1.0, 0.0, 1.0, 1.0])  # the same design pulling is another derivation
    res = eb.run_points(designs, push, np.full(5, 300.0), freq, cfg, batch=lanes)
    assert calls == [3]
    for i in (2, 4):
        alone = eb.run_points(eb.take(designs, [i]), push[i:i + 1], [300.0], freq[i:i + 1], cfg, batch=lanes)
        assert res["speed_m_per_s"][i] == alone["speed_m_per_s"][0]
        assert res["n_steps"][i] == alone["n_steps"][0]
