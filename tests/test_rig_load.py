"""The rig's load: a hung mass beside the constant force, and the couplers' opened rate and stop."""

import math

import jax
import jax.numpy as jnp
import numpy as np
import pytest
from _designs import conservative

from jaxworm.engine import batch, timestep
from jaxworm.engine.observables import STATUS
from jaxworm.engine.plans import RunConfig
from jaxworm.engine.scheme import ACTUATOR, SCHEME, Inputs
from jaxworm.physics import design as dsg
from jaxworm.physics import model, motor
from jaxworm.physics.prototype import PROTOTYPE

G = 9.80665
LIMITS = PROTOTYPE.replace(**dsg.COUPLER_LIMITS_ON)


# --- the hung mass ----------------------------------------------------------------------------------

def test_load_models_are_named():
    assert model.load_model_weight("force") == 0.0 and model.load_model_weight("hung-mass") == 1.0
    with pytest.raises(ValueError, match="load model"):
        model.load_model_weight("spring")
    assert model.STANDARD_GRAVITY == G


@pytest.mark.parametrize("direction, node", [("push", 3), ("pull", 4)])
def test_the_hung_mass_rides_on_the_load_side_screw_mass(direction, node):
    m = model.derive(PROTOTYPE, direction)
    bare = np.array([float(x) for x in model.inertias(m)])
    hung = np.array([float(x) for x in model.inertias(model.hang_load(m, 500.0, 1.0))])
    expected = bare.copy()
    expected[node] += 500.0 / G  # 50.99 kg
    np.testing.assert_allclose(hung, expected, rtol=1e-15)
    # a constant force adds nothing, bit for bit
    same = model.inertias(model.hang_load(m, 500.0, 0.0))
    assert all(np.array_equal(np.asarray(a), np.asarray(b)) for a, b in zip(same, model.inertias(m)))


@pytest.mark.parametrize("direction", ["push", "pull"])
def test_a_hung_mass_only_lengthens_the_stable_step(direction):
    """Every row sum of the stability condition falls with a larger mass: the bare step stays stable."""
    m = model.derive(PROTOTYPE, direction)
    bare = float(timestep.critical_time_step(m))
    for load in (10.0, 500.0, 900.0):
        assert float(timestep.critical_time_step(model.hang_load(m, load, 1.0))) >= bare


def test_the_hung_mass_resonates_on_the_actuators_compliance_at_the_hand_frequency():
    """51 kg (500 N) on the load point's static stiffness k = 1 / (e^T K^-1 e) of the stiffest linear model
    is a mode at f = sqrt(k / (M + m_s1)) / 2 pi (~214 Hz, inside the drive band): the mass dominates the
    mode's kinetic energy, so the eigenvalue is the one-mass value to within the other masses' share."""
    m = model.derive(PROTOTYPE, "push")
    k_mat = np.asarray(model.stiffness_matrices(m)[0])
    e = np.zeros(12)
    e[3] = 1.0
    k_static = 1.0 / (e @ np.linalg.solve(k_mat, e))
    mh = model.hang_load(m, 500.0, 1.0)
    mass = np.array([float(x) for x in model.inertias(mh)])
    f_hand = math.sqrt(k_static / mass[3]) / (2 * math.pi)
    w2, vec = np.linalg.eig(np.linalg.solve(np.diag(mass), k_mat))
    share = (mass[:, None] * np.abs(vec) ** 2)[3] / np.sum(mass[:, None] * np.abs(vec) ** 2, axis=0)
    mode = int(np.argmax(share))
    f_mode = math.sqrt(w2[mode].real) / (2 * math.pi)
    assert share[mode] > 0.99
    assert f_mode == pytest.approx(f_hand, rel=0.01)
    assert 150.0 < f_hand < 300.0
    # and without the mass no mode of the screw is anywhere near it
    w2_bare = np.linalg.eigvals(np.linalg.solve(np.diag([float(x) for x in model.inertias(m)]), k_mat)).real
    f_bare = np.sqrt(np.abs(w2_bare)) / (2 * math.pi)
    assert not np.any(np.abs(f_bare - f_hand) < 0.2 * f_hand)


def _fall(m, load_N, steps):
    """Every contact open (the screw 10 mm clear of its nuts), motors off: ``steps`` steps of the scheme
    under a constant load. Returns (time, screw centre-of-mass drop, energy error)."""
    dt = float(timestep.default_time_step(m))
    s0 = model.initial_state()._replace(y_s1=jnp.asarray(10e-3), y_s2=jnp.asarray(10e-3))

    def energy(s):
        f, _ = model.forces(m, s, model.update_bristles(m, s, dt), load_N=load_N, drive=0.0, stroke_m=0.0)
        v = jnp.stack([getattr(s, name) for name in model.VELOCITIES])
        return (model.kinetic_energy(m, s) + model.potential_energy(m, s) + load_N * model.output_position(m, s)
                + 0.5 * dt * jnp.dot(jnp.stack(f), v))

    def body(s, _):
        return SCHEME.step(ACTUATOR, m, s, Inputs(load_N, 0.0, 0.0), dt), None

    s1, _ = jax.jit(lambda s: jax.lax.scan(body, s, None, length=steps))(s0)
    mass = [float(x) for x in model.inertias(m)]
    cm = lambda s: (mass[3] * s.y_s1 + mass[4] * s.y_s2) / (mass[3] + mass[4])  # noqa: E731
    drop = float(cm(s0) - cm(s1))
    return steps * dt, drop, float(energy(s1) - energy(s0))


