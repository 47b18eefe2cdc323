"""The cost estimate and the validity range (jaxworm.studies.sweeps.budget), and the one atomic writer
(jaxworm.io.outputs)."""

import numpy as np
import pytest

from jaxworm.engine import timestep
from jaxworm.engine.plans import RunConfig
from jaxworm.io import outputs
from jaxworm.studies.sweeps import budget
from jaxworm.studies.sweeps import sweep as sw


def test_run_steps_is_settling_and_periods_times_steps_per_period():
    # 0.4 s at 100 Hz is 40 periods, plus 9: 49 periods of ceil(1 / (100 * 1.66e-6)) = 6025 steps
    assert budget.run_steps(100.0, 1.66e-6, settle_s=0.4, periods=9) == 49 * 6025
    assert budget.run_steps(135.0, 1.66e-6, periods=30) == 30 * np.ceil(1 / (135 * 1.66e-6))


@pytest.mark.parametrize("refine", [0, 2])
def test_the_sweep_estimate_matches_the_steps_a_sweep_simulates(refine):
    # a start from rest: its length is what the estimate counts (a steady start's acceleration is
    # adaptive: see the next test)
    cfg = RunConfig(settle_s=0.02, n_measure=2, start="rest")
    cases = sw.one_factor_cases("stack_length", [0.8, 1.0, 1.2]) + sw.one_factor_cases("thread_lead", [3.0])
    kw = dict(refine_points=refine, config=cfg, settling=None, chunk_points=1, batch=4)
    # two frequencies: the climb's seeds are the whole grid, every coarse run is run
    grid = (150.0, 200.0)
    est = budget.sweep_budget("test", cases, [300.0], "push", grid, refine, cfg, None)
    res = sw.run_sweep(cases, [300.0], grid=grid, **kw)
    # thread_lead 3.0 is infeasible and not run; the refinement lies inside the grid (estimated at its middle)
    assert est.runs == 3 * (len(grid) + refine)
    assert est.steps == pytest.approx(res.info["simulated_steps"], rel=0.01 if refine == 0 else 0.15)
    # a longer grid, which the climb may run in part (here it runs it all): never more than the estimate counts
    grid = (110.0, 150.0, 200.0, 270.0)
    est = budget.sweep_budget("test", cases, [300.0], "push", grid, refine, cfg, None)
    res = sw.run_sweep(cases, [300.0], grid=grid, **kw)
    assert res.info["simulated_steps"] <= est.steps * (1.0 if refine == 0 else 1.15)


def test_the_sweep_estimate_of_a_steady_start_bounds_its_longest_run():
    # a steady start accelerates for as many periods as its wind-ups need (at most accel_periods):
    # the estimate takes a typical count, and its longest run is the plan's bound
    cfg = RunConfig(n_measure=2)
    cases = sw.one_factor_cases("stack_length", [0.8, 1.2])
    grid = (110.0, 150.0)
    est = budget.sweep_budget("test", cases, [300.0], "push", grid, 0, cfg, None)
    res = sw.run_sweep(cases, [300.0], grid=grid, refine_points=0, config=cfg, settling=None, chunk_points=1, batch=4)
    per_run = res.info["simulated_steps"] / est.runs
    assert 0.5 < est.steps / res.info["simulated_steps"] < 2.0
    assert est.longest_run_steps >= per_run
    assert "steady start" in est.detail


def test_a_budget_names_the_option_that_raises_its_limit():
    b = budget.Budget("x", 10, 3e10, 1e6, 1e6)
    with pytest.raises(budget.BudgetExceeded, match="--max-steps 3.2e"):
        b.check()
    with pytest.raises(budget.BudgetExceeded, match=f"~{3e10 / budget.TWO_CORE_STEPS_PER_S / 60:.2g} min at"):
        b.check()  # how long the refused work would take, at a long sweep's measured rate
    # a sweep's estimate bounds its steps; the time quoted is what its climb is expected to take
    sweep = budget.Budget("sweep", 10, 8.7e10, 1e6, 1e6, expected_steps=8.7e10 * budget.CLIMB_STEP_SHARE)
    quoted = budget.minutes_text(8.7e10 * budget.CLIMB_STEP_SHARE / budget.TWO_CORE_STEPS_PER_S / 60)
    with pytest.raises(budget.BudgetExceeded, match=f"8.7e.10 integration steps.*~{quoted} at"):
        sweep.check()
    expected = (budget.CLIMB_STEP_SHARE * 8.7e10 + 3e10) / budget.TWO_CORE_STEPS_PER_S / 60
    assert budget.combine("c", sweep, b).expected_minutes == pytest.approx(expected)
    assert budget.minutes_text(0.5) == "30 s" and budget.minutes_text(150) == "2.5 h"
    assert b.check(max_steps=4e10) is b
    with pytest.raises(budget.BudgetExceeded, match="--max-run-steps"):
        budget.Budget("x", 1, 1e8, 1e8, 1e6).check()
    with pytest.raises(budget.BudgetExceeded, match="--max-memory"):
        budget.Budget("x", 1, 1e3, 1e3, 1e15).check()


def test_the_validity_range_ends_where_the_stroke_does_and_needs_fifty_steps_a_period(prototype):
    dt, m = timestep.model_time_step(prototype, "push")
    f0 = timestep.zero_stroke_frequency(m)
    assert f0 == pytest.approx(1.0 / prototype.stack_stroke_slope_per_Hz, rel=1e-6)  # 833 Hz
    assert timestep.validity_problems([100.0, 0.99 * f0], dt, m) == []
    assert "free stroke reaches zero" in timestep.validity_problems([f0], dt, m)[0]
    assert "fewer than 50 steps" in timestep.validity_problems([100.0], 1e-3, m)[0]
    assert "> 0" in timestep.validity_problems([0.0], dt, m)[0]


def test_an_atomic_write_that_fails_leaves_the_old_file(tmp_path):
    target = tmp_path / "t.csv"
    target.write_text("old\n")
    with pytest.raises(RuntimeError):
        with outputs.atomic_path(target) as tmp:
            tmp.write_text("half of the new")
            raise RuntimeError("killed")
    assert target.read_text() == "old\n" and list(tmp_path.iterdir()) == [target]
    outputs.write_text(target, "new\n")
    assert target.read_text() == "new\n" and list(tmp_path.iterdir()) == [target]


def test_a_dead_writers_temporary_file_is_cleared_by_the_next_write(tmp_path):
    target = tmp_path / "fig.png"
    orphan = tmp_path / ".fig.999999999-deadbeef.tmp.png"  # no such process
    orphan.write_bytes(b"half")
    outputs.write_bytes(target, b"png")
    assert not orphan.exists() and target.read_bytes() == b"png"


def test_an_output_set_is_marked_until_every_file_is_in(tmp_path):
    with outputs.OutputSet(tmp_path, "test", ["a.csv", "b.csv"]):
        outputs.write_text(tmp_path / "a.csv", "a\n")
        assert outputs.OutputSet.interrupted(tmp_path)
        outputs.write_text(tmp_path / "b.csv", "b\n")
    assert not outputs.OutputSet.interrupted(tmp_path)
    manifest = (tmp_path / "manifest.json").read_text()
    assert outputs.sha256(tmp_path / "a.csv") in manifest
    with pytest.raises(OSError, match="c.csv"):
        with outputs.OutputSet(tmp_path, "test", ["a.csv", "c.csv"]):
            pass
    assert outputs.OutputSet.interrupted(tmp_path) and not (tmp_path / "manifest.json").exists()
