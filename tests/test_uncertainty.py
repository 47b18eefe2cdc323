"""Uncertainty bands: the draw, the findings' checks, the bands and the command (tiny runs only)."""

import csv
import inspect
import math
import re
from pathlib import Path

import numpy as np
import pytest

from jaxworm.physics import design, geometry, stack
from jaxworm.studies.analyses import uncertainty as unc

README = Path(__file__).resolve().parents[1] / "results" / "README.md"


def test_every_estimate_and_fit_of_the_design_has_a_range_with_a_source():
    src = inspect.getsource(design.Design)
    marked = set()
    for line in src.splitlines():
        m = re.match(r"\s+(\w+): float = ", line)
        if m and ("[est.]" in line or "# fit" in line):
            marked.add(m.group(1))
    assert len(marked) > 30
    table = {e.field: e for e in unc.ESTIMATES}
    missing = sorted(marked - set(table))
    assert not missing, f"estimates without a range: {missing}"
    for e in unc.ESTIMATES:
        assert e.source and 0.0 <= e.low <= e.high, e.field
        assert e.field in {f for f in design.Design.__dataclass_fields__}, e.field


def test_draw_needs_a_power_of_two():
    with pytest.raises(ValueError, match="power of two"):
        unc.draw(6)


def test_draw_is_balanced_in_every_range_and_closed_on_the_measurements():
    n = 8
    models = unc.draw(n, seed=3)
    ranges = unc.drawn_ranges()
    for e in ranges:
        values = np.array([float(getattr(m, e.field)) for m in models])
        if e.relative_to is not None:
            values = values / np.array([float(getattr(m, e.relative_to)) for m in models])
        assert np.all(values >= e.low * (1 - 1e-12)) and np.all(values <= e.high * (1 + 1e-12)), e.field
        # scrambled Sobol' with N = 2^k: one point in each of the N equal strata of every margin
        u = np.log(values / e.low) / np.log(e.high / e.low)
        assert sorted(np.floor(u * n).astype(int)) == list(range(n)), e.field
    for m in models:
        assert float(geometry.total_mass_kg(m)) >= design.PROTOTYPE_MASS_KG - 1e-9
        if m.misc_mass_kg > 0:
            assert float(geometry.total_mass_kg(m)) == pytest.approx(design.PROTOTYPE_MASS_KG)
        area = float(stack.ring_area_m2(m.stack_outer_diameter_m, m.stack_diameter_ratio))
        assert m.stack_blocked_stress_Pa * area == pytest.approx(unc.BLOCKED_FORCE_N)
        assert m.husm_rated_torque_Nm < m.husm_stall_torque_Nm
        assert m.husm_rated_speed_rpm < m.husm_free_speed_rpm
    # a different seed scrambles differently
    other = unc.draw(n, seed=4)
    assert any(a.stack_length_m != b.stack_length_m for a, b in zip(models, other))


def _pd(finding, values):
    """A model's power densities for one finding: baseline 1.0 everywhere, ``values[(v, load)]`` else."""
    out = {(None, 1.0, f): 1.0 for f in unc.STUDY_LOADS_N}
    for (v, load), x in values.items():
        out[(finding.factor, v, load)] = x
    return out


def test_findings_checks_read_the_right_runs():
    by_fig = {f.figure: f for f in unc.FINDINGS}
    housing = by_fig["12a"]
    falls = {(0.7, f): 1.2 for f in unc.STUDY_LOADS_N} | {(1.5, f): 0.8 for f in unc.STUDY_LOADS_N}
    rises = {(0.7, f): 0.8 for f in unc.STUDY_LOADS_N} | {(1.5, f): 1.2 for f in unc.STUDY_LOADS_N}
    assert unc.evaluate_finding(housing, _pd(housing, falls)) == 1.0
    assert unc.evaluate_finding(housing, _pd(housing, rises)) == 0.0
    broken = dict(falls)
    broken[(1.5, 500.0)] = np.nan
    assert math.isnan(unc.evaluate_finding(housing, _pd(housing, broken)))
    tube = by_fig["12c"]
    assert unc.evaluate_finding(tube, _pd(tube, {("2A12", f): 1.33 for f in unc.STUDY_LOADS_N})) == 1.0
    assert unc.evaluate_finding(tube, _pd(tube, {("2A12", f): 1.10 for f in unc.STUDY_LOADS_N})) == 0.0
    stator = by_fig["15"]
    vals = {(0.75, f): 1.1 for f in unc.STUDY_LOADS_N} | {(1.3, f): 0.9 for f in unc.STUDY_LOADS_N}
    assert unc.evaluate_finding(stator, _pd(stator, vals)) == 0.0  # 700 N does not rise with 1.3x
    vals[(1.3, 700.0)] = 1.05
    assert unc.evaluate_finding(stator, _pd(stator, vals)) == 1.0