@pytest.mark.parametrize("direction", ["push", "pull"])
def test_a_free_hung_weight_falls_at_g_and_a_free_force_far_faster(direction):
    """With the clamps open nothing holds the screw: a hung weight F = M g accelerates screw and mass
    at F / (M + m_screw), a little under g; a constant force F accelerates the bare screw at F / m_screw,
    ~5,000 m/s^2 at 500 N. The scheme's energy (the weight's potential F y included) is conserved."""
    d = conservative(PROTOTYPE)
    m = model.derive(d, direction)
    m_screw = float(m.m_s1 + m.m_s2)
    load = 500.0
    hung = model.hang_load(m, load, 1.0)
    t, drop, de = _fall(hung, load, 600)
    a = load / (load / G + m_screw)
    assert a == pytest.approx(G, rel=2e-3) and a < G
    # the centre of mass of a free body under a constant force: exactly (symplectic Euler: t^2 (1 + 1/n) / 2)
    assert drop == pytest.approx(0.5 * a * t * t * (1 + 1 / 600), rel=1e-9)
    assert abs(de) < 1e-9 * load * drop
    t, drop_f, _ = _fall(m, load, 600)
    assert drop_f == pytest.approx(0.5 * load / m_screw * t * t * (1 + 1 / 600), rel=1e-9)
    assert drop_f > 400 * drop


def test_constant_force_runs_are_those_of_before_and_one_batch_mixes_the_modes():
    """hung=0 (and no hung) is the former run bit for bit; at 300 N (31 kg) the hung mass moves the
    steady speed by a few per cent; in one batch each point gets its own load model. (At a light load,
    0.5 N, the nuts lag past the thread clearance at 150 Hz with either load model: those runs' speeds
    are not the model's, and only that they differ is asserted.)"""
    config = RunConfig(n_measure=4)
    designs = batch.broadcast_design(PROTOTYPE, 4)
    args = (designs, np.ones(4), np.array([0.5, 0.5, 300.0, 300.0]), np.full(4, 150.0), config)
    plain = batch.run_points(*args)
    zero = batch.run_points(*args, hung=0.0)
    mixed = batch.run_points(*args, hung=np.array([0.0, 1.0, 0.0, 1.0]))
    for key in ("speed_m_per_s", "status", "n_steps", "dt_s"):
        assert np.array_equal(plain[key], zero[key]), key
    v = mixed["speed_m_per_s"]
    assert np.array_equal(v[[0, 2]], plain["speed_m_per_s"][[0, 2]])  # the force points untouched by the mix
    assert np.array_equal(mixed["dt_s"], plain["dt_s"])  # the bare actuator's step for both
    assert v[1] != v[0] and v[3] != v[2]
    assert np.all(mixed["status"][2:] == STATUS["ok"])
    assert 0.005 < abs(v[3] - v[2]) / v[2] < 0.2
    with pytest.raises(ValueError, match="hung"):
        batch.run_points(*args, hung=0.5)


# --- the couplers ------------------------------------------------------------------------------------

def test_default_couplers_are_the_papers_bit_for_bit(prototype):
    m = model.derive(prototype, "push")
    assert float(m.k_coupler_opened) == float(m.k_coupler)
    assert float(m.k_coupler_stop) == 0.0 and float(m.c_coupler_stop) == 0.0
    tw = jnp.asarray(np.random.default_rng(0).normal(0.0, 2.0, 1000))
    rate = jnp.asarray(np.random.default_rng(1).normal(0.0, 5.0, 1000))
    for law in model.coupler_laws(m):
        new = motor.coupler_torque(tw, rate, c=m.c_coupler, c_stop=m.c_coupler_stop, **law)
        assert np.array_equal(np.asarray(new), np.asarray(m.k_coupler * tw + m.c_coupler * rate))
    wd, wh = model.stall_winds(m)
    assert float(wd) == float(wh) == float(m.stall_torque_Nm / m.k_coupler)


