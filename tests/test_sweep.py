"""The sweep engine: output shape and status, resume after an interruption, specs, no recompilation."""

import dataclasses
import os
import subprocess
import sys
import time
from pathlib import Path

import numpy as np
import pytest

from jaxworm import PROTOTYPE
from jaxworm.engine import batch as engine
from jaxworm.engine import plans
from jaxworm.engine.plans import RunConfig
from jaxworm.studies.sweeps import budget
from jaxworm.studies.sweeps import sweep as sw
from jaxworm.studies.sweeps.sweep_spec import PAPER_FIGURES, SpecError, load_spec, paper_specs, parse_spec

ROOT = Path(__file__).resolve().parents[1]
#: A very short run: these tests check the machinery, not the physics.
TINY = RunConfig(settle_s=0.01, n_measure=2, start="rest")
GRID = (120.0, 180.0)


def small_cases():
    return (sw.one_factor_cases("thread_lead", [1.0, 3.0])  # 3.0 loses self-locking: infeasible
            + sw.one_factor_cases("stack_length", [0.8, 1.2])
            + sw.one_factor_cases("tube_material", ["45_steel", "2A12"]))


def run(tmp_path=None, **kw):
    kw.setdefault("chunk_points", 2)
    kw.setdefault("batch", 8)
    kw.setdefault("settling", None)
    return sw.run_sweep(small_cases(), [300.0, 500.0], grid=GRID, refine_points=2, config=TINY, **kw)


@pytest.fixture(scope="module")
def reference():
    return run()


def test_rows_shape_and_status(reference):
    rows = reference.rows()
    assert len(rows) == len(small_cases()) * 2
    assert list(rows[0]) == list(sw.CSV_COLUMNS)
    by = {(r["factor"], r["factor_value"], r["load_N"]): r for r in rows}
    bad = by[("thread_lead", 3.0, 300.0)]
    assert bad["status"] == "infeasible" and np.isnan(bad["speed_mm_s"]) and np.isnan(bad["mass_kg"])
    for r in rows:
        assert r["status"] in sw.STATUS_NAMES
        if r["status"] != "infeasible":
            assert r["best_frequency_Hz"] >= GRID[0] and r["best_frequency_Hz"] <= GRID[-1]
            assert r["power_W"] == pytest.approx(r["load_N"] * r["speed_mm_s"] * 1e-3)
            assert r["power_density_W_per_kg"] == pytest.approx(r["power_W"] / r["mass_kg"])
    # the prototype appears twice (thread_lead 1.0 and 45_steel): simulated once, reported twice
    assert by[("thread_lead", 1.0, 500.0)]["speed_mm_s"] == by[("tube_material", "45_steel", 500.0)]["speed_mm_s"]
    assert by[("tube_material", "2A12", 500.0)]["mass_kg"] < by[("tube_material", "45_steel", 500.0)]["mass_kg"]
    assert by[("thread_lead", 1.0, 300.0)]["mass_kg"] == pytest.approx(0.82)
    assert reference.info["points"] == 8  # 4 feasible unique designs x 2 loads


def test_no_recompilation_between_chunks(reference):
    before = engine.compiled_variants()
    # another sweep of the same chunk shape: other designs, other loads, more chunks
    sw.run_sweep(sw.one_factor_cases("nut_support_thickness", [0.7, 1.4, 2.0]), [400.0, 600.0], grid=GRID,
                 refine_points=2, config=TINY, chunk_points=2, batch=8, settling=None)
    assert engine.compiled_variants() == before


