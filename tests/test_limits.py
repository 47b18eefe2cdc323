"""Every limit against a hand calculation of one case, the prototype inside all of them, and the
envelope that grows with the parts (jaxworm.physics.limits, jaxworm.physics.geometry.grow_envelope).

The numbers in each test were worked out by hand (or with a calculator) from the formula named in
the limit's docstring; the code computes them its own way.
"""

import math

import jax
import jax.numpy as jnp
import numpy as np
import pytest

from jaxworm import PROTOTYPE, derive
from jaxworm.physics import factors as fct
from jaxworm.physics import geometry, limits

ROWS = {r["name"]: r for r in limits.table(PROTOTYPE)}
SF = limits.SAFETY_FACTOR


def value(name, design=PROTOTYPE, load_N=0.0):
    v, a = limits.evaluate(design, load_N)[name]
    return float(v), float(a)


def test_the_prototype_passes_every_limit_with_a_positive_margin():
    assert SF == 1.5
    assert set(ROWS) == set(limits.NAMES) and len(limits.NAMES) == len(set(limits.NAMES))
    bad = {n: r["margin"] for n, r in ROWS.items() if not r["margin"] > 0.0}
    assert not bad
    s = limits.summary(PROTOTYPE)
    assert bool(s["valid"]) and bool(s["buildable"])
    assert limits.NAMES[int(s["binding"])] == "screw_in_stack_bore"  # its tightest fit: 1.3 %


def test_margin_is_a_fraction_of_the_allowed_value():
    assert limits.margin(8.0, 10.0, lower=False) == pytest.approx(0.2)
    assert limits.margin(12.0, 10.0, lower=False) == pytest.approx(-0.2)
    assert limits.margin(12.0, 10.0, lower=True) == pytest.approx(0.2)


def test_load_case():
    # the stack's blocked force through its bond layers: ceramic A = pi/4 15.6^2 (1 - 1/1.4^2) = 93.617 mm^2,
    # k_s = 30 GPa A / 30 mm = 93.617 N/um, k_i = 35.4 + 0.02 x 300 = 41.4 N/um: 3300 x 41.4 / 135.02 = 1011.9 N
    assert float(limits.stack_push_force_N(PROTOTYPE)) == pytest.approx(1011.87, rel=1e-5)
    # which the contact law of the model takes as the top of its range (PL), within its polynomial fit
    assert float(limits.stack_push_force_N(PROTOTYPE)) == pytest.approx(1012.0, rel=2e-3)
    assert float(limits.structural_load_N(PROTOTYPE, 500.0)) == pytest.approx(1011.87, rel=1e-5)
    assert float(limits.structural_load_N(PROTOTYPE, 2000.0)) == 2000.0


def test_the_push_force_sees_the_stack_base_as_the_model_does_wherever_the_fit_puts_the_compliance():
    # the largest force the stack pushes with is its blocked force seen through what the stack's own law
    # puts in series with the ceramic (the bond layers and the base contact, stack.equivalent_stiffness),
    # as the model's top of the contact law is; by hand F_b / (1 + k_s (1 / k_i + c_base))
    from jaxworm.studies.analyses.uncertainty import place_compliance

    c_base = 1e-8
    d = PROTOTYPE.replace(stack_base_compliance_m_per_N=c_base)
    area = float(geometry.stack_area_m2(d))
    f_b = float(d.stack_blocked_stress_Pa) * area
    k_s = float(d.pzt_youngs_modulus_Pa) * area / float(d.stack_length_m)
    k_i = float(d.bond_layer_stiffness_N_per_m + d.bond_layer_stiffening_per_m * d.stack_preload_N)
    assert float(limits.stack_push_force_N(d)) == pytest.approx(f_b / (1.0 + k_s * (1.0 / k_i + c_base)), rel=1e-12)
    # the uncertainty study moves a share of the fitted loop compliance from the bond layers to the base:
    # the load the structure carries must not move with it
    moved = place_compliance(PROTOTYPE, [0.5, 0.0, 0.0, 0.5])
    assert float(moved.stack_base_compliance_m_per_N) > 0.0
    assert float(limits.stack_push_force_N(moved)) == pytest.approx(float(limits.stack_push_force_N(PROTOTYPE)),
                                                                    rel=1e-12)


