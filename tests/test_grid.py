"""Multi-factor grids: specs and their errors, product and sampled designs, the budget, a tiny grid run
with its Parquet/CSV provenance, the grid report on a table whose effects are known, and specs by name."""

import dataclasses
import itertools
import json
import subprocess
import sys
from pathlib import Path

import numpy as np
import pandas as pd
import pytest

from jaxworm.physics import factors as fct
from jaxworm.studies.analyses import grid_report as gr
from jaxworm.studies.sweeps.sweep_spec import (
    GRID_RESULT_COLUMNS,
    GridSpec,
    SpecError,
    SweepSpec,
    find_spec,
    load_spec,
    parse_spec,
)

ROOT = Path(__file__).resolve().parents[1]

GRID = {"loads_N": [300, 500], "factors": {"stack_length": [0.8, 1.0, 1.2], "tube_material": ["45_steel", "2A12"],
                                           "thread_lead": {"start": 0.8, "stop": 1.2, "num": 3}}}


def test_grid_spec_is_the_product():
    spec = parse_spec(dict(GRID, fixed={"stator_diameter": 0.9}), "g.toml")
    assert isinstance(spec, GridSpec) and spec.n_designs == spec.full_size == 18
    # factors in the paper's order, whatever the file's
    assert [f for f, _ in spec.factors] == ["tube_material", "thread_lead", "stack_length"]
    d = spec.designs()
    assert list(d) == list(fct.FACTOR_NAMES) and all(v.shape == (18,) for v in d.values())
    combos = set(zip(d["stack_length"], d["tube_material"], d["thread_lead"]))
    assert combos == set(itertools.product([0.8, 1.0, 1.2], ["45_steel", "2A12"], [0.8, 1.0, 1.2]))
    assert np.all(d["stator_diameter"] == 0.9) and np.all(d["nut_diameter"] == 1.0)
    cases = spec.cases()
    assert len(cases) == 18 and len({c.key() for c in cases}) == 18
    assert dict(cases[5].factors).get("stator_diameter") == 0.9
    assert cases[5].material == d["tube_material"][5]


def test_one_factor_specs_are_unchanged():
    spec = parse_spec({"factor": "stack_length", "values": [0.5, 1.0], "loads_N": [300]}, "x.toml")
    assert isinstance(spec, SweepSpec) and [c.value for c in spec.cases()] == [0.5, 1.0]


@pytest.mark.parametrize("change, key", [
    ({"factors": {"stack_lenght": [1.0]}}, "factors.stack_lenght"),
    ({"factors": {"stack_length": [1.0, -0.5]}}, "factors.stack_length[1]"),
    ({"factors": {"stack_length": [1.0, 1.0]}}, "factors.stack_length"),
    ({"factors": {"stack_length": {"start": 1.0, "stop": 0.5, "num": 3}}}, "factors.stack_length.stop"),
    ({"factors": {"tube_material": ["2A12", "wood"]}}, "factors.tube_material[1]"),
    ({"factors": {}}, "factors"),
    ({"factor": "stack_length"}, "factors"),
    ({"fixed": {"stack_length": 1.1}}, "fixed.stack_length"),
    ({"material": "2A12"}, "material"),
    ({"design": {"kind": "random"}}, "design.kind"),
    ({"design": {"kind": "sobol"}}, "design.n"),
    ({"design": {"kind": "sobol", "n": 48}}, "design.n"),
    ({"design": {"kind": "subset", "n": 19}}, "design.n"),
    ({"design": {"kind": "full", "n": 4}}, "design.n"),
    ({"design": {"kind": "lhs", "n": 8, "seed": -1}}, "design.seed"),
    ({"design": {"kind": "lhs", "n": 8, "sed": 1}}, "design.sed"),
    ({"loads_N": [300, -1]}, "loads_N[1]"),
    ({"frequencies": {"grid_Hz": [100]}}, "frequencies"),
    ({"values": [1.0]}, "values"),
])
def test_bad_grid_spec_names_the_key(change, key):
    with pytest.raises(SpecError) as err:
        parse_spec(dict(GRID, **change), "bad.toml")
    assert f"bad.toml: {key}:" in str(err.value)


def test_error_names_the_value(tmp_path):
    f = tmp_path / "g.toml"
    f.write_text('loads_N = [500]\n[factors]\nstack_length = [1.0, "long"]\n')
    with pytest.raises(SpecError, match=r"g.toml: factors.stack_length\[1\]: must be a number, got 'long'"):
        load_spec(f)