def test_each_run_uses_its_own_step():
    # a design's result does not depend on what it is batched with
    proto = sw.one_factor_cases("stack_length", [1.0])
    soft = sw.one_factor_cases("housing_thickness", [0.9])  # about the prototype's step
    stiff = sw.one_factor_cases("stack_diameter", [1.4])  # a much smaller step
    kw = dict(grid=GRID, refine_points=0, config=TINY, chunk_points=2, batch=4, settling=None)
    alone = sw.run_sweep(proto + soft, [500.0], **kw)
    mixed = sw.run_sweep(proto + stiff, [500.0], **kw)
    assert mixed.speed_m_per_s[0] == alone.speed_m_per_s[0]
    assert mixed.info["min_dt_s"] < mixed.info["max_dt_s"]


def test_resume_after_interruption(tmp_path, reference):
    store = tmp_path / "parts"
    with pytest.raises(KeyboardInterrupt):
        run(store=store, stop_after=1)
    assert len(list(store.glob("chunk_*.npz"))) == 1
    res = run(store=store)
    assert res.info["chunks_resumed"] == 1 and res.info["chunks_computed"] == res.info["n_chunks"] - 1
    assert res.rows() == reference.rows() or _same(res.rows(), reference.rows())
    assert not store.exists()  # removed once complete


def test_store_of_another_sweep_is_not_reused(tmp_path):
    store = tmp_path / "parts"
    with pytest.raises(KeyboardInterrupt):
        run(store=store, stop_after=1)
    res = sw.run_sweep(small_cases()[:2], [300.0], grid=GRID, refine_points=2, config=TINY, chunk_points=2,
                       batch=8, store=store, settling=None)
    assert res.info["chunks_resumed"] == 0


def _same(a, b):
    def key(r):
        return tuple((k, "nan" if isinstance(v, float) and np.isnan(v) else v) for k, v in r.items())

    return [key(r) for r in a] == [key(r) for r in b]


def test_bad_inputs():
    with pytest.raises(ValueError, match="unknown design factor"):
        sw.run_sweep([sw.Case.of({"stack_lenght": 1.2})], [300.0], config=TINY)
    with pytest.raises(ValueError, match="refine_points"):
        sw.run_sweep(small_cases(), [300.0], config=TINY, refine_points=-1)
    with pytest.raises(ValueError, match="loads"):
        sw.run_sweep(small_cases(), [-1.0], config=TINY)
    with pytest.raises(ValueError, match="direction"):
        sw.run_sweep(small_cases(), [300.0], "sideways", config=TINY)


def test_a_plan_is_checked_and_normalised_when_made():
    plan = sw.SweepPlan(small_cases(), [500.0, 300.0], grid_Hz=[180.0, 120.0], refine_points=1, config=TINY)
    assert plan.loads_N == (500.0, 300.0) and plan.grid_Hz == (120.0, 180.0)  # loads as given, grid sorted
    assert isinstance(plan.cases, tuple) and plan.runs_per_point == 3
    assert plan.on_platform("cpu") is plan
    gpu = plan.on_platform("gpu")
    assert gpu.batch >= plan.batch and gpu.chunk_points >= gpu.batch  # a chunk fills the lanes, a point a lane
    with pytest.raises(ValueError, match="two frequencies"):
        sw.SweepPlan(small_cases(), [300.0], grid_Hz=[100.0])
    with pytest.raises(ValueError, match="direction"):
        sw.SweepPlan(small_cases(), [300.0], "sideways")
    est = budget.plan_budget(plan, "test")
    assert est.runs == 5 * 2 * plan.runs_per_point  # every feasible case (5 of 6) at both loads


def test_run_plan_is_run_sweep(reference):
    plan = sw.SweepPlan(small_cases(), [300.0, 500.0], grid_Hz=GRID, refine_points=2, config=TINY, chunk_points=2,
                        batch=8, settling=None)
    res = sw.run_plan(plan)
    assert _same(res.rows(), reference.rows())
    assert res.info["points"] == reference.info["points"] and res.info["n_chunks"] == reference.info["n_chunks"]


# --- specs ---------------------------------------------------------------------------------------

GOOD = {"factor": "stack_length", "range": {"start": 0.5, "stop": 1.5, "step": 0.25}, "loads_N": [300, 500]}


