"""The sensitivity study as a library (jaxworm.studies.analyses.sensitivity) and through ``jaxworm sensitivity``."""

import numpy as np
import pandas as pd
import pytest

from jaxworm.cli import main
from jaxworm.studies.analyses import sensitivity as sa


def synthetic_samples(plan, f):
    """A samples table of ``plan``'s designs whose power density at every load is ``f(factors)``."""
    rows, names = plan.design()
    table = pd.DataFrame(rows, columns=names)
    for col in plan.power_density_columns():
        table[col] = f(table)
    return table


def test_the_plan_needs_enough_samples_and_runs_every_design_at_every_load():
    with pytest.raises(ValueError, match="at least"):
        sa.SensitivityPlan(samples=sa.MIN_SOBOL_SAMPLES - 1)
    plan = sa.SensitivityPlan(samples=8, loads_N=[300, 500])
    rows, names = plan.design()
    assert rows.shape == (8 * (len(names) + 2), len(names)) and names == list(sa.DEFAULT_BOUNDS)
    sweep = plan.sweep_plan(chunk_points=16)
    assert len(sweep.cases) == rows.shape[0] and sweep.loads_N == (300.0, 500.0) and sweep.chunk_points == 16
    assert sweep.grid_Hz == sa.GRID_HZ and sweep.refine_points == sa.REFINE_POINTS


def test_the_indices_find_the_factor_the_output_depends_on():
    plan = sa.SensitivityPlan(samples=256, loads_N=[500.0])
    samples = synthetic_samples(plan, lambda t: 3.0 * t["stack_length"] + 0.3 * t["thread_lead"])
    res = sa.analyse(plan, samples, n_boot=20)
    assert res.unusable == 0 and res.n_designs == len(samples)
    top = res.top(500.0, k=2)
    assert list(top["factor"]) == ["stack_length", "thread_lead"]
    by = res.indices.set_index("factor")
    assert by.loc["stack_length", "ST"] > 0.9 and by.loc["stator_diameter", "ST"] < 0.02
    # an additive output: first-order and total indices agree and sum to one
    assert by["S1"].sum() == pytest.approx(1.0, abs=0.1) and by["ST"].sum() == pytest.approx(1.0, abs=0.1)


def test_a_point_without_a_usable_run_counts_as_no_power():
    plan = sa.SensitivityPlan(samples=8, loads_N=[300.0, 500.0])
    samples = synthetic_samples(plan, lambda t: t["stack_length"])
    samples.loc[[2, 7], plan.power_density_columns()[1]] = np.nan
    res = sa.analyse(plan, samples, n_boot=5)
    assert res.unusable == 2
    assert set(res.indices["load_N"]) == {300.0, 500.0} and len(res.indices) == 2 * len(sa.DEFAULT_BOUNDS)
    # a point whose status is not a usable run's counts as no power, whatever speed it carries
    samples["status_300N"], samples["status_500N"] = "ok", "ok"
    samples.loc[[4], "status_300N"] = "start_dependent"
    samples.loc[[5], "status_300N"] = "not_steady"
    samples.loc[[2], "status_500N"] = "clearance"
    flagged = sa.analyse(plan, samples, n_boot=5)
    assert flagged.unusable == 3
    power = flagged.power_density()
    assert power[4, 0] == 0.0 and power[2, 1] == 0.0
    assert power[5, 0] == samples[plan.power_density_columns()[0]].iloc[5] > 0.0


def test_a_load_where_no_design_moves_has_undefined_indices_and_says_so(tmp_path, capsys):
    import warnings

    plan = sa.SensitivityPlan(samples=8, loads_N=[300.0, 7000.0])
    samples = synthetic_samples(plan, lambda t: t["stack_length"])
    # nothing moves at 7000 N (the top of the load range): every point counts as no power
    samples[plan.power_density_columns()[1]] = np.nan
    with warnings.catch_warnings():
        warnings.simplefilter("error")  # no division by a zero variance
        res = sa.analyse(plan, samples, n_boot=20)
    at = res.indices[res.indices["load_N"] == 7000.0]
    assert at[["S1", "ST", "S1_ci", "ST_ci"]].isna().all().all()
    assert res.indices[res.indices["load_N"] == 300.0]["ST"].notna().all()
    assert res.constant_loads() == [7000.0]
    path = tmp_path / "sens"
    path.mkdir()
    samples.to_csv(path / "samples.csv", index=False, float_format="%.6g")
    assert main(["sensitivity", "--out", str(path), "--samples", "8", "--loads", "300,7000", "--reanalyse"]) == 0
    out = capsys.readouterr().out
    assert "7000 N: no design gave a usable run (each counts as 0 W/kg): no index is defined" in out, out


def test_a_samples_table_is_read_back_only_for_its_own_designs(tmp_path):
    plan = sa.SensitivityPlan(samples=8, loads_N=[500.0])
    path = tmp_path / "samples.csv"
    synthetic_samples(plan, lambda t: t["stack_length"]).to_csv(path, index=False, float_format="%.6g")
    back = sa.read_samples(plan, path)
    assert len(back) == 8 * 10
    with pytest.raises(ValueError, match="other designs"):
        sa.read_samples(sa.SensitivityPlan(samples=8, loads_N=[500.0], seed=1), path)
    with pytest.raises(ValueError, match="lacks the columns power_density_W_per_kg_300N"):
        sa.read_samples(sa.SensitivityPlan(samples=8, loads_N=[300.0]), path)


def test_the_command_writes_its_tables_and_reanalyses_them_alike(tmp_path, capsys):
    out = tmp_path / "sens"
    common = ["sensitivity", "--out", str(out), "--samples", "8", "--loads", "500", "--frequencies", "110,150",
              "--refine-points", "0", "--settle", "0.02", "--measure-periods", "2", "--start", "rest",
              "--settle-taus", "0", "--workers", "1"]
    assert main(common) == 0
    first = capsys.readouterr().out
    assert "sensitivity: 80 designs x 1 loads" in first and "  500 N: " in first
    samples = pd.read_csv(out / "samples.csv")
    assert {"power_density_W_per_kg_500N", "best_frequency_Hz_500N", "status_500N", "mass_kg"} <= set(samples)
    table = pd.read_csv(out / "sensitivity.csv")
    assert list(pd.read_csv(out / "sensitivity.csv").columns) == ["load_N", "factor", "S1", "S1_ci", "ST", "ST_ci"]
    assert (out / "sensitivity.png").stat().st_size > 1000 and not (out / ".chunks").exists()
    assert main([*common, "--reanalyse"]) == 0
    again = pd.read_csv(out / "sensitivity.csv")  # from samples.csv's six digits: the same to rounding
    assert list(again["factor"]) == list(table["factor"])
    np.testing.assert_allclose(again[["S1", "ST"]].to_numpy(), table[["S1", "ST"]].to_numpy(), atol=2e-3)