def test_model_limits():
    assert value("spring_index") == pytest.approx((14.0, 3.0))  # 14 mm coil on 1 mm wire
    assert ROWS["spring_index"]["margin"] == pytest.approx(11.0 / 3.0)
    assert ROWS["stator_range_low"]["margin"] == pytest.approx(0.4)  # (42 - 30) / 30
    assert ROWS["stator_range_high"]["margin"] == pytest.approx(0.4)  # (70 - 42) / 70
    # d2 = 10 - 0.6495 x 1.5 = 9.02575 mm: tan alpha = 1.5 / (pi 9.02575) = 0.052900; tan rho' = 0.12 / cos 30
    tan_a, tan_r = value("self_locking")
    assert tan_a == pytest.approx(0.052900, rel=1e-4) and tan_r == pytest.approx(0.138564, rel=1e-5)
    assert value("thread_core") == pytest.approx((1.84035e-3, 10e-3))
    assert value("nut_ring") == pytest.approx((20e-3, 11e-3))
    assert value("casing_end_bore") == pytest.approx((43e-3, 11e-3))


def test_a_motor_curve_that_does_not_fall_is_outside_the_model():
    # the bilinear HUSM curve falls from T_b at rest through (n_r, T_r) to zero torque at n_f: with n_f at
    # or below n_r its upper branch rises with speed (or is a division by zero), and the runs run away
    assert ROWS["motor_speed_curve"]["margin"] == pytest.approx(1.0 - 86.0 / 114.6)
    assert ROWS["motor_torque_curve"]["margin"] == pytest.approx(0.4)  # (0.10 - 0.06) / 0.10
    for bad in ({"husm_free_speed_rpm": 85.9}, {"husm_free_speed_rpm": 86.0}, {"husm_rated_torque_Nm": 0.12},
                {"husm_rated_speed_rpm": 0.0}, {"husm_rated_torque_Nm": 0.0}):
        assert not bool(fct.feasible(PROTOTYPE.replace(**bad))), bad
    assert bool(fct.feasible(PROTOTYPE.replace(husm_free_speed_rpm=86.5)))


def test_fits():
    # the screw with 0.5 mm radial clearance in the ring's bore of 15.6 / 1.4 = 11.143 mm
    assert value("screw_in_stack_bore") == pytest.approx((11e-3, 11.142857e-3))
    assert ROWS["screw_in_stack_bore"]["margin"] == pytest.approx(1.0 - 11.0 / 11.142857, rel=1e-6)
    assert value("coupler_clears_screw") == pytest.approx((11e-3, 13e-3))  # coil 14 mm - wire 1 mm
    assert value("nuts_in_tube") == pytest.approx((20e-3, 46e-3))  # tube bore 49 - 2 x 1.5 mm
    assert value("stack_in_tube") == pytest.approx((15.6e-3 * 2.22, 46e-3))  # the springs' 9.5 mm coils beside it
    assert value("supports_in_tube") == pytest.approx((40e-3, 46e-3))
    assert value("stator_in_casing") == pytest.approx((42e-3, 43e-3))  # casing bore 49 - 2 x 3 mm
    assert value("parts_in_tube_length") == pytest.approx((36e-3, 90e-3))  # 2 (10 + 3) + 2 x 5 mm
    # and where they fail
    assert value("screw_in_stack_bore", fct.apply_factors(PROTOTYPE, {"nut_diameter": 1.2}))[0] == pytest.approx(13e-3)
    big = fct.apply_factors(PROTOTYPE, {"stator_diameter": 1.2}, envelope="fixed")
    assert limits.table(big)[limits.NAMES.index("stator_in_casing")]["holds"] is False


def test_housing_stress_and_buckling():
    f = float(limits.stack_push_force_N(PROTOTYPE))
    # the tube under its M49 x 1 joint thread: root 49 - 1.2269 = 47.7731 mm over the 46 mm bore
    area = math.pi / 4 * (47.7731**2 - 46.0**2) * 1e-6  # 130.59 mm^2
    assert value("tube_stress") == pytest.approx((f / area, 355e6 / SF), rel=1e-4)
    casing = math.pi / 4 * (49.0**2 - 43.0**2) * 1e-6  # 433.54 mm^2
    assert value("casing_stress") == pytest.approx((f / casing, 255e6 / SF), rel=1e-6)
    # thin-tube buckling, E 210 GPa, nu 0.3, R 23.8 mm, t 1.5 mm: sqrt(R/t)/16 = 0.24896,
    # gamma = 1 - 0.901 (1 - e^-0.24896) = 0.80143, E t / (R sqrt(3 (1 - nu^2))) = 8.0104 GPa
    assert float(limits.thin_tube_buckling_stress_Pa(210e9, 0.3, 0.0238, 0.0015)) == pytest.approx(6.4198e9, rel=1e-4)


