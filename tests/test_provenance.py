"""One record of how every table was made, beside every CSV a command writes, and in every manifest.

The study runs for real on tiny specs (and writes SVG figures when asked); ``sensitivity``,
``uncertainty`` and ``pareto`` write their tables from a sweep replaced here by made-up numbers (what
is checked is what the commands write, not what the engine computes: the engine's own tests do).
"""

from __future__ import annotations

import json
import re

import numpy as np
import pandas as pd
import pytest
from _tiny_specs import STUDY_FACTORS, TINY_SPEC

from jaxworm.cli import main
from jaxworm.engine.observables import STATUS
from jaxworm.io.tables import read_metadata, sidecar_path, stable

RECORD_KEYS = {"jaxworm_version", "git", "jax_version", "numpy_version", "pandas_version", "settings", "spec", "seed",
               "time_utc", "budget", "run", "device", "command"}


def noisy(text: str) -> list[str]:
    """The numbers in ``text`` written with more than 10 significant digits (``0.8199999999999997``)."""
    out = []
    for token in re.findall(r"[-+]?\d*\.?\d+(?:[eE][-+]?\d+)?", text):
        digits = re.sub(r"[eE].*", "", token).lstrip("+-").replace(".", "").lstrip("0")
        if len(digits) > 10:
            out.append(token)
    return out


def check_tables(folder, names):
    """Every CSV in ``names`` has a sidecar with the whole record, no worker pids, no float noise."""
    metas = {}
    for name in names:
        table = folder / name
        assert sidecar_path(table).is_file(), f"{name} has no sidecar"
        meta = read_metadata(table)
        assert RECORD_KEYS <= set(meta), sorted(RECORD_KEYS - set(meta))
        assert "chunk_workers" not in json.dumps(meta) and "chunk_seconds" not in json.dumps(meta)
        assert not noisy(table.read_text()), f"float noise in {name}: {noisy(table.read_text())[:3]}"
        metas[name] = meta
    return metas


@pytest.fixture(scope="module")
def study_specs(tmp_path_factory):
    folder = tmp_path_factory.mktemp("specs")
    for name, factor in STUDY_FACTORS.items():
        values = '["45_steel", "2A12"]' if factor == "tube_material" else "[0.9, 1.1]"
        (folder / f"{name}.toml").write_text(TINY_SPEC.format(name=name, factor=factor, values=values))
    return folder


def test_the_study_writes_svgs_and_a_record_beside_every_table(study_specs, tmp_path):
    out = tmp_path / "study"
    assert main(["study", "--specs", str(study_specs), "--out", str(out), "--workers", "1", "--chunk-points", "1",
                 "--format", "svg"]) == 0
    csvs = [f"{n}.csv" for n in STUDY_FACTORS]
    metas = check_tables(out, csvs)
    for n in [*STUDY_FACTORS, "study"]:
        svg = (out / f"{n}.svg").read_text()
        assert "<svg" in svg and "dc:date" not in svg  # vector, without a time stamp
        assert not (out / f"{n}.png").exists()
    fig14b = metas["fig14b.csv"]
    assert fig14b["spec"]["factor"] == "stack_length" and fig14b["settings"]["frequency_grid_Hz"] == [110, 150]
    assert fig14b["run"]["simulated_steps"] > 0 and fig14b["budget"]["steps"] >= fig14b["run"]["simulated_steps"] / 2
    manifest = json.loads((out / "manifest.json").read_text())
    assert set(manifest["files"]) == {*csvs, *(f"{c}.meta.json" for c in csvs), *(f"{n}.svg" for n in STUDY_FACTORS),
                                      "study.svg"}
    record = manifest["provenance"]
    # the nine share one batched run (one group): each table's record holds that run's steps, as the set's does
    assert {m["run"]["group"] for m in metas.values()} == {0}
    assert RECORD_KEYS <= set(record) and record["run"]["simulated_steps"] == fig14b["run"]["simulated_steps"]
    # the study figures: the ringed points and the prototype's line are in the legend; the dimension in mm
    svg = (out / "fig14b.svg").read_text()
    assert "prototype (1.0)" in svg and "stack length (mm)" in svg and "x prototype" in svg


def test_a_one_factor_sweep_csv_has_its_record(study_specs, tmp_path):
    out = tmp_path / "fig14b.csv"
    assert main(["sweep", str(study_specs / "fig14b.toml"), "--out", str(out), "--workers", "1",
                 "--format", "pdf", "--dpi", "80"]) == 0
    meta = check_tables(tmp_path, ["fig14b.csv"])["fig14b.csv"]
    assert meta["spec"]["name"] == "fig14b" and meta["run"]["points"] == 2
    assert out.with_suffix(".pdf").read_bytes()[:5] == b"%PDF-"
    again = tmp_path / "again.csv"
    assert main(["sweep", str(study_specs / "fig14b.toml"), "--out", str(again), "--workers", "1",
                 "--no-plot"]) == 0
    assert again.read_text() == out.read_text()
    a, b = stable(read_metadata(out)), stable(read_metadata(again))
    assert a["settings"] == b["settings"] and a["run"]["simulated_steps"] == b["run"]["simulated_steps"]


