"""Calibration by gradient: recover known parameters from data the model produced, with and without noise."""

import numpy as np
import pytest

import jaxworm
from jaxworm.engine.plans import RunConfig
from jaxworm.studies.design import calibrate as cal

CFG = RunConfig(settle_s=0.05, n_measure=2)
PARAMS = ("husm_free_speed_rpm", "bond_layer_stiffness_N_per_m")
P = jaxworm.PROTOTYPE
TRUTH = P.replace(husm_free_speed_rpm=0.85 * P.husm_free_speed_rpm,
                  bond_layer_stiffness_N_per_m=1.3 * P.bond_layer_stiffness_N_per_m)


@pytest.fixture(scope="module")
def clean():
    return cal.synthetic_data(TRUTH, [300.0, 600.0], [80.0, 140.0, 200.0], config=CFG)


def test_recovers_known_parameters(clean):
    res = cal.fit(clean, params=PARAMS, config=CFG, iterations=8)
    for p in PARAMS:
        assert res["fitted"][p] == pytest.approx(getattr(TRUTH, p), rel=0.02), p
    assert res["rms_mm_s"] < 0.01
    assert res["history"][-1]["rms_mm_s"] < res["history"][0]["rms_mm_s"]


def test_recovers_within_errors_with_noise(clean):
    noisy = cal.Data(clean.direction, clean.load_N, clean.frequency_Hz,
                     clean.speed_mm_s * (1 + 0.02 * np.random.default_rng(1).standard_normal(clean.speed_mm_s.size)))
    res = cal.fit(noisy, params=PARAMS, config=CFG, iterations=8)
    for p in PARAMS:
        err = abs(np.log(res["fitted"][p] / getattr(TRUTH, p)))
        assert err < max(4 * res["std_error_rel"][p], 0.02), (p, err, res["std_error_rel"][p])
    assert 0.005 < res["rms_mm_s"] < 0.2  # the noise, not a misfit


def test_standard_errors_need_more_rows_than_parameters():
    # one row, one parameter: the fit can be exact, and its residual says nothing of the parameter's error
    one = cal.synthetic_data(TRUTH, [300.0], [140.0], config=CFG)
    res = cal.fit(one, params=PARAMS[:1], config=CFG, iterations=6)
    assert res["dof"] == 0
    assert np.isnan(res["std_error_rel"][PARAMS[0]])  # not 0 %: nothing is known of it
    assert res["at_bound"] == {}


def test_a_parameter_held_at_its_bound_is_named_and_gets_no_error(clean):
    # the truth's bond layers are 1.3 x the start's: bounds of 0.9..1.1 x hold the fit at the upper one
    p = PARAMS[1]
    res = cal.fit(clean, params=(p,), config=CFG, iterations=6, lower=0.9, upper=1.1)
    assert res["fitted"][p] == pytest.approx(1.1 * getattr(P, p), rel=1e-9)
    assert res["at_bound"] == {p: "upper"}
    assert np.isnan(res["std_error_rel"][p])  # the data would move it further: no local error applies
    free = cal.fit(clean, params=(p,), config=CFG, iterations=6)
    assert free["at_bound"] == {} and np.isfinite(free["std_error_rel"][p]) and free["dof"] == clean.load_N.size - 1


def test_csv_round_trip_and_errors(tmp_path, clean):
    path = tmp_path / "d.csv"
    cal.write_data(path, clean)
    back = cal.read_data(path)
    np.testing.assert_allclose(back.speed_mm_s, clean.speed_mm_s, rtol=1e-5)
    assert list(back.direction) == list(clean.direction)
    bad = tmp_path / "bad.csv"
    bad.write_text("direction,load_N,speed_mm_s\npush,300,1.0\n")
    with pytest.raises(ValueError, match="frequency_Hz"):
        cal.read_data(bad)
    bad.write_text("direction,load_N,frequency_Hz,speed_mm_s\nsideways,300,100,1.0\n")
    with pytest.raises(ValueError):
        cal.read_data(bad)
    with pytest.raises(ValueError):
        cal.fit(clean, params=("no_such_field",), config=CFG)