def test_sampled_designs():
    spec = parse_spec(dict(GRID, design={"kind": "sobol", "n": 64, "seed": 3}), "s.toml")
    d = spec.designs()
    assert spec.n_designs == 64 and d["stack_length"].shape == (64,)
    assert d["stack_length"].min() >= 0.8 and d["stack_length"].max() <= 1.2
    assert np.unique(d["stack_length"]).size == 64  # the ranges are sampled, not the levels
    # scrambled Sobol' points of a power of two fill each half of a dimension equally: 32 per material
    assert sorted(pd.Series(d["tube_material"]).value_counts().tolist()) == [32, 32]
    again = parse_spec(dict(GRID, design={"kind": "sobol", "n": 64, "seed": 3}), "s.toml").designs()
    other = parse_spec(dict(GRID, design={"kind": "sobol", "n": 64, "seed": 4}), "s.toml").designs()
    assert np.array_equal(again["thread_lead"], d["thread_lead"])
    assert not np.array_equal(other["thread_lead"], d["thread_lead"])

    lhs = parse_spec(dict(GRID, design={"kind": "lhs", "n": 30}), "l.toml").designs()
    for name in ("stack_length", "thread_lead"):  # one point in each of 30 equal bins of the range
        bins = np.floor((lhs[name] - 0.8) / 0.4 * 30).astype(int)
        assert sorted(bins) == list(range(30))


def test_subset_of_the_product():
    spec = parse_spec(dict(GRID, design={"kind": "subset", "n": 7, "seed": 1}), "s.toml")
    d = spec.designs()
    full = parse_spec(GRID, "f.toml").designs()
    rows = list(zip(d["stack_length"], d["tube_material"], d["thread_lead"]))
    every = list(zip(full["stack_length"], full["tube_material"], full["thread_lead"]))
    assert len(set(rows)) == 7 and set(rows) <= set(every)
    assert rows == sorted(rows, key=every.index)  # kept in product order


def test_grid9_spec():
    spec = load_spec(find_spec("grid9"))
    assert isinstance(spec, GridSpec) and spec.n_designs == 3**8 * 4 == 26244
    assert spec.loads_N == (300.0, 500.0, 700.0)
    levels = dict(spec.factors)
    assert set(levels) == set(fct.FACTOR_NAMES) and set(levels["tube_material"]) == set(fct.MATERIAL_NAMES)
    for name in fct.CONTINUOUS_FACTORS:
        assert len(levels[name]) == 3 and 1.0 in levels[name]
    d = spec.designs()
    for mat in fct.MATERIAL_NAMES:  # every design inside every physical limit
        sel = d["tube_material"] == mat
        assert fct.check_factors({k: d[k][sel] for k in fct.CONTINUOUS_FACTORS}, mat) == []
    proto = np.all([d[k] == 1.0 for k in fct.CONTINUOUS_FACTORS], axis=0) & (d["tube_material"] == "45_steel")
    assert proto.sum() == 1


def test_budget_counts_and_scales():
    from jaxworm.studies.sweeps import sweep as sw
    from jaxworm.studies.sweeps.budget import sweep_estimate

    def run_budget(*args):
        return sweep_estimate("grid", *args).as_dict()

    spec = parse_spec({"loads_N": [500], "factors": {"stack_length": [0.8, 1.2], "thread_lead": [1.0, 3.0]}}, "b")
    cfg = sw.SWEEP_CONFIG
    one = run_budget(spec.cases(), [500.0], "push", (100.0, 200.0), 2, cfg, None)
    two = run_budget(spec.cases(), [300.0, 500.0], "push", (100.0, 200.0), 2, cfg, None)
    assert one["designs"] == 4 and one["points"] == 4 and two["points"] == 8
    assert one["feasible_share"] == 0.5  # a lead of 3.0 loses self-locking: never simulated
    assert one["runs"] == 2 * (2 + 2 + 1)  # two frequencies, two refining runs and the cold check
    unchecked = run_budget(spec.cases(), [500.0], "push", (100.0, 200.0), 2, dataclasses.replace(cfg, confirm=False),
                           None)
    assert unchecked["runs"] == 2 * (2 + 2) and unchecked["estimated_steps"] < one["estimated_steps"]
    assert two["estimated_steps"] == pytest.approx(2 * one["estimated_steps"]) and one["estimated_steps"] > 0
    longer = run_budget(spec.cases(), [500.0], "push", (100.0, 200.0), 2, dataclasses.replace(cfg, n_measure=8), None)
    assert longer["estimated_steps"] > one["estimated_steps"]