def test_support_plate_bending():
    # Roark, outer edge fixed, inner edge free, W along the inner edge: sigma = beta W / t^2 with
    # beta = 0.8883 at b/a = 5.5/20, nu = 0.27 (integrated from the plate equation, below)
    s = float(limits.annular_plate_stress_Pa(1000.0, 20e-3, 5.5e-3, 3e-3, 0.27))
    assert s == pytest.approx(0.8883 * 1000.0 / 9e-6, rel=1e-3)
    # an independent check: the plate equation D (1/r (r w')')' = W / (2 pi r) solved by collocation
    from scipy.integrate import solve_bvp

    a, b, t, nu, w = 20e-3, 5.5e-3, 3e-3, 0.27, 1000.0
    dd = 210e9 * t**3 / (12 * (1 - nu**2))

    def rhs(r, y):  # y = (theta, theta')
        return np.vstack([y[1], w / (2 * np.pi * dd * r) - y[1] / r + y[0] / r**2])

    def bc(ya, yb):  # M_r(b) = 0, theta(a) = 0
        return np.array([ya[1] + nu * ya[0] / b, yb[0]])

    r = np.linspace(b, a, 200)
    sol = solve_bvp(rhs, bc, r, np.zeros((2, r.size)), tol=1e-10)
    th, dth = sol.sol(r)
    moments = np.concatenate([dd * (dth + nu * th / r), dd * (th / r + nu * dth)])
    assert s == pytest.approx(6 * np.max(np.abs(moments)) / t**2, rel=1e-4)
    # the prototype at the stack's 1012 N
    f = float(limits.stack_push_force_N(PROTOTYPE))
    assert value("support_plate_bending")[0] == pytest.approx(0.8883 * f / 9e-6, rel=1e-3)


def test_thread_shear_and_bearing():
    # M10 x 1.5 over 10 mm: D1 = 10 - 1.0825 x 1.5 = 8.37625 mm, the screw's stripping area
    # pi L D1 (1/2 + tan 30 (d2 - D1) / P) = 197.36 mm^2 (the nut's, 0.875 pi L d = 274.9 mm^2, is larger)
    assert float(limits.thread_shear_area_m2(10e-3, 1.5e-3, 10e-3)) == pytest.approx(197.36e-6, rel=1e-4)
    f = float(limits.stack_push_force_N(PROTOTYPE))
    assert value("thread_shear") == pytest.approx((f / 197.36e-6, 355e6 / math.sqrt(3) / SF), rel=1e-4)
    # flank pressure W / (0.5413 pi d2 L): 1000 N on d2 = 9.02575 mm over 10 mm -> 6.515 MPa
    assert float(limits.thread_bearing_pressure_Pa(1000.0, 10e-3, 1.5e-3, 10e-3)) == pytest.approx(6.5152e6, rel=1e-4)
    assert value("thread_bearing")[1] == pytest.approx(630e6 / SF)  # VDI 2230 p_G of C45


def test_screw_stress_and_buckling():
    f = float(limits.stack_push_force_N(PROTOTYPE))
    assert value("screw_stress") == pytest.approx((f / 57.99e-6, 355e6 / SF), rel=1e-3)  # ISO 898 A_s of M10: 58.0 mm^2
    # core d3 = 8.15965 mm: A = 52.29 mm^2, k = d3/4; over 210 mm L/k = 102.9 < (2 pi^2 E / S_y)^0.5 = 108.1:
    # Johnson A [S_y - (S_y L/k / 2 pi)^2 / E] = 10139 N; over 500 mm Euler pi^2 E A / (L/k)^2 = 1804 N
    area, k = 52.2917e-6, 8.15965e-3 / 4
    assert float(limits.column_buckling_load_N(210e9, 355e6, area, k, 0.21)) == pytest.approx(10139.4, rel=1e-4)
    assert float(limits.column_buckling_load_N(210e9, 355e6, area, k, 0.50)) == pytest.approx(1803.99, rel=1e-4)
    assert value("screw_buckling") == pytest.approx((f, 10139.4 / SF), rel=1e-4)


def test_stack_compression():
    # (P0 + F) / A = (300 + 1011.87) N / 93.617 mm^2 = 14.013 MPa against PI's 30 MPa
    assert value("stack_compression") == pytest.approx((14.013e6, 30e6 / SF), rel=1e-4)
    # at an operating load above the stack's push: (300 + 1500) / 93.617 mm^2
    assert value("stack_compression", load_N=1500.0)[0] == pytest.approx(1800.0 / 93.617e-6, rel=1e-4)