def test_calibrate_cli(tmp_path):
    from jaxworm.cli import main

    data = tmp_path / "d.csv"
    rc = main(["calibrate", "--make-data", str(data), "--truth", "husm_free_speed_rpm=90", "--loads", "300,600",
               "--frequencies", "80,140,200", "--settle", "0.05", "--measure-periods", "2"])
    assert rc == 0 and data.is_file()
    from jaxworm.io.tables import read_metadata

    assert read_metadata(data)["settings"]["truth"] == {"husm_free_speed_rpm": 90.0}  # how the data were made
    out = tmp_path / "fit.json"
    rc = main(["calibrate", "--data", str(data), "--params", "husm_free_speed_rpm", "--iterations", "6",
               "--screen", "4", "--settle", "0.05", "--measure-periods", "2", "--out", str(out)])
    assert rc == 0
    import json

    res = json.loads(out.read_text())
    assert res["fitted"]["husm_free_speed_rpm"] == pytest.approx(90.0, rel=0.02)
    assert main(["calibrate", "--data", str(tmp_path / "missing.csv")]) == 2


def test_calibrate_cli_says_what_the_fit_cannot_tell(tmp_path, capsys):
    import json

    from jaxworm.cli import main

    data = tmp_path / "one.csv"
    cal.write_data(data, cal.synthetic_data(TRUTH, [300.0], [140.0], config=CFG))
    out = tmp_path / "fit.json"
    rc = main(["calibrate", "--data", str(data), "--params", "husm_free_speed_rpm", "--iterations", "3",
               "--screen", "0", "--starts", "1", "--settle", "0.05", "--measure-periods", "2", "--out", str(out)])
    assert rc == 0
    cap = capsys.readouterr()
    assert "std. error undetermined" in cap.out and "no degree of freedom" in cap.err
    assert "negative speed" not in cap.err
    res = json.loads(out.read_text(), parse_constant=lambda c: pytest.fail(f"{c} in a JSON file"))
    assert res["std_error_rel"]["husm_free_speed_rpm"] is None and res["dof"] == 0


def test_calibrate_cli_notes_a_negative_speed(tmp_path, capsys):
    from jaxworm.cli import main

    data = tmp_path / "signs.csv"
    data.write_text("direction,load_N,frequency_Hz,speed_mm_s\npush,300,140,2.0\npull,300,140,-1.5\n")
    # refused by its budget, after the data are read: the note on them comes first
    assert main(["calibrate", "--data", str(data), "--params", "husm_free_speed_rpm", "--max-steps", "1"]) == 2
    err = capsys.readouterr().err
    assert "1 row(s) of" in err and "negative speed (first: line 3)" in err and "--max-steps" in err, err


def test_runs_counts_every_simulated_run(clean, monkeypatch):
    from jaxworm.studies.design import gradients as grd

    counted = []  # rows of every plain_values call: the central differences run theirs through it too
    real = grd.plain_values

    def counting(base, theta, *a, **kw):
        counted.append(np.shape(theta)[0])
        return real(base, theta, *a, **kw)

    monkeypatch.setattr(grd, "plain_values", counting)
    res = cal.fit(clean, params=PARAMS[:1], config=CFG, iterations=2, screen=3, starts=2)
    assert res["runs"] == sum(counted) and len(counted) >= 4  # screening, two starts' Jacobians and trials
    with pytest.raises(ValueError, match="screen_span"):
        cal.fit(clean, params=PARAMS[:1], config=CFG, screen=3, screen_span=1.0)


def test_a_start_whose_jacobian_is_not_finite_ends_there():
    # a derivative that could not be taken (a difference run outside the model) gives no step: stepping
    # on it would ask the model at parameters that are not numbers
    asked = []

    def evaluate(q, jac):
        asked.append(np.array(q))
        J = np.array([[np.nan, 1.0], [1.0, 2.0], [0.5, 0.1]]) if jac else None
        return np.array([1.0, 2.0, 3.0]), J, np.zeros(3, int)

    out = cal._lm(evaluate, np.zeros(2), 3, ("a", "b"), 5, np.full(2, -1.0), np.full(2, 1.0), 1e-4, None, 0)
    assert len(asked) == 1 and np.array_equal(out["q"], np.zeros(2))
    assert "derivative" in out["stopped"]


def test_a_fit_started_next_to_the_models_edge_reaches_the_minimum(clean):
    # the free speed 0.6 % above the rated 86 r/min: its difference run at -1 % is a motor whose torque
    # rises with speed, outside the model; the one-sided derivative still points the way
    res = cal.fit(clean, params=PARAMS, start={"husm_free_speed_rpm": 86.5}, config=CFG, iterations=8)
    assert res["starts"][0]["stopped"] == ""
    for p in PARAMS:
        assert res["fitted"][p] == pytest.approx(getattr(TRUTH, p), rel=0.02), p


def test_a_start_outside_the_model_is_refused_with_its_limit(clean):
    with pytest.raises(ValueError, match="starting design is outside the model: motor_speed_curve"):
        cal.fit(clean, params=PARAMS, start={"husm_free_speed_rpm": 80.0}, config=CFG)