# --- a tiny grid through the command line: Parquet and CSV with provenance ----------------------------

TINY_SPEC = """name = "tiny"
loads_N = [500]
[factors]
stack_length = [0.8, 1.2]
tube_material = ["45_steel", "2A12"]
[frequencies]
grid_Hz = [120, 180]
refine_points = 0
[run]
settle_s = 0.01
n_measure = 2
settle_taus = 0
"""


@pytest.fixture(scope="module")
def tiny_run(tmp_path_factory):
    from jaxworm.cli import main

    folder = tmp_path_factory.mktemp("grid")
    spec = folder / "tiny.toml"
    spec.write_text(TINY_SPEC)
    pq, csv = folder / "tiny.parquet", folder / "tiny.csv"
    for out in (pq, csv):
        assert main(["sweep", str(spec), "--out", str(out), "--workers", "1", "--chunk-points", "2"]) == 0
    return spec, pq, csv


def test_tiny_grid_table_and_parquet_metadata(tiny_run):
    import pyarrow.parquet as pq_

    from jaxworm.io.tables import read_table

    spec, pq, csv = tiny_run
    frame, meta = read_table(pq)
    assert list(frame.columns) == [*fct.FACTOR_NAMES, *GRID_RESULT_COLUMNS]
    assert len(frame) == 4 and set(frame["status"]) <= {"ok", "not_steady"}
    assert set(zip(frame["stack_length"], frame["tube_material"])) == set(
        itertools.product([0.8, 1.2], ["45_steel", "2A12"]))
    assert np.all(frame["nut_diameter"] == 1.0) and np.all(frame["load_N"] == 500.0)
    # every design's limits (jaxworm.physics.limits): these four can be built
    assert frame["buildable"].dtype == bool and frame["buildable"].all()
    assert (frame["binding_limit"] == "").all() and (frame["min_margin"] > 0).all()
    np.testing.assert_allclose(frame["power_W"], frame["load_N"] * frame["speed_mm_s"] * 1e-3)
    np.testing.assert_allclose(frame["power_density_W_per_kg"], frame["power_W"] / frame["mass_kg"])
    lighter = frame.set_index(["stack_length", "tube_material"])["mass_kg"]
    assert lighter[(0.8, "2A12")] < lighter[(0.8, "45_steel")]
    raw = json.loads(pq_.read_schema(pq).metadata[b"jaxworm"])  # the key itself, as the issue asks
    assert raw == meta
    import jax

    import jaxworm

    assert meta["jaxworm_version"] == jaxworm.__version__ and meta["jax_version"] == jax.__version__
    assert meta["numpy_version"] == np.__version__ and meta["device"]["platform"] == jax.devices()[0].platform
    assert meta["spec"]["factors"] == {"tube_material": ["45_steel", "2A12"], "stack_length": [0.8, 1.2]}
    assert meta["spec"]["source"] == str(spec) and meta["seed"] == 0 and meta["time_utc"]
    assert meta["settings"]["run_config"]["n_measure"] == 2 and meta["settings"]["frequency_grid_Hz"] == [120, 180]
    assert meta["settings"]["settling"] is None and meta["budget"]["designs"] == 4


def test_tiny_grid_csv_has_a_sidecar(tiny_run):
    from jaxworm.io.tables import read_table, sidecar_path

    _, pq, csv = tiny_run
    assert sidecar_path(csv).is_file()
    a, meta = read_table(csv)
    b, _ = read_table(pq)
    assert meta["spec"]["name"] == "tiny"
    pd.testing.assert_frame_equal(a, b, rtol=1e-6, check_dtype=False)  # CSV writes 1.0 as 1


def test_grid_sweep_refuses_other_suffixes(tiny_run, tmp_path):
    spec, _, _ = tiny_run
    out = subprocess.run([sys.executable, "-m", "jaxworm", "sweep", str(spec), "--out", str(tmp_path / "t.json")],
                         cwd=ROOT, capture_output=True, text=True)
    assert out.returncode == 2 and ".parquet or .csv" in out.stderr and out.stderr.count("\n") == 1


# --- the report on a table whose effects are known -------------------------------------------------