def test_the_opened_coupler_is_the_softer_and_the_holding_side_is_opened():
    m = model.derive(LIMITS, "push")
    k, r = float(m.k_coupler), dsg.COUPLER_OPENED_RATIO_EST
    assert float(m.k_coupler_opened) == pytest.approx(r * k, rel=1e-15)
    law_d, law_h = model.coupler_laws(m)
    t = lambda tw, law: float(motor.coupler_torque(tw, 0.0, c=0.0, c_stop=0.0, **law))  # noqa: E731
    # the motors twist both couplers positive: the driving side's spring winds up, the holding side's opens
    assert t(0.5, law_d) == pytest.approx(k * 0.5, rel=1e-15)
    assert t(0.5, law_h) == pytest.approx(r * k * 0.5, rel=1e-15)
    assert t(-0.5, law_d) == pytest.approx(-r * k * 0.5, rel=1e-15)
    assert t(-0.5, law_h) == pytest.approx(-k * 0.5, rel=1e-15)
    # a held nut's wind-up: the holding side's opened spring twists further (below the stop: 0.8 x 1.74 rad
    # is the prototype's stall wind-up on the wound rate, so the opened one reaches the stop)
    wd, wh = (float(x) for x in model.stall_winds(m))
    assert wh > wd > dsg.COUPLER_STOP_ANGLE_EST


def test_the_stop_torque_law_at_hand_angles():
    k, a, ks, cs = 0.0575, 1.5, 57.5, 0.01
    law = dict(k_wound=k, k_opened=k, winds=1.0, stop_angle_rad=a, k_stop=ks, c_stop=cs)

    def t(tw, rate=0.0):
        return float(motor.coupler_torque(tw, rate, c=0.0, **law))

    assert t(1.4) == pytest.approx(k * 1.4, rel=1e-15)  # before the stop: the spring alone
    assert t(1.6) == pytest.approx(k * 1.6 + ks * 0.1, rel=1e-12)  # 0.092 + 5.75 N m
    assert t(-1.6) == pytest.approx(-(k * 1.6 + ks * 0.1), rel=1e-12)  # the stop on the other side too
    assert t(1.6, 2.0) == pytest.approx(k * 1.6 + ks * 0.1 + cs * 2.0, rel=1e-12)  # damped while in contact
    assert t(1.6, -1000.0) == pytest.approx(k * 1.6, rel=1e-12)  # leaving fast: the stop never pulls
    assert t(1.4, 5.0) == pytest.approx(k * 1.4, rel=1e-15)  # no stop damping out of contact
    # the stall wind-up of a stopped coupler: on the stiffer line past the stop
    assert float(motor.coupler_twist_at(0.1, k=k, stop_angle_rad=a, k_stop=ks)) == pytest.approx(
        a + (0.1 - k * a) / (k + ks), rel=1e-12)
    assert float(motor.coupler_twist_at(0.05, k=k, stop_angle_rad=a, k_stop=ks)) == pytest.approx(0.05 / k)
    assert float(motor.coupler_twist_at(0.1, k=k, stop_angle_rad=a, k_stop=0.0)) == pytest.approx(0.1 / k)


@pytest.mark.parametrize("direction", ["push", "pull"])
def test_coupler_forces_are_minus_the_gradient_of_their_energy_across_the_stop(direction):
    m = model.derive(conservative(LIMITS), direction)
    z = jnp.zeros(())
    for twists in ((1.6, -1.55), (-1.7, 1.2), (0.3, -0.2)):
        s = model.State(*([z] * len(model.State._fields)))._replace(
            ph_d=jnp.asarray(twists[0] + 0.01), th_d=jnp.asarray(0.01), ph_h=jnp.asarray(twists[1]))
        f, _ = model.forces(m, s, model.update_bristles(m, s, 1e-6), load_N=0.0, drive=0.0, stroke_m=0.0)
        pos = jnp.stack([getattr(s, p) for p in model.POSITIONS])
        grad = jax.grad(lambda q, s=s: model.potential_energy(m, s._replace(**dict(zip(model.POSITIONS, q)))))(pos)
        np.testing.assert_allclose(np.asarray(f)[8:], -np.asarray(grad)[8:], rtol=1e-12, atol=1e-15)


def test_the_stop_keeps_the_stable_step_and_gradients_finite(prototype):
    crit = float(timestep.critical_time_step(model.derive(prototype, "push")))
    on = float(timestep.critical_time_step(model.derive(LIMITS, "push")))
    assert on <= crit and on > 0.99 * crit  # the stop's stiffness is counted, and far below the contacts'
    # no stop (ratio 0): the stop's damping is 0 and its gradient finite (no sqrt of 0 in the chain)
    g = jax.grad(lambda d: model.derive(prototype.replace(coupler_wire_diameter_m=d), "push").c_coupler_stop
                 + model.derive(prototype.replace(coupler_wire_diameter_m=d), "push").k_coupler)(1e-3)
    assert np.isfinite(float(g)) and float(g) > 0


def test_the_api_and_the_command_line_name_the_load_model():
    import jaxworm
    from jaxworm.cli import build_parser

    with pytest.raises(ValueError, match="load_model"):
        jaxworm.simulate(load_N=500, frequency_Hz=135, load_model="spring")
    args = build_parser().parse_args(["curve", "--loads", "500", "--frequencies", "135", "--load-model", "hung-mass",
                                      "--coupler-limits", "--out", "x.csv"])
    assert args.load_model == "hung-mass" and args.coupler_limits
