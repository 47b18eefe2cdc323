"""scripts/check_steady_start.py: the points it takes from a sweep's table are that table's designs."""

import sys
from pathlib import Path

import numpy as np
import pytest

ROOT = Path(__file__).resolve().parents[1]
sys.path.insert(0, str(ROOT / "scripts"))

import check_steady_start as css  # noqa: E402

SAMPLE = ROOT / "results" / "grid9" / "grid9_sample.parquet"


def test_a_tables_sampled_rows_rebuild_its_designs():
    # the designs rebuilt from the factor columns (the table's envelope and material) weigh what the
    # table says, and the points carry the table's loads, frequencies, speeds and statuses
    from jaxworm.engine import batch as engine
    from jaxworm.io.tables import read_table
    from jaxworm.studies.sweeps.sweep import case_designs

    cases, push, loads, freqs, envelopes, speeds, status = css.table_points(SAMPLE, 24, seed=3)
    rows = css.sample_rows(read_table(SAMPLE)[0], 24, seed=3)
    assert len(cases) == len(rows) == 24 and set(envelopes) == {"grow"} and np.all(push == 1.0)
    models, _ = engine.derive_all(case_designs(cases, envelope=envelopes), push)
    np.testing.assert_allclose(np.asarray(models.total_mass_kg), rows["mass_kg"], rtol=1e-12)
    np.testing.assert_array_equal(loads, rows["load_N"])
    np.testing.assert_array_equal(freqs, rows["best_frequency_Hz"])
    np.testing.assert_allclose(speeds, 1e-3 * rows["speed_mm_s"], rtol=1e-15)
    assert list(status) == list(rows["status"]) and np.all(np.isfinite(freqs))
    assert len({c.material for c in cases}) > 1  # the tube materials come from the table as well


def test_a_table_without_a_sweeps_provenance_is_refused(tmp_path):
    import pandas as pd

    bare = tmp_path / "bare.csv"
    pd.read_parquet(SAMPLE).head(4).to_csv(bare, index=False)
    with pytest.raises(SystemExit, match="no sweep provenance"):
        css.table_points(bare, 4, seed=0)


def test_the_top_rows_are_the_best_ok_buildable_ones_at_each_load():
    from jaxworm.io.tables import read_table

    frame = read_table(SAMPLE)[0]
    top = css.sample_rows(frame, 0, seed=0, top=3)
    assert sorted(top.groupby("load_N").size().tolist()) == [3] * frame["load_N"].nunique()
    assert (top["status"] == "ok").all() and top["buildable"].all()
    ok = frame[(frame["status"] == "ok") & frame["buildable"]]
    for load, rows in top.groupby("load_N"):
        best = np.sort(ok.loc[ok["load_N"] == load, "power_density_W_per_kg"].to_numpy())[::-1][:3]
        np.testing.assert_array_equal(np.sort(rows["power_density_W_per_kg"].to_numpy())[::-1], best)