def fake_run_plan(plan, **_):
    """A sweep's result for every point of ``plan``, made up: 2.2 mm/s at 0.82 kg, status ok."""
    from jaxworm.studies.sweeps.sweep import SweepResult

    n = len(plan.cases) * len(plan.loads_N)
    rng = np.random.default_rng(1)
    speed = 2.2e-3 * rng.uniform(0.5, 1.5, n)
    info = {"points": n, "simulated_steps": 1000 * n, "table_steps": 1000 * n, "chunk_workers": {0: "w:1234"},
            "chunk_seconds": [0.1], "wall_s": 1.0, "n_chunks": 1, "chunks_resumed": 0, "chunks_computed": 1,
            "workers": 1, "compute_s": 1.0}
    return SweepResult(list(plan.cases), np.asarray(plan.loads_N, float), plan.direction, np.full(n, 147.0), speed,
                       np.full(n, 0.82), np.full(n, STATUS["ok"]), np.zeros(n), info, buildable=np.ones(n, bool),
                       binding_limit=np.full(n, ""), min_margin=np.full(n, 0.1), violated_limits=np.full(n, ""),
                       nearest_limit=np.full(n, "screw_in_stack_bore"))


def fake_run_designs(designs, loads, *_, **__):
    n = len(designs)
    rng = np.random.default_rng(2)
    speed = 2.2e-3 * rng.uniform(0.9, 1.1, n)
    return {"status": np.full(n, STATUS["ok"]), "speed_m_per_s": speed,
            "power_density_W_per_kg": speed * np.asarray(loads) / 0.82, "buildable": np.ones(n, bool),
            "binding_limit": np.full(n, ""), "min_margin": np.full(n, 0.1),
            "info": {"points": n, "simulated_steps": 10 * n, "table_steps": 10 * n, "chunk_workers": {0: "w:99"},
                     "n_chunks": 1, "chunks_resumed": 0, "chunks_computed": 1, "workers": 1, "wall_s": 1.0}}


def test_sensitivity_uncertainty_and_pareto_write_a_record_beside_every_table(tmp_path, monkeypatch):
    from jaxworm.studies.analyses import pareto, sensitivity
    from jaxworm.studies.sweeps import sweep

    monkeypatch.setattr(sensitivity, "run_plan", fake_run_plan)
    monkeypatch.setattr(pareto, "run_plan", fake_run_plan)
    monkeypatch.setattr(sweep, "run_designs", fake_run_designs)
    out = tmp_path / "sens"
    assert main(["sensitivity", "--samples", "8", "--out", str(out), "--format", "svg"]) == 0
    metas = check_tables(out, ["samples.csv", "sensitivity.csv"])
    assert metas["samples.csv"]["run"]["simulated_steps"] == 1000 * 8 * 10 * 3 and metas["samples.csv"]["seed"] == 0
    manifest = json.loads((out / "manifest.json").read_text())
    assert {"samples.csv.meta.json", "sensitivity.svg"} <= set(manifest["files"])
    assert stable(manifest["provenance"]) == stable(metas["samples.csv"])

    out = tmp_path / "unc"
    assert main(["uncertainty", "--samples", "32", "--out", str(out), "--workers", "1"]) == 0
    names = ["bands.csv", "bands_all.csv", "findings.csv", "runs.csv", "samples.csv"]
    metas = check_tables(out, names)
    assert metas["runs.csv"]["seed"] == 0 and metas["runs.csv"]["run"]["points"] > 0
    assert {f"{n}.meta.json" for n in names} <= set(json.loads((out / "manifest.json").read_text())["files"])
    runs = pd.read_csv(out / "runs.csv")
    assert len(runs) == metas["runs.csv"]["run"]["points"]

    table = tmp_path / "front.csv"
    assert main(["pareto", "--samples", "4", "--materials", "2A12", "--out", str(table), "--format", "pdf"]) == 0
    check_tables(tmp_path, ["front.csv"])
    assert table.with_suffix(".pdf").is_file()



def test_the_commit_is_read_as_a_command_starts(monkeypatch):
    # a long run's record names the code it started with, not what the checkout holds when it ends
    import jaxworm.cli as cli
    from jaxworm.io import tables

    order = []
    monkeypatch.setattr(tables, "git_commit", lambda: order.append("commit"))
    build_parser = cli.build_parser

    def build(commands):
        parser = build_parser(commands)
        for sub in parser.commands.values():
            sub.set_defaults(func=lambda args: order.append("command") or 0)
        return parser

    monkeypatch.setattr(cli, "build_parser", build)
    assert main(["check", "--load", "300"]) == 0
    assert order == ["commit", "command"]
