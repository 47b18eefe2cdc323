"""The critical step: the scheme's stability condition, exact for one degree of freedom, a bound for
many, and a bound that holds along real runs of the nonlinear actuator (and not far inside them)."""

import dataclasses

import numpy as np
import pytest

import jaxworm
from jaxworm.cli import main
from jaxworm.engine import stability, timestep
from jaxworm.engine.scheme import SCHEME, stable_step
from jaxworm.physics import model as mdl
from jaxworm.physics.factors import apply_factors


def one_step_map(k, c, h):
    """Symplectic Euler on x'' + C x' + K x = 0 (unit masses): v' = v - h (K x + C v), x' = x + h v'."""
    n = len(k)
    eye = np.eye(n)
    av = np.hstack([-h * k, eye - h * c])
    ax = np.hstack([eye, np.zeros((n, n))]) + h * av
    return np.vstack([ax, av])


def radius(k, c, h):
    return float(np.max(np.abs(np.linalg.eigvals(one_step_map(np.atleast_2d(k), np.atleast_2d(c), h)))))


@pytest.mark.parametrize("zeta", [0.0, 0.05, 0.5, 1.0, 3.0])
def test_for_one_degree_of_freedom_the_bound_is_the_edge_of_stability(zeta):
    m, k = 2.0, 4e6
    c = 2.0 * zeta * np.sqrt(k * m)
    h = float(stable_step(k, c, m))
    omega = np.sqrt(k / m)
    assert h == pytest.approx(2.0 * (np.sqrt(1.0 + zeta**2) - zeta) / omega, rel=1e-12)  # Jury's test
    assert radius(k / m, c / m, 0.999 * h) <= 1.0 + 1e-12
    assert radius(k / m, c / m, 1.001 * h) > 1.0 + 1e-9


def test_a_damper_alone_is_stable_up_to_twice_its_time_constant():
    m, c = 2.0, 50.0
    assert float(stable_step(0.0, c, m)) == pytest.approx(2.0 * m / c, rel=1e-12)
    assert radius(0.0, c / m, 0.999 * 2.0 * m / c) <= 1.0 and radius(0.0, c / m, 1.001 * 2.0 * m / c) > 1.0
    assert float(stable_step(0.0, 0.0, m)) == np.inf  # a free mass: no limit


def test_the_row_sums_bound_the_exact_limit_of_coupled_systems():
    # random coupled systems (symmetric PSD K and C, unequal masses): stable at the row-sum step, and
    # the exact limit (largest h with 4 I - h^2 K~ - 2 h C~ positive definite) is never below it
    rng = np.random.default_rng(0)
    for _ in range(300):
        n = int(rng.integers(2, 7))
        a, b = rng.normal(size=(n, n)), rng.normal(size=(n, n))
        k, c = a @ a.T * rng.uniform(0.1, 10.0), b @ b.T * rng.uniform(0.0, 2.0)
        mass = rng.uniform(0.2, 5.0, n)
        h = float(stable_step(k, c, mass))
        s = 1.0 / np.sqrt(np.outer(mass, mass))
        kt, ct = k * s, c * s
        assert radius(kt, ct, h) <= 1.0 + 1e-9
        assert np.linalg.eigvalsh(4.0 * np.eye(n) - h * h * kt - 2.0 * h * ct).min() >= -1e-9


def test_the_actuators_bound_comes_from_its_stiffest_matrices(prototype):
    m = jaxworm.derive(prototype, "push")
    k, c = mdl.stiffness_matrices(m, lag=True)
    k, c = np.asarray(k), np.asarray(c)
    assert np.allclose(k, k.T) and np.allclose(c, c.T)
    assert np.linalg.eigvalsh(k).min() > -1e-9 * np.abs(k).max()  # positive semi-definite
    assert np.linalg.eigvalsh(c).min() > -1e-9 * np.abs(c).max()
    crit = float(timestep.critical_time_step(m))
    assert crit == float(SCHEME.stable_step(k, c, np.asarray(mdl.inertias(m))))
    assert 2e-6 < crit < 3.5e-6  # the stack-top / nut row: ~2.8e-6 s