def test_coupler_wire_stress():
    # C = 14: K_i = (4 C^2 - C - 1) / (4 C (C - 1)) = 769/728; 32 x 0.1 N m / (pi 1 mm^3) x K_i = 1076.0 MPa
    assert value("coupler_wire_stress")[0] == pytest.approx(1075.96e6, rel=1e-5)
    # music wire of 1 mm: S_ut = 2211 MPa, 0.78 S_ut = 1724.6 MPa; of 0.5 mm 2211 / 0.5^0.145 = 2444.8 MPa
    assert value("coupler_wire_stress")[1] == pytest.approx(0.78 * 2211e6 / SF)
    assert float(limits.music_wire_bending_yield_Pa(0.5e-3)) == pytest.approx(0.78 * 2444.77e6, rel=1e-5)
    # a thinner wire does not hold the stall torque's wind-up
    thin = fct.apply_factors(PROTOTYPE, {"coupler_wire_diameter": 0.8})
    assert not limits.table(thin)[limits.NAMES.index("coupler_wire_stress")]["holds"]


def test_motor_torque():
    # a nut carrying the 2 N spline drag: r = 4.5129 mm, tan(alpha + rho') with 1.3 x 0.12 / cos 30 = 0.18013
    # and tan alpha = 0.0529: 0.23527; face 1.3 x 0.15 on r_f = 2/3 (10^3 - 5^3)/(10^2 - 5^2) = 7.7778 mm
    need = 2.0 * (4.512875e-3 * 0.235272 + 0.195 * 7.77778e-3)
    assert value("motor_torque") == pytest.approx((need, 0.10 / SF), rel=1e-4)


def test_limits_are_traceable_and_batched():
    lead = jnp.array([1.0, 2.0, 2.4])
    batch = fct.apply_factors(PROTOTYPE, {"thread_lead": lead})
    arr = jax.jit(limits.margin_array)(batch)
    assert arr.shape == (3, len(limits.NAMES))
    s = limits.summary(batch)
    assert s["valid"].tolist() == [True, True, False]  # 2.4 is no longer self-locking
    g = jax.grad(lambda x: limits.margins(fct.apply_factors(PROTOTYPE, {"coupler_wire_diameter": x}))[
        "coupler_wire_stress"])(1.0)
    assert float(g) > 0.0  # a thicker wire: more margin
    d = limits.describe(batch)
    assert d["buildable"].tolist() == [True, True, False]
    assert d["binding_limit"][2] == "self_locking" and d["binding_limit"][0] == ""
    assert "self_locking" in d["violated_limits"][2]


def test_a_grown_part_grows_its_envelope_and_mass():
    fixed = fct.apply_factors(PROTOTYPE, {"stator_diameter": 1.5}, envelope="fixed")
    grown = fct.apply_factors(PROTOTYPE, {"stator_diameter": 1.5})
    # the 63 mm stator keeps the prototype's 0.5 mm clearance and 3 mm casing walls: 63 + 1 + 6 = 70 mm
    assert float(fixed.housing_outer_diameter_m) == pytest.approx(49e-3)
    assert float(grown.housing_outer_diameter_m) == pytest.approx(70e-3)
    assert float(grown.nut_support_outer_radius_m) == pytest.approx(20e-3 + 10.5e-3)  # its gap to the tube kept
    assert value("stator_in_casing", grown) == pytest.approx((63e-3, 64e-3))
    m_f, m_g = geometry.mass_breakdown(fixed), geometry.mass_breakdown(grown)
    for part in ("housing_tube", "casings", "nut_supports"):
        assert float(m_g[part]) > float(m_f[part])
    assert float(m_g["husms"]) == pytest.approx(float(m_f["husms"]))  # the motors are the same
    # and stiffness and damping follow: a wider tube and casing are stiffer, the wider plate softer
    mf, mg = derive(fixed), derive(grown)
    assert float(mg.k_tube) > float(mf.k_tube) and float(mg.k_mount) > float(mf.k_mount)
    assert float(mg.k_hold) < float(mf.k_hold) and float(mg.c_tube) != float(mf.c_tube)
    # a smaller stator shrinks it until the stack with its springs sets the tube: 34.63 + 1 + 3 = 38.63 mm
    small = fct.apply_factors(PROTOTYPE, {"stator_diameter": 30.0 / 42.0})
    assert float(small.housing_outer_diameter_m) == pytest.approx(15.6e-3 * 2.22 + 1e-3 + 3e-3)
    assert float(geometry.total_mass_kg(small)) < float(geometry.total_mass_kg(PROTOTYPE))
    # longer supports lengthen the tube by as much
    thick = fct.apply_factors(PROTOTYPE, {"nut_support_thickness": 2.0})
    assert float(geometry.tube_length_m(thick) - geometry.tube_length_m(PROTOTYPE)) == pytest.approx(2 * 3e-3)
    # the base design keeps its envelope exactly in both
    assert fct.apply_factors(PROTOTYPE, {"stator_diameter": 1.0}) == PROTOTYPE