def test_spec_parses():
    spec = parse_spec(dict(GOOD, frequencies={"grid_Hz": [60, 120], "refine_points": 2}, run={"n_measure": 4}),
                      "x.toml")
    assert spec.values == (0.5, 0.75, 1.0, 1.25, 1.5)
    assert spec.loads_N == (300.0, 500.0) and spec.direction == "push"
    assert spec.grid_Hz == (60.0, 120.0) and spec.refine_points == 2
    assert spec.run_config(RunConfig()).n_measure == 4
    assert [c.value for c in spec.cases()] == list(spec.values)


@pytest.mark.parametrize("change, key", [
    ({"lodas_N": [300]}, "lodas_N"),
    ({"loads_N": [300, -5]}, "loads_N[1]"),
    ({"loads_N": "300"}, "loads_N"),
    ({"factor": "stack_lenght"}, "factor"),
    ({"range": {"start": 1.0, "stop": 0.5, "step": 0.1}}, "range.stop"),
    ({"range": {"start": 0.5, "stop": 1.5}}, "range"),
    ({"range": {"start": 0.5, "stop": 1.5, "stepp": 0.1}}, "range.stepp"),
    ({"values": [1.0]}, "values"),
    ({"direction": "up"}, "direction"),
    ({"fixed": {"stack_length": 1.2}}, "fixed.stack_length"),
    ({"fixed": {"nut_diameter": -1}}, "fixed.nut_diameter"),
    ({"frequencies": {"grid_Hz": [100]}}, "frequencies"),
    ({"frequencies": {"refine_points": -1}}, "frequencies.refine_points"),
    ({"run": {"n_measure": 3}}, "run.n_measure"),
    ({"run": {"settle": 0.1}}, "run.settle"),
    ({"run": {"peak_tol": 0}}, "run.peak_tol"),
    ({"run": {"steady_tol": 0.0}}, "run.steady_tol"),
    ({"run": {"confirm": 1}}, "run.confirm"),
    ({"run": {"confirm": "yes"}}, "run.confirm"),
])
def test_bad_spec_names_the_key(change, key):
    data = dict(GOOD, **change)
    with pytest.raises(SpecError) as err:
        parse_spec(data, "bad.toml")
    assert f"bad.toml: {key}" in str(err.value)


def test_a_specs_peak_tolerance_reaches_its_runs():
    spec = parse_spec(dict(GOOD, run={"peak_tol": 0.002, "steady_tol": 0.02}), "tol.toml")
    cfg = spec.run_config(RunConfig())
    assert (cfg.peak_tol, cfg.steady_tol, cfg.asked_peak_tol) == (0.002, 0.02, 0.002)
    # the sweeps check each peak with a cold run; a spec may turn that off
    assert sw.SWEEP_CONFIG.confirm
    off = parse_spec(dict(GOOD, run={"confirm": False}), "off.toml").run_config(sw.SWEEP_CONFIG)
    assert off == dataclasses.replace(sw.SWEEP_CONFIG, confirm=False)


def test_bad_toml_and_materials(tmp_path):
    f = tmp_path / "broken.toml"
    f.write_text("factor = [\n")
    with pytest.raises(SpecError, match="not valid TOML"):
        load_spec(f)
    with pytest.raises(SpecError, match=r"values\[1\]"):
        parse_spec({"factor": "tube_material", "values": ["2A12", "wood"], "loads_N": [300]}, "m.toml")


def test_paper_specs():
    specs = paper_specs()
    assert [s.name for s in specs] == list(PAPER_FIGURES)
    for s in specs:
        assert s.loads_N == (300.0, 500.0, 700.0)
        assert s.factor == "tube_material" or (len(s.values) >= 11 and 1.0 in s.values)
        assert s.paper


# --- command line: a real kill, and a resume with the same arguments -------------------------------