def synthetic_table():
    """y = 2 a + b + 5 (a - 1)(c - 1) + 0.3 [2A12] + load / 1000 on a full 3 x 3 x 2 x 2 grid; c's levels
    are symmetric about 1, so c has no main effect, only its interaction with a."""
    rows = []
    for a, b, c, m, load in itertools.product([0.8, 1.0, 1.2], [0.7, 1.0, 1.5], [0.8, 1.2], ["45_steel", "2A12"],
                                             [300.0, 500.0]):
        y = 2 * a + b + 5 * (a - 1) * (c - 1) + (0.3 if m == "2A12" else 0.0) + load / 1000
        rows.append({"stack_length": a, "thread_lead": b, "stator_diameter": c, "tube_material": m, "load_N": load,
                     "best_frequency_Hz": 120.0, "power_density_W_per_kg": y, "status": "ok"})
    frame = pd.DataFrame(rows)
    for f in fct.CONTINUOUS_FACTORS:
        if f not in frame:
            frame[f] = 1.0
    bad = frame.iloc[[0]].copy()
    bad["power_density_W_per_kg"], bad["status"] = 99.0, "not_steady"  # must count for nothing
    return pd.concat([frame, bad], ignore_index=True)


def test_main_effects_are_the_known_ones():
    eff = gr.main_effects(synthetic_table())
    at = eff[eff["load_N"] == 300.0].set_index(["factor", "level"])["effect_W_per_kg"]
    assert at[("stack_length", 1.2)] == pytest.approx(0.4) and at[("stack_length", 0.8)] == pytest.approx(-0.4)
    assert at[("thread_lead", 1.5)] == pytest.approx(1.5 - np.mean([0.7, 1.0, 1.5]))
    assert at[("stator_diameter", 0.8)] == pytest.approx(0.0, abs=1e-12)
    assert at[("tube_material", "2A12")] == pytest.approx(0.15)
    assert set(eff["factor"]) == {"tube_material", "thread_lead", "stack_length", "stator_diameter"}
    assert eff.groupby(["load_N", "factor"])["n"].sum().eq(36).all()  # the not_steady row left out


def test_interactions_find_the_pair_that_does_not_add():
    table = gr.interactions(synthetic_table(), threshold=0.05)
    at = table[table["load_N"] == 500.0]
    pair = at[(at["factor_a"] == "stack_length") & (at["factor_b"] == "stator_diameter")].iloc[0]
    # SS_ac / (SS_a + SS_c + SS_ac) = 25 E(a-1)^2 E(c-1)^2 / (4 E(a-1)^2 + 25 E(a-1)^2 E(c-1)^2) = 0.2
    assert pair["share"] == pytest.approx(0.2) and not pair["adds"]
    others = at.drop(pair.name)
    assert others["adds"].all() and others["share"].max() < 1e-12
    assert len(at) == 6  # every pair of the four varying factors


def test_report_best_designs_and_the_optimum(tmp_path):
    frame = synthetic_table()
    optimum = {"problem": {"load_N": 500.0},
               "optimum": {"factors": {"stack_length": 1.25, "thread_lead": 1.4, "stator_diameter": 0.85},
                           "material": "2A12", "power_density_W_per_kg": 5.5}}
    opt_file = tmp_path / "opt.json"
    opt_file.write_text(json.dumps(optimum))
    rep = gr.grid_report(frame, tmp_path / "rep", optimum=opt_file, top=3)
    best = rep.best[rep.best["load_N"] == 500.0]
    assert list(best["rank"]) == [1, 2, 3] and best["status"].eq("ok").all()
    top = best.iloc[0]  # 2 a + b + 5 (a-1)(c-1) is largest at a = 1.2, b = 1.5, c = 1.2, 2A12
    assert (top["stack_length"], top["thread_lead"], top["stator_diameter"], top["tube_material"]) == (
        1.2, 1.5, 1.2, "2A12")
    assert top["power_density_W_per_kg"] == pytest.approx(2.4 + 1.5 + 0.2 + 0.3 + 0.5)
    assert len(rep.best_by_material) == 4 and set(rep.best_by_material["tube_material"]) == {"45_steel", "2A12"}
    c = rep.comparison
    assert c["grid_best_power_density_W_per_kg"] == pytest.approx(4.9)
    assert c["optimum_gain_percent"] == pytest.approx(100 * (5.5 / 4.9 - 1))
    assert c["optimum_beats_grid"] and c["same_material"]
    assert c["grid_best_in_optimum_material_W_per_kg"] == pytest.approx(4.9)
    # the stator: raised in the grid's best, lowered by the optimum -- another family
    assert not c["same_family"] and c["factors_same_side"] == 7
    assert c["outside_grid"] == ["stack_length"]  # 1.25 beyond the grid's 1.2; the held factors are not "outside"
    assert c["held_in_grid"] == ["coupler_wire_diameter", "housing_thickness", "nut_support_thickness",
                                 "nut_diameter", "stack_diameter"]
    assert "--set stack_length=1.2" in c["grid_best_settings"] and "tube_material=2A12" in c["grid_best_settings"]
    for name in ("main_effects.csv", "interactions.csv", "best_designs.csv", "best_by_material.csv",
                 "comparison.json", "report.md"):
        assert (tmp_path / "rep" / name).stat().st_size > 0
    meta = json.loads((tmp_path / "rep" / "interactions.csv.meta.json").read_text())
    assert meta["settings"]["threshold"] == 0.05 and meta["settings"]["top"] == 3 and meta["jaxworm_version"]
    from jaxworm.plots import grid as figures

    figures.main_effects(rep.main_effects, tmp_path / "rep" / "main_effects.png")
    figures.interactions(rep.interactions, tmp_path / "rep" / "interactions.svg")
    assert (tmp_path / "rep" / "main_effects.png").read_bytes()[:4] == b"\x89PNG"
    svg = (tmp_path / "rep" / "interactions.svg").read_text()
    assert svg.lstrip().startswith("<?xml") and "<svg" in svg and "dc:date" not in svg