@pytest.mark.parametrize("direction", ["push", "pull"])
def test_the_face_lag_gain_is_the_largest_pull_of_the_last_face_load_on_the_stack(direction):
    # forces() takes k_se at the face load of the step before: d f_t / d(that load), at full drive and
    # a stack extension that makes the stack's force equal to the load, is the gain the bound takes
    import jax

    m = jaxworm.derive(jaxworm.PROTOTYPE, direction)
    gain = float(mdl.face_lag_gain(m))
    d0, kt, w = float(m.free_stroke_m), float(m.springs_N_per_m), float(m.push)

    def pull(p):
        k = mdl.stack.polynomial_stiffness(p, m.kse_coefficients, m.blocked_force_N)
        x = ((k - kt) * d0 - p * (1.0 + w * k / m.k_section)) / k
        s = mdl.initial_state(m)._replace(y_t=x, y_d=x)
        b = mdl.update_bristles(m, s, 1e-6)

        def f_t(lagged):
            return mdl.forces(m, s._replace(stack_load_N=lagged), b, load_N=0.0, drive=1.0, stroke_m=d0)[0].f_t

        return float(jax.grad(f_t)(p))

    pulls = np.array([pull(p) for p in np.linspace(0.0, float(m.blocked_force_N), 9)])
    assert 0.15 < gain < 0.5
    assert pulls.max() <= gain * (1 + 1e-9) and pulls.max() > 0.9 * gain, (pulls, gain)
    k, _ = mdl.stiffness_matrices(m, lag=True)
    physical = mdl.stiffness_matrices(m)[0]  # the actuator's own stiffness: no lag
    free = mdl.stiffness_matrices(dataclasses.replace(m, kse_coefficients=m.kse_coefficients.at[1:].set(0.0)),
                                  lag=True)[0]
    i, j = mdl.POSITIONS.index("y_t"), mdl.POSITIONS.index("y_d")
    assert float(free[i, j]) == pytest.approx(-m.k_face)  # a stack of constant k_se: no lag, no gain
    assert float(k[i, j]) == pytest.approx(-(1.0 + gain) * m.k_face)
    assert float(physical[i, j]) == pytest.approx(-m.k_face)


@pytest.mark.parametrize("factors, direction, load, freq", [
    ({}, "push", 500.0, 135.0),
    ({}, "pull", 300.0, 150.0),
    ({"nut_diameter": 1.3}, "push", 500.0, 130.0),
    ({"stack_diameter": 1.5}, "push", 700.0, 120.0),
    # a stiff stack face at a high load: the stack's stiffness follows the face load of the step before
    ({"nut_diameter": 1.2}, "push", 700.0, 83.1),
])
def test_along_a_real_period_the_critical_step_adds_no_growth(factors, direction, load, freq):
    # growth rates (1/s) of the step Jacobian over a settled drive period: at the critical step they
    # are the physical ones (those at half the step), and 1.4 times beyond it a numerical mode grows
    # within a few steps (the bound is not far inside the truth)
    m = jaxworm.derive(apply_factors(jaxworm.PROTOTYPE, factors), direction)
    crit = float(timestep.critical_time_step(m))
    half, at, beyond = stability.growth_rates(m, load, freq, [0.5 * crit, crit, 1.4 * crit], periods=20)
    assert at <= half + 10.0, (half, at)
    assert beyond > 1e4, beyond


def test_a_step_past_the_bound_is_refused_on_the_command_line(tmp_path, capsys):
    crit = float(timestep.critical_time_step(jaxworm.derive(jaxworm.PROTOTYPE, "push")))
    assert crit < 3.0e-6
    out = tmp_path / "s.csv"
    rc = main(["simulate", "--dt", "3.0e-6", "--load", "500", "--frequency", "135", "--cycles", "4", "--out", str(out)])
    assert rc == 2 and not out.exists()
    assert "exceeds the stability limit" in capsys.readouterr().err