def _cli(args, env):
    return [sys.executable, "-m", "jaxworm", *args]


@pytest.mark.slow
def test_cli_sweep_resumes_after_kill(tmp_path):
    spec = tmp_path / "s.toml"
    spec.write_text('name = "s"\nfactor = "stack_length"\nvalues = [0.8, 1.0, 1.2, 1.4]\nloads_N = [300, 500]\n'
                    '[frequencies]\ngrid_Hz = [120, 180]\nrefine_points = 0\n'
                    '[run]\nstart = "rest"\nsettle_s = 0.01\nn_measure = 2\nsettle_taus = 0\n')
    env = dict(os.environ)
    args = ["sweep", str(spec), "--chunk-points", "1", "--workers", "1", "--no-plot"]
    killed, full = tmp_path / "killed.csv", tmp_path / "full.csv"
    parts = Path(str(killed) + ".parts")
    proc = subprocess.Popen(_cli([*args, "--out", str(killed)], env), env=env, cwd=ROOT,
                            stdout=subprocess.DEVNULL, stderr=subprocess.DEVNULL)
    try:
        deadline = time.time() + 240
        while time.time() < deadline and not list(parts.glob("chunk_*.npz")):
            time.sleep(0.05)
        assert list(parts.glob("chunk_*.npz")), "no chunk finished in time"
        proc.kill()
    finally:
        proc.wait()
    assert not killed.exists()
    done = len(list(parts.glob("chunk_*.npz")))
    assert 1 <= done < 8
    out = subprocess.run(_cli([*args, "--out", str(killed)], env), env=env, cwd=ROOT, capture_output=True, text=True)
    assert out.returncode == 0, out.stderr
    assert "chunks resumed" in out.stdout
    out = subprocess.run(_cli([*args, "--out", str(full)], env), env=env, cwd=ROOT, capture_output=True, text=True)
    assert out.returncode == 0, out.stderr
    assert killed.read_text() == full.read_text()
    assert len(killed.read_text().splitlines()) == 1 + 8
    assert not parts.exists()


def test_cli_bad_spec(tmp_path):
    spec = tmp_path / "bad.toml"
    spec.write_text('factor = "stack_length"\nvalues = [1.0]\nloads = [300]\n')
    out = subprocess.run([sys.executable, "-m", "jaxworm", "sweep", str(spec), "--out", str(tmp_path / "o.csv")],
                         cwd=ROOT, capture_output=True, text=True)
    assert out.returncode == 2
    assert "loads" in out.stderr and "unknown key" in out.stderr


def test_settling_rule():
    import jax

    from jaxworm import derive
    from jaxworm.physics import factors as fct

    m0 = jax.jit(derive)(PROTOTYPE)
    tau0 = float(sw.coupler_time_constant(m0))
    assert 0.01 < tau0 < 1.0
    # a coupler wire of half the diameter is 16 x softer: 16 x the lag
    m = jax.jit(derive)(fct.apply_factors(PROTOTYPE, {"coupler_wire_diameter": 0.5}))
    assert float(sw.coupler_time_constant(m)) == pytest.approx(16 * tau0, rel=1e-9)
    settle, ok = plans.settle_time(plans.coupler_time_constant(m0), 0.4, plans.DEFAULT_SETTLING)
    assert float(settle) == pytest.approx(max(0.4, 5 * tau0)) and bool(ok)
    settle, ok = plans.settle_time(plans.coupler_time_constant(m), 0.4, plans.DEFAULT_SETTLING)
    assert float(settle) == pytest.approx(sw.DEFAULT_SETTLING.max_s) and not bool(ok)
    spec = parse_spec(dict(GOOD, run={"settle_taus": 0}), "x.toml")
    assert spec.settling() is None
    assert parse_spec(GOOD, "x.toml").settling() == sw.DEFAULT_SETTLING


# --- multi-factor sampling and Sobol indices ---------------------------------------------------------