def test_report_picks_the_best_buildable_and_counts_what_each_limit_excludes(tmp_path):
    frame = synthetic_table()
    # mark the best design of every load (and all its loads' rows: limits are a design's) unbuildable
    best = (frame["stack_length"] == 1.2) & (frame["thread_lead"] == 1.5) & (frame["stator_diameter"] == 1.2)
    frame["buildable"] = ~best
    frame["binding_limit"] = np.where(best, "screw_buckling", "")
    frame["min_margin"] = np.where(best, -0.1, 0.05)
    frame["nearest_limit"] = np.where(best, "screw_buckling", "stator_in_casing")
    frame["violated_limits"] = np.where(best & (frame["tube_material"] == "2A12"), "screw_buckling;coupler_wire_stress",
                                        np.where(best, "screw_buckling", ""))
    rep = gr.grid_report(frame, tmp_path / "rep", top=3)
    assert rep.best["buildable"].all() and rep.best_by_material["buildable"].all()
    assert not (rep.best["stack_length"].eq(1.2) & rep.best["thread_lead"].eq(1.5)
                & rep.best["stator_diameter"].eq(1.2)).any()
    per_load = frame[frame["load_N"] == frame["load_N"].min()]
    assert rep.designs == len(per_load) and rep.buildable_designs == int((~best[per_load.index]).sum())
    counts = rep.limits.set_index("limit")
    n_best = int(best[per_load.index].sum())
    assert counts.loc["screw_buckling", "violated"] == n_best and counts.loc["screw_buckling", "binding"] == n_best
    assert counts.loc["coupler_wire_stress", "violated"] == n_best // 2
    assert counts.loc["coupler_wire_stress", "binding"] == 0
    text = (tmp_path / "rep" / "report.md").read_text()
    assert "## What the limits exclude" in text and "Best buildable designs per load" in text
    assert "`jaxworm check --load 500" in text
    assert (tmp_path / "rep" / "limits.csv").is_file()


def test_grid_report_command(tmp_path):
    from jaxworm.cli import main
    from jaxworm.io.tables import write_table

    write_table(synthetic_table(), tmp_path / "g.parquet", {"run": {"points": 4, "chunk_workers": {"0": "w:123"}}})
    assert main(["grid-report", str(tmp_path / "g.parquet"), "--out", str(tmp_path / "r")]) == 0
    assert "stack_length" in (tmp_path / "r" / "report.md").read_text()
    assert (tmp_path / "r" / "main_effects.png").is_file() and (tmp_path / "r" / "interactions.png").is_file()
    meta = json.loads((tmp_path / "r" / "main_effects.csv.meta.json").read_text())
    assert meta["source_provenance"]["run"] == {"points": 4}  # which worker took which chunk is no provenance
    assert main(["grid-report", str(tmp_path / "g.parquet"), "--out", str(tmp_path / "v"), "--format", "pdf",
                 "--dpi", "200"]) == 0
    assert (tmp_path / "v" / "interactions.pdf").read_bytes()[:5] == b"%PDF-"
    write_table(pd.DataFrame({"x": [1.0]}), tmp_path / "bad.csv", {})
    assert main(["grid-report", str(tmp_path / "bad.csv"), "--out", str(tmp_path / "r2")]) == 2