def test_bands_are_percentiles_over_the_models_and_skip_unusable_runs():
    runs = [{"model": i, "factor": "", "value": 1.0, "load_N": 500.0, "speed_mm_s": float(i),
             "power_density_W_per_kg": 0.1 * i} for i in range(101)]
    runs.append({"model": 101, "factor": "", "value": 1.0, "load_N": 500.0, "speed_mm_s": np.nan,
                 "power_density_W_per_kg": np.nan})
    (row,) = unc.bands_from_runs(runs, (500.0,))
    assert (row["speed_p5_mm_s"], row["speed_p50_mm_s"], row["speed_p95_mm_s"]) == pytest.approx((5, 50, 95))
    assert row["power_density_p95_W_per_kg"] == pytest.approx(9.5)
    assert unc.band_contains([row], 500.0, 1.34) and not unc.band_contains([row], 500.0, 9.9)


def _readme_figures():
    text = README.read_text()
    # the rows of the findings table start with the figure: "| 11, coupler wire ..." or "| 12a |"
    return re.findall(r"^\|\s*(?:Fig\.\s*)?(1[1-5][a-c]?)\b[,| ]", text, flags=re.M)


def test_a_finding_for_every_section_5_row_of_the_results():
    figures = _readme_figures()
    assert len(figures) >= 9
    assert set(figures) <= {f.figure for f in unc.FINDINGS}


def test_uncertainty_command_writes_its_files_and_resumes(tmp_path, capsys, monkeypatch):
    from jaxworm.cli import main
    from jaxworm.engine.plans import RunConfig

    out = tmp_path / "unc"
    assert main(["uncertainty", "--samples", "3", "--out", str(out)]) == 2
    assert main(["uncertainty", "--samples", "16", "--out", str(out)]) == 2  # fewer than MIN_SAMPLES
    assert "at least 32" in capsys.readouterr().err
    monkeypatch.setattr(unc, "MIN_SAMPLES", 2)  # two models are enough to test the files and the resume
    # a run stopped after its first chunk, with the settings of the command below, leaves that chunk
    with pytest.raises(KeyboardInterrupt):
        unc.study(2, config=RunConfig(n_measure=2), grid_Hz=(100.0, 200.0), refine_points=0, chunk_points=64,
                  store=out / ".chunks", stop_after=1)
    assert len(list((out / ".chunks").glob("chunk_*.npz"))) == 1
    capsys.readouterr()
    rc = main(["uncertainty", "--samples", "2", "--out", str(out), "--measure-periods", "2",
               "--frequencies", "100,200", "--refine", "0", "--workers", "1", "--chunk-points", "64"])
    assert rc == 0
    printed = capsys.readouterr().out
    assert "1 of 2 chunks resumed" in printed and "simulated steps" in printed and "wall time" in printed
    assert not (out / ".chunks").exists()  # discarded once every file is written
    assert (out / "manifest.json").is_file() and not (out / "INCOMPLETE").exists()
    with open(out / "bands.csv") as fh:
        rows = list(csv.DictReader(fh))
    assert tuple(rows[0]) == unc.BAND_COLUMNS
    assert [float(r["load_N"]) for r in rows] == list(unc.BAND_LOADS_N)
    with open(out / "bands_all.csv") as fh:
        assert tuple(next(csv.DictReader(fh))) == unc.BAND_COLUMNS
    with open(out / "bands_weighted.csv") as fh:
        assert tuple(next(csv.DictReader(fh))) == unc.BAND_COLUMNS
    with open(out / "findings.csv") as fh:
        found = list(csv.DictReader(fh))
    assert tuple(found[0]) == unc.FINDING_COLUMNS
    assert {r["figure"] for r in found} >= set(_readme_figures())
    for r in found:
        x = float(r["fraction_holding"])
        assert math.isnan(x) or 0.0 <= x <= 1.0
    with open(out / "runs.csv") as fh:
        runs = list(csv.DictReader(fh))
    assert tuple(runs[0]) == ("model", "factor", "value", "load_N", "speed_mm_s", "power_density_W_per_kg", "status",
                              "buildable", "binding_limit")
    n_cases = len(unc.sweep_cases())
    assert len(runs) == 2 * (len(unc.BAND_LOADS_N) + (n_cases - 1) * len(unc.STUDY_LOADS_N))
    assert {int(r["status"]) for r in runs} <= set(range(-1, 6))
    with open(out / "samples.csv") as fh:
        samples = list(csv.DictReader(fh))
    assert len(samples) == 2 and tuple(samples[0])[0] == "model"
    assert set(unc.MEASURED_POINTS) | {"weight"} <= set(samples[0])
    assert sum(float(r["weight"]) for r in samples) == pytest.approx(1.0)
    fields = [e.field for e in unc.drawn_ranges()] + ["misc_mass_kg"]
    for row, model in zip(samples, unc.draw(2), strict=True):  # the models the runs were made with
        assert [float(row[f]) for f in fields] == pytest.approx([float(getattr(model, f)) for f in fields], rel=1e-5)
    assert (out / "bands.png").stat().st_size > 0


def test_only_models_that_reproduce_the_measured_speed_count():
    load, lo, hi = unc.CONDITION
    runs = [{"model": i, "factor": "", "value": 1.0, "load_N": load, "speed_mm_s": v, "power_density_W_per_kg": 1.0}
            for i, v in enumerate([lo - 0.1, lo + 0.1, hi - 0.1, hi + 0.1, np.nan])]
    runs.append({"model": 5, "factor": "stack_length", "value": 1.3, "load_N": load, "speed_mm_s": 2.0,
                 "power_density_W_per_kg": 1.0})
    assert unc.consistent_models(runs) == [1, 2]