def test_latin_hypercube_strata():
    from jaxworm.studies.analyses import sensitivity as sa
    from jaxworm.studies.sweeps import sampling

    u = sampling.sample("lhs", 50, sampling.unit_box(3), 1)
    for j in range(3):
        assert sorted(np.floor(u[:, j] * 50).astype(int)) == list(range(50))
    s = sa.sample_factors(20)
    for name, (lo, hi) in sa.DEFAULT_BOUNDS.items():
        assert s[name].shape == (20,) and s[name].min() >= lo and s[name].max() <= hi


def test_default_bounds_are_feasible():
    from jaxworm.physics import factors as fct
    from jaxworm.studies.analyses import sensitivity as sa

    corners = {k: np.array([lo, hi, lo, hi]) for k, (lo, hi) in sa.DEFAULT_BOUNDS.items()}
    assert fct.check_factors(corners) == []


def test_sobol_indices_of_the_ishigami_function():
    from jaxworm.studies.analyses import sensitivity as sa

    # Ishigami & Homma (1990), a = 7, b = 0.1 on [-pi, pi]^3: S = (0.314, 0.442, 0), ST = (0.558, 0.442, 0.244)
    n = 4096
    bounds = {"coupler_wire_diameter": (1.0, 2.0), "housing_thickness": (1.0, 2.0), "nut_diameter": (1.0, 2.0)}
    rows, names = sa.saltelli_design(n, bounds, seed=3)
    x = (rows - 1.0) * 2 * np.pi - np.pi
    y = np.sin(x[:, 0]) + 7 * np.sin(x[:, 1]) ** 2 + 0.1 * x[:, 2] ** 4 * np.sin(x[:, 0])
    idx = sa.sobol_indices(y, n, 3, n_boot=50)
    np.testing.assert_allclose(idx["S1"], [0.314, 0.442, 0.0], atol=0.05)
    np.testing.assert_allclose(idx["ST"], [0.558, 0.442, 0.244], atol=0.05)
    assert np.all(idx["S1_ci"] > 0) and np.all(idx["ST_ci"] < 0.1)
    with pytest.raises(ValueError, match="outputs"):
        sa.sobol_indices(y[:-1], n, 3)


@pytest.mark.slow
def test_traced_step_counts_and_record_steps_match_the_scan():
    import jax
    import jax.numpy as jnp

    from jaxworm import derive
    from jaxworm.engine import loop
    from jaxworm.engine.batch import broadcast_design

    dt = 1.6e-6
    designs = broadcast_design(PROTOTYPE, 2)
    freq, load = jnp.array([150.0, 250.0]), jnp.full(2, 400.0)
    counts = jnp.array([3000, 4096])

    def run(d, f, w, steps, record=None):
        rec, _ = loop.fixed_run(derive(d), w, f, dt, n_steps=steps, n_keep=2, record_steps=record)
        return rec

    # the sweep's way: one traced loop count for the batch, each lane recording its own length
    shared = jax.jit(jax.vmap(run, in_axes=(0, 0, 0, None, 0)))(designs, freq, load, jnp.max(counts), counts)
    for i, c in enumerate(counts.tolist()):
        scan = jax.jit(jax.vmap(lambda d, f, w, c=c: run(d, f, w, c)))(designs, freq, load)  # a static count
        for a, x in zip(scan, shared, strict=True):
            assert np.array_equal(np.asarray(a[i]), np.asarray(x[i]))