# --- the explorer's reading of every kind of result ------------------------------------------------

def test_explorer_reads_sweeps_samples_and_grids():
    from jaxworm.plots.explorer import explorer_table, page_data

    sweep = pd.read_csv(ROOT / "results" / "study" / "fig14b.csv")
    t = explorer_table(sweep)
    assert "stack_length" in t and len(t) == len(sweep) and "factor" not in t
    stacked = explorer_table(pd.concat([sweep, pd.read_csv(ROOT / "results" / "study" / "fig15.csv")]))
    assert {"stack_length", "stator_diameter"} <= set(stacked)
    assert stacked["stator_diameter"].eq(1.0).sum() >= len(sweep)
    samples = pd.read_csv(ROOT / "results" / "sensitivity" / "samples.csv")
    t = explorer_table(samples)
    assert len(t) == 3 * len(samples) and sorted(t["load_N"].unique()) == [300.0, 500.0, 700.0]
    data = page_data(t, "s")
    assert [a["key"] for a in data["columns"]][:8] == list(fct.CONTINUOUS_FACTORS) and not data["has_prototype"]
    assert page_data(explorer_table(sweep), "w")["has_prototype"]  # stack_length 1.0 is the prototype
    grid = page_data(explorer_table(synthetic_table()), "g")
    assert not grid["has_prototype"]  # the stator never is 1.0 there
    assert [a["key"] for a in grid["columns"]][:4] == ["tube_material", "thread_lead", "stack_length",
                                                        "stator_diameter"]
    # uncertainty's runs: a drawn model's number, then a factor and its value per run ("" for the prototype)
    runs = pd.DataFrame({"model": [0, 0, 1, 1], "factor": ["", "stack_length", "", "stack_length"],
                         "value": [1.0, 1.4, 1.0, 1.4], "load_N": 500.0, "speed_mm_s": [2.0, 2.5, 1.8, 2.4],
                         "power_density_W_per_kg": [1.2, 1.5, 1.1, 1.4], "status": "ok"})
    t = explorer_table(runs)
    assert list(t["stack_length"]) == [1.0, 1.4, 1.0, 1.4]
    data = page_data(t, "u")
    assert [a["key"] for a in data["columns"] if a["axis"]] == ["stack_length", "model", "speed_mm_s",
                                                                 "power_density_W_per_kg"]
    assert data["by_load"]["500"]["prototype"] == [0, 2]  # the rows of every factor at 1.0
    with pytest.raises(ValueError, match="not a jaxworm result table"):
        explorer_table(pd.DataFrame({"x": [1]}))


# --- specs by name, shipped as package data ------------------------------------------------------

def test_specs_by_name_and_path(tmp_path):
    assert find_spec("fig14b") == find_spec("fig14b.toml") and find_spec("fig14b").parent.name == "specs"
    mine = tmp_path / "fig14b"
    mine.write_text('factor = "stack_length"\nvalues = [1.0]\nloads_N = [300]\n')
    assert find_spec(str(mine)) == mine  # a path that exists wins
    with pytest.raises(SpecError, match="grid9"):
        find_spec("fig99")
    out = subprocess.run([sys.executable, "-m", "jaxworm", "sweep", "fig99", "--out", str(tmp_path / "o.csv")],
                         cwd=tmp_path, capture_output=True, text=True)
    assert out.returncode == 2 and "no such sweep spec: fig99" in out.stderr


def test_package_data_covers_every_spec():
    try:
        import tomllib
    except ModuleNotFoundError:  # Python 3.10
        tomllib = pytest.importorskip("tomli")
    conf = tomllib.loads((ROOT / "pyproject.toml").read_text())
    globs = conf["tool"]["setuptools"]["package-data"]["jaxworm"]
    package = ROOT / "jaxworm"
    shipped = {p for g in globs for p in package.glob(g)}
    assert set((package / "studies" / "sweeps" / "specs").glob("*.toml")) <= shipped
    assert {p.stem for p in shipped} >= {"grid9", "fig11", "fig14b", "fig15"}


