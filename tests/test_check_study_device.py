"""scripts/check_study_device.py: how two runs of one plan are compared, row by row."""

import math
import sys
from pathlib import Path

import pytest

sys.path.insert(0, str(Path(__file__).resolve().parents[1] / "scripts"))

import check_study_device as csd  # noqa: E402


def row(value, load, speed, freq=135.0, status="ok"):
    return {"factor": "stack_length", "factor_value": value, "direction": "push", "load_N": load,
            "best_frequency_Hz": freq, "speed_mm_s": speed, "status": status}


def test_equal_runs_agree_exactly():
    rows = [row(1.0, 300.0, 2.5), row(1.0, 700.0, 0.001), row(1.2, 500.0, float("nan"), math.nan, "clearance")]
    out = csd.compare_rows(rows, [dict(r) for r in rows], 1e-9)
    assert out == {"rows": 3, "status_differs": 0, "frequency_differs": 0, "within_tol": 3, "tol": 1e-9,
                   "max_rel_speed_diff": 0.0, "median_rel_speed_diff": 0.0, "worst": []}


def test_differences_are_relative_to_the_speed_or_the_floor():
    ref = [row(1.0, 300.0, 2.0), row(1.0, 700.0, 0.002)]
    other = [row(1.0, 300.0, 2.0 * (1 + 1e-6)), row(1.0, 700.0, 0.002 + 1e-8, status="not_steady")]
    out = csd.compare_rows(ref, other, 1e-7)
    assert out["within_tol"] == 1 and out["status_differs"] == 1
    # 1e-8 mm/s at a point at stall counts against 0.1 mm/s, not against its own 0.002 mm/s
    assert math.isclose(out["max_rel_speed_diff"], 1e-6) and out["worst"][0]["load_N"] == 300.0
    assert math.isclose(out["worst"][1]["rel"], 1e-7, rel_tol=1e-6)


def test_a_speed_against_no_speed_never_agrees():
    out = csd.compare_rows([row(1.0, 300.0, 2.0)], [row(1.0, 300.0, float("nan"), status="nan")], 1.0)
    assert out["within_tol"] == 0 and out["max_rel_speed_diff"] == math.inf


def test_runs_of_other_plans_are_refused():
    with pytest.raises(ValueError, match="rows"):
        csd.compare_rows([row(1.0, 300.0, 2.0)], [], 1e-9)
    with pytest.raises(ValueError, match="order"):
        csd.compare_rows([row(1.0, 300.0, 2.0)], [row(1.0, 500.0, 2.0)], 1e-9)