def test_saltelli_design_on_scrambled_sobol_points():
    """A and B are the two halves of one 2d-dimensional scrambled Sobol' sample: together they are
    balanced (every one of the 2^k boxes of each pair of dimensions' 1/2 x 1/2 grid holds n/4
    points), each AB_i is A with B's column i; n must be a power of two."""
    from jaxworm.studies.analyses import sensitivity as sa

    n = 64
    bounds = {"coupler_wire_diameter": (1.0, 2.0), "housing_thickness": (1.0, 2.0), "nut_diameter": (1.0, 2.0)}
    rows, names = sa.saltelli_design(n, bounds, seed=5)
    rows = rows - 1.0  # the unit cube
    d = len(bounds)
    a, b = rows[:n], rows[n:2 * n]
    u = np.concatenate([a, b], axis=1)
    for i in range(2 * d):
        for j in range(i + 1, 2 * d):
            counts = np.histogram2d(u[:, i], u[:, j], bins=2, range=[[0, 1], [0, 1]])[0]
            assert (counts == n // 4).all(), (i, j, counts)
    for i in range(d):
        ab = rows[(2 + i) * n:(3 + i) * n]
        np.testing.assert_array_equal(np.delete(ab, i, axis=1), np.delete(a, i, axis=1))
        np.testing.assert_array_equal(ab[:, i], b[:, i])
    with pytest.raises(ValueError, match="power of two"):
        sa.saltelli_design(48, bounds)
    with pytest.raises(ValueError, match="power of two"):
        sa.SensitivityPlan(samples=48)
    lhs, _ = sa.saltelli_design(48, bounds, kind="lhs")  # the Latin hypercubes take any n
    assert lhs.shape == (48 * (d + 2), d)


def test_a_design_that_cannot_be_built_is_not_run_unless_a_plan_marks_it():
    cases = sw.one_factor_cases("nut_diameter", [1.0, 1.2])  # 1.2: the screw does not pass the stack's bore
    kw = dict(grid=GRID, refine_points=0, config=TINY, settling=None)
    skipped = sw.run_sweep(cases, [300.0], **kw)
    assert skipped.buildable.tolist() == [True, False] and skipped.binding_limit.tolist() == ["", "screw_in_stack_bore"]
    assert sw.STATUS_NAMES[skipped.status[1]] == "infeasible" and np.isnan(skipped.speed_m_per_s[1])
    assert skipped.min_margin[0] > 0 > skipped.min_margin[1] and skipped.info["points"] == 1
    marked = sw.run_sweep(cases, [300.0], skip_unbuildable=False, **kw)
    assert sw.STATUS_NAMES[marked.status[1]] != "infeasible" and np.isfinite(marked.speed_m_per_s[1])
    assert marked.buildable.tolist() == [True, False] and marked.speed_m_per_s[0] == skipped.speed_m_per_s[0]
    rows = marked.rows()
    assert [r["buildable"] for r in rows] == [True, False] and rows[1]["binding_limit"] == "screw_in_stack_bore"
    # a factor outside its model range is not run whatever the plan; its range is among the limits it breaks
    out = sw.run_sweep(sw.one_factor_cases("stator_diameter", [1.7]), [300.0], skip_unbuildable=False, **kw)
    assert sw.STATUS_NAMES[out.status[0]] == "infeasible" and "stator_diameter_range" in out.violated_limits[0]


@pytest.mark.parametrize("n,chunk", [(276, 138), (10, 3), (9, 3), (5, 2), (7, 7), (1, 1), (513, 171), (0, 4)])
def test_points_are_dealt_to_chunks_in_turn(n, chunk):
    order = sw.dealt_order(n, chunk)
    assert sorted(order.tolist()) == list(range(n))  # a permutation
    chunks = [order[k:k + chunk] for k in range(0, n, chunk)]
    assert all(c.size == chunk for c in chunks[:-1])  # consecutive chunks, the last one the rest
    # chunk k's j-th point is of rank k + j * (chunks), or near it where the last chunk ran out
    for c in chunks:
        assert np.all(np.diff(c) >= 1) and np.all(np.diff(c) <= len(chunks))
    # the chunks' costs for ranks of falling cost are within one rank step of each other
    cost = np.linspace(2.0, 1.0, n) if n else np.zeros(0)
    sums = [cost[c].sum() / c.size for c in chunks]
    assert not sums or max(sums) - min(sums) <= (len(chunks) - 1) / max(n - 1, 1) + 1e-12


def test_every_worker_gets_a_chunk_and_the_cut_does_not_change_a_point(reference):
    kw = dict(grid=GRID, refine_points=2, config=TINY, batch=8, settling=None)
    plan = sw.SweepPlan(tuple(small_cases()), (300.0, 500.0), "push", GRID, 2, TINY, None, 256, 8, None)
    one, two = sw._Layout.of(plan, 1), sw._Layout.of(plan, 2)
    assert one.n_chunks == 1 and two.n_chunks == 2 and two.chunk_points == 4  # 8 points, no chunk of 256
    assert sorted(two.run_idx.tolist()) == sorted(one.run_idx.tolist())
    res = sw.run_sweep(small_cases(), [300.0, 500.0], chunk_points=3, **kw)
    assert res.info["n_chunks"] == 3
    np.testing.assert_array_equal(res.speed_m_per_s, reference.speed_m_per_s)


def test_case_designs_take_one_envelope_per_case():
    # a study mixes tables of both envelopes: each design as its own table made it
    import dataclasses

    cases = sw.one_factor_cases("stator_diameter", [0.8, 1.2])
    fixed, grow = sw.case_designs(cases, envelope="fixed"), sw.case_designs(cases, envelope="grow")
    mixed = sw.case_designs(cases, envelope=["fixed", "grow"])
    assert not np.array_equal(fixed.housing_outer_diameter_m, grow.housing_outer_diameter_m)
    for f in dataclasses.fields(fixed):
        assert getattr(mixed, f.name)[0] == getattr(fixed, f.name)[0]
        assert getattr(mixed, f.name)[1] == getattr(grow, f.name)[1]
    with pytest.raises(ValueError, match="1 envelopes for 2 cases"):
        sw.case_designs(cases, envelope=["fixed"])


def test_the_kernel_batch_does_not_follow_the_workers():
    # 8 points: one chunk for one worker, four for four; the kernel's lane count is the sweep's either way
    plan = sw.SweepPlan(tuple(small_cases()), (300.0, 500.0), "push", GRID, 2, TINY, None, 256, 32, None)
    one, four = sw._Layout.of(plan, 1), sw._Layout.of(plan, 4)
    assert (one.n_chunks, four.n_chunks) == (1, 4)
    assert one.batch == four.batch


def test_a_batch_of_cases_is_each_cases_own_design_bit_for_bit():
    # case_designs builds the batch at once (the envelope of every growing case in one go); each design
    # must be exactly apply_factors' for its case, whatever its factors, material and envelope
    from jaxworm.physics import factors as fct

    rng = np.random.default_rng(3)
    cases = [sw.Case.of({}), sw.Case.of({}, "2A12"), sw.Case.of({"stack_length": 1.3})]
    for _ in range(40):
        names = rng.choice(fct.CONTINUOUS_FACTORS, size=rng.integers(1, 5), replace=False)
        factors = {str(k): float(rng.uniform(0.5, 2.0)) for k in names}
        material = [None, *fct.MATERIAL_NAMES][rng.integers(0, len(fct.MATERIAL_NAMES) + 1)]
        cases.append(sw.Case.of(factors, material))
    envelopes = [("grow", "fixed")[i % 2] for i in range(len(cases))]
    batch = sw.case_designs(cases, envelope=envelopes)
    for i, (case, env) in enumerate(zip(cases, envelopes, strict=True)):
        own = fct.apply_factors(PROTOTYPE, dict(case.factors), case.material, env)
        for f in dataclasses.fields(own):
            assert np.asarray(getattr(batch, f.name))[i] == float(getattr(own, f.name)), (i, f.name)
    with pytest.raises(ValueError, match="envelope"):
        sw.case_designs(cases[:1], envelope="shrink")