@pytest.mark.slow
def test_a_wheel_installed_in_a_fresh_venv_runs_a_sweep_by_name(tmp_path):
    # build a wheel (no build isolation: nothing from the network), install it (not editable) into a
    # fresh venv that sees the system's jax, numpy, ... and run the command from outside the checkout
    import os
    import shutil
    from importlib.metadata import PackageNotFoundError, version

    import jax
    import pyarrow.parquet as pq_
    from packaging.requirements import Requirement

    import jaxworm

    try:
        import tomllib
    except ModuleNotFoundError:  # Python 3.10
        tomllib = pytest.importorskip("tomli")
    needs = [Requirement(r) for r in tomllib.loads((ROOT / "pyproject.toml").read_text())["build-system"]["requires"]]
    for req in needs:  # without build isolation the build uses what is installed (the test extra brings it)
        try:
            have = version(req.name)
        except PackageNotFoundError:
            have = None
        assert have is not None and req.specifier.contains(have), f"building needs {req}, installed: {have}"
    src = tmp_path / "src"  # a copy of the checkout's package, so the build leaves nothing in the checkout
    shutil.copytree(ROOT / "jaxworm", src / "jaxworm", ignore=shutil.ignore_patterns("__pycache__"))
    for path in [ROOT / "pyproject.toml", ROOT / "README.md", *ROOT.glob("LICEN[CS]E*")]:
        shutil.copy(path, src / path.name)
    env = {k: v for k, v in os.environ.items() if k not in ("PYTHONPATH", "PYTHONHOME", "VIRTUAL_ENV")}
    env["PIP_NO_INDEX"] = "1"

    def run(*cmd, cwd=tmp_path):
        out = subprocess.run([str(c) for c in cmd], cwd=cwd, env=env, capture_output=True, text=True)
        assert out.returncode == 0, f"{cmd}: {out.stdout[-2000:]}{out.stderr[-2000:]}"
        return out.stdout

    dist = tmp_path / "dist"
    run(sys.executable, "-m", "pip", "wheel", "--no-deps", "--no-build-isolation", "-q", "-w", dist, ".", cwd=src)
    wheel = next(dist.glob("jaxworm-*.whl"))
    venv = tmp_path / "venv"
    run(sys.executable, "-m", "venv", "--without-pip", venv)
    py, exe = venv / "bin" / "python", venv / "bin" / "jaxworm"
    # The fresh venv sees the dependencies of the environment running this test (a venv, conda or the
    # system's interpreter alike) through a .pth file naming the folders jax and pip were imported from:
    # plain folders on sys.path, after the venv's own site-packages, whose .pth files are not run, so the
    # checkout's editable install there is not seen and the wheel's copy of jaxworm wins.
    import pip
    import pyarrow

    deps = sorted({str(Path(m.__file__).resolve().parents[1]) for m in (jax, pip, pyarrow)})
    (site_dir,) = {Path(p) for p in venv.glob("lib/python*/site-packages")}
    (site_dir / "_deps_of_the_test_environment.pth").write_text("\n".join(deps) + "\n")
    # pip, run by the venv's python, installs into the venv; --ignore-installed: the checkout's
    # editable install in the running environment is neither reused nor touched
    run(py, "-m", "pip", "install", "-q", "--no-deps", "--ignore-installed", wheel)
    elsewhere = tmp_path / "elsewhere"
    elsewhere.mkdir()
    code = ("import importlib.resources as r, jaxworm, jaxworm.studies.sweeps.sweep_spec as s; "
            "print(jaxworm.__file__); "
            "print(s.find_spec('fig14b')); print(' '.join(sorted(p.name for p in (r.files('jaxworm.studies.sweeps') "
            "/ 'specs').iterdir() if p.name.endswith('.toml'))))")
    where, spec_path, shipped = run(py, "-c", code, cwd=elsewhere).splitlines()[:3]
    site = str(venv / "lib")
    assert where.startswith(site) and spec_path.startswith(site)  # the wheel's copy won, not the checkout's
    assert shipped.split() == sorted(p.name for p in (ROOT / "jaxworm" / "studies" / "sweeps" / "specs").glob("*.toml"))
    assert run(exe, "--version", cwd=elsewhere).split()[-1] == jaxworm.__version__
    assert "usage: jaxworm study" in run(exe, "study", "--help", cwd=elsewhere)
    out = elsewhere / "F.parquet"  # the paper's spec by name, made small by the command's options
    run(exe, "sweep", "fig14b", "--out", out, "--start", "rest", "--settle", "0.01", "--settle-taus", "0",
        "--measure-periods", "2", "--workers", "1", "--no-plot", cwd=elsewhere)
    meta = json.loads(pq_.read_schema(out).metadata[b"jaxworm"])
    assert meta["jaxworm_version"] == jaxworm.__version__
    assert meta["jax_version"] == jax.__version__ and meta["numpy_version"] == np.__version__
    assert meta["spec"]["name"] == "fig14b" and meta["spec"]["source"] == spec_path
    run_config = meta["settings"]["run_config"]
    assert run_config["settle_s"] == 0.01 and run_config["n_measure"] == 2
    assert meta["settings"]["settling"] is None and meta["settings"]["workers"] == 1
    frame = pd.read_parquet(out)
    spec = load_spec(find_spec("fig14b"))  # the checkout's spec: the installed one has the same points
    assert len(frame) == len(spec.values) * len(spec.loads_N) and meta["spec"]["values"] == list(spec.values)


def test_grid_resumes_after_an_interruption(tiny_run, tmp_path):
    from jaxworm.io.tables import read_table
    from jaxworm.studies.sweeps import sweep as sw

    spec_file, pq, _ = tiny_run
    spec = load_spec(spec_file)
    kw = dict(grid=spec.grid_Hz, refine_points=spec.refine_points, config=spec.run_config(sw.SWEEP_CONFIG),
              settling=spec.settling(), chunk_points=1, workers=1, store=tmp_path / "parts")
    with pytest.raises(KeyboardInterrupt):
        sw.run_sweep(spec.cases(), spec.loads_N, spec.direction, stop_after=2, **kw)
    res = sw.run_sweep(spec.cases(), spec.loads_N, spec.direction, **kw)
    assert res.info["chunks_resumed"] == 2 and res.info["chunks_computed"] == 2
    whole, _ = read_table(pq)  # the uninterrupted run of the command line
    pd.testing.assert_frame_equal(spec.frame(res), whole)


def test_one_factor_sweep_as_parquet(tmp_path):
    from jaxworm.cli import main
    from jaxworm.io.tables import read_table
    from jaxworm.studies.sweeps.sweep import CSV_COLUMNS

    spec = tmp_path / "one.toml"
    spec.write_text('name = "one"\nfactor = "stack_length"\nvalues = [0.8, 1.2]\nloads_N = [500]\n'
                    + TINY_SPEC[TINY_SPEC.index("[frequencies]"):])
    out = tmp_path / "one.parquet"
    assert main(["sweep", str(spec), "--out", str(out), "--workers", "1", "--no-plot"]) == 0
    frame, meta = read_table(out)
    assert list(frame.columns) == list(CSV_COLUMNS) and list(frame["factor_value"]) == [0.8, 1.2]
    assert meta["spec"]["factor"] == "stack_length" and meta["settings"]["refine_points"] == 0


def test_explorer_page_data_is_compact_and_its_ticks_round():
    from jaxworm.plots.explorer import encode, nice_ticks, page_data, rounded

    assert nice_ticks(-0.0002, 4.6029) == (0.0, 5.0, [0.0, 1.0, 2.0, 3.0, 4.0, 5.0])
    assert nice_ticks(0.4368, 1.1407)[2] == [0.4, 0.6, 0.8, 1.0, 1.2]
    lo, hi, ticks = nice_ticks(50.0, 300.0)
    assert lo <= 50 and hi >= 300 and all(t == round(t) for t in ticks)
    assert list(rounded([0.8199999999999997, 1 / 3, np.nan, 0.0])[[0, 1, 3]]) == [0.82, 0.333333, 0.0]
    table = synthetic_table()
    data = page_data(table, "g")
    meta, block = encode(data)
    levels = {c["key"]: c for c in data["columns"]}
    assert levels["stack_length"]["kind"] == "level" and levels["stack_length"]["levels"] == [0.8, 1.0, 1.2]
    assert levels["tube_material"]["kind"] == "cat" and levels["tube_material"]["categories"][0] == "45_steel"
    assert levels["status"]["kind"] == "cat" and not levels["status"]["axis"]
    part = data["by_load"]["300"]["arrays"]
    assert part["stack_length"].dtype == np.uint8 and part["power_density_W_per_kg"].dtype == np.float32
    # a column of factor levels costs a byte a design, and the block is a small part of the row JSON
    import base64
    import gzip

    raw = gzip.decompress(base64.b64decode(block))
    assert len(raw) == json.loads(meta)["bytes"] < 8 * table.size
