"""The lumped-parameter actuator model: derived parameters, state and the forces of one step.

Degrees of freedom, in the *load frame* (y along the motion the actuator drives, the load F opposing
+y; pushing a compressive load y points up, pulling a tensile one y points down):

* housing: three nodes on a chain fixed at the mounting flange (lower casing ``A``, tube middle ``M``,
  upper casing ``B``), springs E A / L and joint damping (paper Fig. 9b);
* feed screw: two masses, ``s1`` at the driving nut and ``s2`` at the holding nut, joined by the
  screw span E A / L;
* driving nut (rides the stack; the upper nut when pushing) and holding nut (bears on its support;
  the lower nut when pushing): axial position and turn angle each;
* stack top: a third of the ceramic plus the cap, on the stack's load-dependent spring;
* two HUSM rotors, each on its torsion-spring coupler to its nut.

Pushing, the stack and the holding support sit on the lower casing ``A`` (next to the mount) and the
load acts at the driving-side screw end; pulling, both sit on the upper casing ``B`` and the load acts
at the holding-side screw end. The casing wall between a nut support and the stack support lies in
the stack's load path when pushing and in the holding path when pulling. Otherwise the two
directions are mirror images, as the paper says (section 2).

Contacts: stack top on driving nut and holding nut on its support are unilateral linear contacts
with friction on the face; each nut meets the screw on a bilinear Greenwood-Williamson flank with
LuGre friction (:mod:`jaxworm.physics.clamp`). Simplifications, each with its reason:

* the load is a constant force by default (the paper's "constant load"); as an option
  (:data:`LOAD_MODELS`, ``hung-mass``) it is the weight of a mass M = F / g hung rigidly at the load
  point, as the prototype was tested ("a discrete range of suspended weights", section 2): the
  load-side screw mass carries M's inertia as well as its weight M g = F (:func:`hang_load`). The
  weight ramps in over the first period in both modes (a weight lowered on, not dropped); the mass is
  there from the start;
* the couplers have one rate both ways and no angular limit by default (the paper's model: its
  section 4 names both as left out); as an option (Design fields ``coupler_opened_stiffness_ratio``,
  ``coupler_stop_angle_rad``, ``coupler_stop_stiffness_ratio``) a coupler twisted open is softer than
  one wound up and a stop engages beyond an angle (:func:`jaxworm.physics.motor.coupler_torque`,
  :data:`COUPLER_WINDS`);
* gravity on the parts is left out (0.8 kg against loads of hundreds of newtons);
* the stack base is fixed to its support (the preload keeps it seated; it never carries tension);
* only the load-bearing flank of each thread is modelled: in the load frame nothing pushes a nut
  towards +y relative to the screw except through that flank, and the thread clearance (~0.1 mm)
  is much larger than the ~40 um a nut can lag in one period (a lag beyond ``THREAD_CLEARANCE_M``
  is reported as status ``clearance``);
* the stack stiffness is evaluated at the stack load of the previous step (one step, ~1 us, against
  periods of milliseconds) so the step stays explicit.
"""

from __future__ import annotations

import dataclasses
import math
from typing import NamedTuple

import jax
import jax.numpy as jnp

from . import clamp, contact, friction, geometry, housing, motor, stack
from .design import Design, pytree_dataclass

#: Axial thread clearance (m) beyond which the missing second flank would engage [est.]:
#: ISO 965 6H/6g M10 fits leave ~0.1 mm of axial play.
THREAD_CLEARANCE_M = 100e-6

DIRECTIONS = ("push", "pull")

#: Standard gravity (m/s^2, CGPM 1901): a hung load of F newtons is a mass of F / g kilograms.
STANDARD_GRAVITY = 9.80665
#: How the load is applied: a constant force (the paper's model) or a hung mass with its weight.
LOAD_MODELS = ("force", "hung-mass")

#: Which way a positive twist phi - theta turns each coupler's spring (driving side, holding side): +1
#: winds it up, -1 opens it. The two nuts turn opposite ways (paper Fig. 2b,d), so like springs work in
#: opposite senses while both motors twist their couplers positive; which of the two is wound up is
#: not printed [est.]: the driving side (in both directions: pulling, roles and rotary directions
#: both reverse, section 2). Only ``coupler_opened_stiffness_ratio`` != 1 makes it matter.
COUPLER_WINDS = (1.0, -1.0)


def load_model_weight(load_model: str) -> float:
    """0.0 for ``force`` (a constant force), 1.0 for ``hung-mass``; a clear error otherwise."""
    if load_model not in LOAD_MODELS:
        raise ValueError(f"unknown load model {load_model!r}; use 'force' or 'hung-mass'")
    return 1.0 if load_model == "hung-mass" else 0.0


def direction_weight(direction: str) -> float:
    """1.0 for ``push`` (compressive load), 0.0 for ``pull`` (tensile); a clear error otherwise."""
    if direction not in DIRECTIONS:
        raise ValueError(f"unknown direction {direction!r}; use 'push' or 'pull'")
    return 1.0 if direction == "push" else 0.0


@pytree_dataclass
class Model:
    """Lumped parameters of one design in one direction (SI units; see :func:`derive`)."""

    push: float  # 1.0 pushing, 0.0 pulling (a float so that directions batch under vmap)
    hung_mass_kg: float  # a hung load's mass at the load point (0: a constant force; see hang_load)
    # masses (kg) and inertias (kg m^2)
    m_A: float
    m_M: float
    m_B: float
    m_s1: float
    m_s2: float
    m_nut: float
    J_nut: float
    m_top: float
    J_rotor: float
    # housing and screw springs (N/m) and dampers (N s/m)
    k_mount: float
    k_tube: float  # each of the two tube halves
    k_section: float  # casing wall between a nut support and a stack support
    k_screw: float
    c_mount: float
    c_tube: float
    c_screw: float
    # stack
    free_stroke_m: float
    stroke_slope_per_Hz: float
    blocked_force_N: float
    preload_N: float
    springs_N_per_m: float
    kse_coefficients: jax.Array  # shape (6,): k_se(P) polynomial in P / F_b (N/m)
    c_stack: float
    # contacts
    k_face: float  # stack top on driving nut (N/m)
    k_hold: float  # holding nut on its support: face in series with the support plate (N/m)
    c_face: float
    c_hold: float
    thread_k1: float
    thread_delta1: float
    thread_k2: float
    c_thread: float
    release_load_N: float  # P1
    # clamp geometry
    p_m_per_rad: float
    pitch_radius_m: float
    face_radius_m: float
    cos_alpha: float
    sin_alpha: float
    cos_beta: float
    thread_lugre: friction.LuGre
    face_lugre: friction.LuGre
    # motor and coupler
    stall_torque_Nm: float
    rated_torque_Nm: float
    rated_speed_rad_per_s: float
    free_speed_rad_per_s: float
    k_coupler: float  # wound up
    c_coupler: float
    k_coupler_opened: float  # twisted open (k_coupler unless the option is on)
    k_coupler_stop: float  # the angular stop's rate (0: no stop)
    c_coupler_stop: float
    coupler_stop_angle_rad: float
    spline_friction_N: float
    spline_speed_m_per_s: float
    # bookkeeping
    total_mass_kg: float
    self_locking_margin: float


def derive(design: Design, direction: str | float = "push") -> Model:
    """Lumped parameters of ``design`` driven in ``direction`` (pure jax: differentiable, vmappable)."""
    d = design
    w = direction_weight(direction) if isinstance(direction, str) else direction
    masses = geometry.mass_breakdown(d)

    # feed screw and nuts
    d2 = geometry.pitch_diameter_m(d)
    r_m = 0.5 * d2
    a_s = geometry.screw_stress_area_m2(d)
    m_screw = masses["feed_screw"]
    m_nut = 0.5 * masses["clamping_nuts"]
    j_coupler = geometry.coupler_inertia_kgm2(d)
    j_nut = geometry.nut_inertia_kgm2(d) + 0.5 * j_coupler  # half the coupler turns with the nut
    k_screw = housing.bar_stiffness(d.screw_youngs_modulus_Pa, a_s, geometry.screw_span_m(d))
    alpha = clamp.pitch_angle(d.thread_lead_m, r_m)
    face_r = clamp.annulus_friction_radius(0.5 * d.nut_outer_diameter_m, 0.5 * d.screw_diameter_m)

    # stack
    a_st = geometry.stack_area_m2(d)
    k_ceramic = housing.bar_stiffness(d.pzt_youngs_modulus_Pa, a_st, d.stack_length_m)
    f_b = d.stack_blocked_stress_Pa * a_st
    kse = stack.stiffness_polynomial(
        f_b,
        ceramic_N_per_m=k_ceramic,
        preload_N=d.stack_preload_N,
        k_i0_N_per_m=d.bond_layer_stiffness_N_per_m,
        k_i1_per_m=d.bond_layer_stiffening_per_m,
        springs_N_per_m=d.preload_spring_stiffness_N_per_m,
        base_compliance_m_per_N=d.stack_base_compliance_m_per_N,
    )
    m_top = masses["pzt_stack"] / 3.0 + d.stack_cap_mass_kg  # paper: end mass = 1/3 of the stack
    m_stack_base = masses["pzt_stack"] * 2.0 / 3.0

    # housing chain
    casing_area = housing.tube_area_m2(d.housing_outer_diameter_m, d.casing_wall_m)
    k_mount = housing.bar_stiffness(
        d.casing_youngs_modulus_Pa, casing_area, d.casing_length_m - d.support_section_length_m
    )
    k_section = housing.bar_stiffness(d.casing_youngs_modulus_Pa, casing_area, d.support_section_length_m)
    # the supports' seats in the casing in series with the section between them (k / (1 + k c): k itself,
    # bit for bit, where the seats add nothing)
    k_section = k_section / (1.0 + k_section * d.housing_joint_compliance_m_per_N)
    k_tube = 2.0 * housing.bar_stiffness(
        d.tube_youngs_modulus_Pa,
        housing.tube_area_m2(d.housing_outer_diameter_m, d.tube_wall_m),
        geometry.tube_length_m(d),
    )
    end_mass = (
        0.5 * masses["casings"]
        + 0.5 * masses["husms"]
        + 0.5 * masses["nut_supports"]
        + 0.5 * masses["ball_splines"]
        + 0.5 * masses["couplers"]
        + 0.5 * masses["misc"]
        + 0.25 * masses["housing_tube"]
    )
    m_a = end_mass + w * m_stack_base
    m_b = end_mass + (1.0 - w) * m_stack_base
    m_m = 0.5 * masses["housing_tube"]
    zeta_h = d.housing_damping_ratio + 0.5 * d.tube_loss_factor

    # HUSM and coupler: the prototype's own motor curve (per-motor values in the design), carried to
    # another stator by the ratios of the paper's Eqs. 11-12 (jaxworm.physics.motor.scaled_curve)
    t_b, t_r, n_r, n_f = motor.scaled_curve(
        d.husm_stall_torque_Nm, d.husm_rated_torque_Nm, d.husm_rated_speed_rpm, d.husm_free_speed_rpm,
        d.stator_diameter_mm, d.husm_reference_stator_diameter_mm,
    )
    w_f = n_f * motor.RPM_TO_RAD_PER_S
    k_c = motor.coupler_stiffness_Nm_per_rad(
        d.coupler_wire_diameter_m, d.coupler_coil_diameter_m, d.coupler_turns, d.coupler_youngs_modulus_Pa
    )

    # thread contact: GW made bilinear through P1 and PL, in series with the elastic thread teeth.
    # P1: the load below which the held motor's torque (the coupler wound to T_b) starts to turn a
    # nut, the raising branch with the static coefficients (clamp.release_load).
    mu_s = d.static_to_coulomb_ratio
    p1 = clamp.release_load(
        t_b, d.thread_lead_m, r_m, mu_s * d.thread_friction, d.thread_half_angle_rad, mu_s * d.face_friction,
        face_r,
    )
    # PL: the largest screw-nut load of the working range. No nut carries more than the stack can
    # push: the stack's own blocked force with its bond layers, (k_se(0) - k_t) d0 (stack.py), is
    # the top of the range (the bare ceramic's F_b, which the bond layers cannot deliver, put the
    # secant k2 over loads 4x those the nuts carry, where the GW curve is stiffer).
    pl = jnp.maximum(stack.effective_blocked_force(kse, f_b, k_ceramic, d.preload_spring_stiffness_N_per_m),
                     2.0 * p1)
    # a breakpoint below 1% of PL (a motor with almost no torque) is taken at 1%: the first branch
    # of the bilinear law stays defined and the law tends to a single line
    p1 = jnp.maximum(p1, 0.01 * pl)
    e_star = contact.effective_modulus(
        d.screw_youngs_modulus_Pa, d.screw_poisson_ratio, d.screw_youngs_modulus_Pa, d.screw_poisson_ratio
    )
    k1, delta1, k2 = contact.bilinear_from_gw(
        p1,
        pl,
        d.roughness_sigma_m,
        asperity_radius_m=d.asperity_radius_m,
        asperity_density_per_m2=d.asperity_density_per_m2,
        area_m2=geometry.flank_area_m2(d),
        modulus_Pa=e_star,
    )
    # k_a: the paper's adjustment coefficient reconciles the contact law with the measured actuator
    # (it absorbs the rigidised cap-nut and stack-support faces); it acts on the contact stiffness
    # at a given load, see contact.adjust_stiffness for why not on the GW load
    k1, delta1, k2 = contact.adjust_stiffness(k1, delta1, k2, d.contact_adjustment)
    # VDI 2230 resilience of the engaged thread (0.5 d over the core) and of the nut (0.4 d)
    a_d3 = 0.25 * math.pi * geometry.minor_diameter_m(d) ** 2
    a_nom = 0.25 * math.pi * d.screw_diameter_m**2
    k_teeth = 1.0 / (0.5 * d.screw_diameter_m / (d.screw_youngs_modulus_Pa * a_d3)
                     + 0.4 * d.screw_diameter_m / (d.screw_youngs_modulus_Pa * a_nom))
    k1, delta1, k2 = contact.bilinear_in_series(k1, delta1, k2, k_teeth)

    k_plate = housing.plate_stiffness(
        d.nut_support_youngs_modulus_Pa,
        d.nut_support_poisson_ratio,
        d.nut_support_thickness_m,
        d.nut_support_outer_radius_m,
        d.nut_support_roark_coefficient,
    )
    k_face = d.face_contact_stiffness_N_per_m
    k_hold = contact.series(k_face, k_plate)

    def lugre(mu):
        return friction.LuGre(
            mu_coulomb=mu,
            mu_static=d.static_to_coulomb_ratio * mu,
            stribeck_speed_m_per_s=d.stribeck_speed_m_per_s,
            sigma0_per_m=mu / d.presliding_m,
            sigma1_s_per_m=d.bristle_damping_s_per_m,
            sigma2_s_per_m=d.viscous_friction_s_per_m * mu,
        )

    zc = d.contact_damping_ratio
    k_se0 = stack.polynomial_stiffness(0.0, kse, f_b)
    # the coupler's stop: a contact of the stop's rate, damped like the other contacts (c ~ sqrt(k), taken
    # as sqrt(ratio) times that of k_c so that a ratio of 0, no stop, keeps every gradient finite)
    stop_on = d.coupler_stop_stiffness_ratio > 0.0
    stop_ratio = jnp.where(stop_on, d.coupler_stop_stiffness_ratio, 1.0)
    c_stop = jnp.where(stop_on, jnp.sqrt(stop_ratio) * housing.damping(k_c, j_nut, zc), 0.0)
    return Model(
        push=w,
        hung_mass_kg=0.0,
        m_A=m_a,
        m_M=m_m,
        m_B=m_b,
        m_s1=0.5 * m_screw,
        m_s2=0.5 * m_screw,
        m_nut=m_nut,
        J_nut=j_nut,
        m_top=m_top,
        J_rotor=geometry.rotor_inertia_kgm2(d) + 0.5 * j_coupler,
        k_mount=k_mount,
        k_tube=k_tube,
        k_section=k_section,
        k_screw=k_screw,
        c_mount=housing.damping(k_mount, m_a, zeta_h),
        c_tube=housing.damping(k_tube, m_m, zeta_h),
        c_screw=housing.damping(k_screw, 0.5 * m_screw, 0.5 * d.screw_loss_factor),
        free_stroke_m=f_b / k_ceramic,
        stroke_slope_per_Hz=d.stack_stroke_slope_per_Hz,
        blocked_force_N=f_b,
        preload_N=d.stack_preload_N,
        springs_N_per_m=d.preload_spring_stiffness_N_per_m,
        kse_coefficients=kse,
        c_stack=housing.damping(k_se0, m_top, d.stack_damping_ratio),
        k_face=k_face,
        k_hold=k_hold,
        c_face=housing.damping(k_face, m_nut, zc),
        c_hold=housing.damping(k_hold, m_nut, zc),
        thread_k1=k1,
        thread_delta1=delta1,
        thread_k2=k2,
        c_thread=housing.damping(k2, m_nut, zc),
        release_load_N=p1,
        p_m_per_rad=clamp.lead_per_radian(d.thread_lead_m),
        pitch_radius_m=r_m,
        face_radius_m=face_r,
        cos_alpha=jnp.cos(alpha),
        sin_alpha=jnp.sin(alpha),
        cos_beta=jnp.cos(d.thread_half_angle_rad),
        thread_lugre=lugre(d.thread_friction),
        face_lugre=lugre(d.face_friction),
        stall_torque_Nm=t_b,
        rated_torque_Nm=t_r,
        rated_speed_rad_per_s=n_r * motor.RPM_TO_RAD_PER_S,
        free_speed_rad_per_s=w_f,
        k_coupler=k_c,
        c_coupler=housing.damping(k_c, j_nut, d.coupler_damping_ratio),
        k_coupler_opened=d.coupler_opened_stiffness_ratio * k_c,
        k_coupler_stop=d.coupler_stop_stiffness_ratio * k_c,
        c_coupler_stop=c_stop,
        coupler_stop_angle_rad=d.coupler_stop_angle_rad,
        spline_friction_N=d.spline_friction_N,
        spline_speed_m_per_s=d.spline_friction_speed_m_per_s,
        total_mass_kg=geometry.total_mass_kg(d),
        self_locking_margin=clamp.self_locking_margin(
            d.thread_lead_m, r_m, d.thread_friction, d.thread_half_angle_rad
        ),
    )


class State(NamedTuple):
    """Instantaneous state of one actuator (load frame; m, rad, m/s, rad/s)."""

    y_A: jax.Array
    y_M: jax.Array
    y_B: jax.Array
    y_s1: jax.Array
    y_s2: jax.Array
    y_d: jax.Array  # driving nut
    y_h: jax.Array  # holding nut
    y_t: jax.Array  # stack top
    th_d: jax.Array  # driving nut angle
    th_h: jax.Array  # holding nut angle
    ph_d: jax.Array  # driving-side rotor angle
    ph_h: jax.Array  # holding-side rotor angle
    v_A: jax.Array
    v_M: jax.Array
    v_B: jax.Array
    v_s1: jax.Array
    v_s2: jax.Array
    v_d: jax.Array
    v_h: jax.Array
    v_t: jax.Array
    w_d: jax.Array
    w_h: jax.Array
    wr_d: jax.Array
    wr_h: jax.Array
    z_td: jax.Array  # bristles: driving thread, holding thread, driving face, holding face
    z_th: jax.Array
    z_fd: jax.Array
    z_fh: jax.Array
    stack_load_N: jax.Array  # stack-top load of the last step, for k_se(P)


def hang_load(m: Model, load_N, hung) -> Model:
    """``m`` with its load of ``load_N`` (N) applied as a hung mass where ``hung`` is 1 (M = F / g at the
    load point: :func:`inertias` adds it to the load-side screw mass, the load's force stays F = M g) and
    as a constant force where 0 (M = 0: the model unchanged, bit for bit). Traced or numpy, element-wise."""
    return dataclasses.replace(m, hung_mass_kg=hung * load_N / STANDARD_GRAVITY)


def coupler_laws(m: Model) -> tuple[dict, dict]:
    """The keyword arguments of :func:`jaxworm.physics.motor.coupler_torque` (less the damping ``c``) of
    the driving-side and the holding-side coupler."""
    base = dict(k_wound=m.k_coupler, k_opened=m.k_coupler_opened, stop_angle_rad=m.coupler_stop_angle_rad,
                k_stop=m.k_coupler_stop)
    return tuple({**base, "winds": sense} for sense in COUPLER_WINDS)


def stall_winds(m: Model):
    """(driving, holding): each coupler's twist (rad) when it carries the motors' stall torque, the wind-up
    of a held nut (T_b / k_c with the default couplers)."""
    out = []
    for law in coupler_laws(m):
        k = m.k_coupler if law["winds"] > 0.0 else m.k_coupler_opened  # a positive twist's rate
        out.append(motor.coupler_twist_at(m.stall_torque_Nm, k=k, stop_angle_rad=m.coupler_stop_angle_rad,
                                          k_stop=m.k_coupler_stop))
    return tuple(out)


def initial_state(m: Model | None = None, dtype=jnp.float64) -> State:
    """All parts at rest at their reference positions, every contact just touching.

    With a model, both couplers start wound to the motors' stall torque (:func:`stall_winds`): the
    state the motors reach while their nuts are held, which shortens the start-up transient of the slow
    rotor-coupler mode.
    """
    z = jnp.zeros((), dtype)
    s = State(*([z] * len(State._fields)))
    if m is None:
        return s
    wd, wh = stall_winds(m)
    return s._replace(ph_d=jnp.asarray(wd, dtype), ph_h=jnp.asarray(wh, dtype))


POSITIONS = State._fields[:12]
VELOCITIES = State._fields[12:24]


def output_position(m: Model, s: State):
    """Screw position (m) at the load: driving-side mass pushing, holding-side mass pulling."""
    return m.push * s.y_s1 + (1.0 - m.push) * s.y_s2


def output_speed(m: Model, s: State):
    """Screw speed (m/s) at the load point."""
    return m.push * s.v_s1 + (1.0 - m.push) * s.v_s2


def flank_deltas(m: Model, s: State):
    """Interference (m) of the driving and the holding nut's loaded flank (< 0: the flank is open)."""
    dd = s.y_d - s.y_s1 + m.p_m_per_rad * s.th_d
    dh = s.y_h - s.y_s2 + m.p_m_per_rad * s.th_h
    return dd, dh


def _unilateral(k, c, penetration, rate):
    """Penalty contact load (N, >= 0): spring plus damper, never pulling."""
    return jnp.maximum(k * penetration + c * rate, 0.0) * (penetration > 0.0)


class Forces(NamedTuple):
    """Generalised forces on every degree of freedom (N and N m), ordered like the positions."""

    f_A: jax.Array
    f_M: jax.Array
    f_B: jax.Array
    f_s1: jax.Array
    f_s2: jax.Array
    f_d: jax.Array
    f_h: jax.Array
    f_t: jax.Array
    t_d: jax.Array
    t_h: jax.Array
    t_rd: jax.Array
    t_rh: jax.Array


class Bristles(NamedTuple):
    """The four LuGre bristle states of a step, in the order of :class:`State`'s ``z_*`` fields.

    ``z`` (m) are the states after the step's implicit update, ``dz_dt`` (m/s) their rates over the
    step and ``v`` (m/s) the slip speeds they were updated at (driving and holding thread flanks,
    driving and holding nut faces).
    """

    z: tuple
    dz_dt: tuple
    v: tuple


def slip_speeds(m: Model, s: State) -> tuple:
    """Slip speeds (m/s) of the four friction interfaces at state ``s``: driving and holding flanks along
    the helix, driving and holding nut faces at their friction radius."""
    return (
        clamp.flank_slip_speed(s.w_d, s.v_d, s.v_s1, m.pitch_radius_m, m.cos_alpha, m.sin_alpha),
        clamp.flank_slip_speed(s.w_h, s.v_h, s.v_s2, m.pitch_radius_m, m.cos_alpha, m.sin_alpha),
        clamp.face_slip_speed(s.w_d, m.face_radius_m),
        clamp.face_slip_speed(s.w_h, m.face_radius_m),
    )


def update_bristles(m: Model, s: State, dt) -> Bristles:
    """The bristle states after one step of ``dt`` (s): backward Euler at the state's slip speeds.

    The friction laws' internal states are the only part of the model updated implicitly (LuGre's
    relaxation rate |v| sigma0 / g(v) is far too stiff for an explicit step); everything else is
    explicit, through :func:`forces`.
    """
    v = slip_speeds(m, s)
    lugre = (m.thread_lugre, m.thread_lugre, m.face_lugre, m.face_lugre)
    new = [friction.bristle_update(z, vi, dt, p) for z, vi, p in zip((s.z_td, s.z_th, s.z_fd, s.z_fh), v, lugre)]
    return Bristles(tuple(z for z, _ in new), tuple(dz for _, dz in new), v)


def forces(m: Model, s: State, b: Bristles, *, load_N, drive, stroke_m):
    """Generalised forces at state ``s`` with the friction interfaces at bristle states ``b``: the
    model's right-hand side (pure: no step size, no state update).

    ``drive`` is u/U, ``stroke_m`` the free stroke at the drive frequency, ``load_N`` the load
    magnitude (>= 0, opposing +y). Returns ``(Forces, stack_load_N)``: the stack-top load is what the
    next step's k_se(P) is evaluated at.
    """
    w = m.push
    y_sup = w * s.y_A + (1.0 - w) * s.y_B
    v_sup = w * s.v_A + (1.0 - w) * s.v_B
    (z_td, z_th, z_fd, z_fh), (dz_td, dz_th, dz_fd, dz_fh), (v_td, v_th, v_fd, v_fh) = b

    # stack: load-dependent stiffness at the last step's load, the casing section in series (push)
    k_se = stack.polynomial_stiffness(s.stack_load_N, m.kse_coefficients, m.blocked_force_N)
    x = s.y_t - y_sup
    xdot = s.v_t - v_sup
    # (reciprocals of parameters, not divisions by them: XLA hoists them out of the time loop)
    f_stack = stack.stack_load(x, stroke_m, drive, k_se, m.springs_N_per_m) / (1.0 + w * k_se * (1.0 / m.k_section))
    f_stack = f_stack - m.c_stack * xdot

    # stack top on the driving nut's face
    p_face = _unilateral(m.k_face, m.c_face, s.y_t - s.y_d, s.v_t - s.v_d)
    t_face_d = clamp.face_torque(p_face, z_fd, dz_fd, v_fd, m.face_lugre, m.face_radius_m)

    # holding nut on its support (the casing section in series when pulling)
    k_hold = 1.0 / (1.0 / m.k_hold + (1.0 - w) / m.k_section)
    p_hold = _unilateral(k_hold, m.c_hold, y_sup - s.y_h, v_sup - s.v_h)
    t_face_h = clamp.face_torque(p_hold, z_fh, dz_fh, v_fh, m.face_lugre, m.face_radius_m)

    # thread flanks
    geom = dict(p_m_per_rad=m.p_m_per_rad, pitch_radius_m=m.pitch_radius_m, cos_alpha=m.cos_alpha,
                sin_alpha=m.sin_alpha, cos_beta=m.cos_beta)

    def flank(y_n, v_n, th, om, y_s, v_s, z, dz, v_t):
        delta = clamp.flank_interference(y_n, y_s, th, m.p_m_per_rad)
        rate = (v_n - v_s) + m.p_m_per_rad * om
        elastic = contact.bilinear_load(delta, m.thread_k1, m.thread_delta1, m.thread_k2)
        p_ax = jnp.maximum(elastic + m.c_thread * rate, 0.0) * (delta > 0.0)
        return clamp.flank_forces(p_ax, z, dz, v_t, m.thread_lugre, **geom)

    fn_d, tq_d, fs_d = flank(s.y_d, s.v_d, s.th_d, s.w_d, s.y_s1, s.v_s1, z_td, dz_td, v_td)
    fn_h, tq_h, fs_h = flank(s.y_h, s.v_h, s.th_h, s.w_h, s.y_s2, s.v_s2, z_th, dz_th, v_th)

    # couplers and motors
    law_d, law_h = coupler_laws(m)
    tc_d = motor.coupler_torque(s.ph_d - s.th_d, s.wr_d - s.w_d, c=m.c_coupler, c_stop=m.c_coupler_stop, **law_d)
    tc_h = motor.coupler_torque(s.ph_h - s.th_h, s.wr_h - s.w_h, c=m.c_coupler, c_stop=m.c_coupler_stop, **law_h)
    curve = (m.stall_torque_Nm, m.rated_torque_Nm, m.rated_speed_rad_per_s, m.free_speed_rad_per_s)
    tm_d = motor.torque_at_speed(s.wr_d, *curve)
    tm_h = motor.torque_at_speed(s.wr_h, *curve)

    # screw span and housing chain
    f_sc = m.k_screw * (s.y_s1 - s.y_s2) + m.c_screw * (s.v_s1 - s.v_s2)
    f_mount = m.k_mount * s.y_A + m.c_mount * s.v_A
    f_am = m.k_tube * (s.y_A - s.y_M) + m.c_tube * (s.v_A - s.v_M)
    f_mb = m.k_tube * (s.y_M - s.y_B) + m.c_tube * (s.v_M - s.v_B)
    support_reaction = -f_stack - p_hold  # what the stack base and the holding support push on
    # ball-spline drag, Coulomb regularised by tanh (no state needed: it only stops a free screw)
    f_spline = -0.5 * m.spline_friction_N * jnp.tanh(jnp.stack([s.v_s1, s.v_s2]) * (1.0 / m.spline_speed_m_per_s))

    out = Forces(
        f_A=-f_mount - f_am + w * support_reaction,
        f_M=f_am - f_mb,
        f_B=f_mb + (1.0 - w) * support_reaction,
        f_s1=fs_d - f_sc - w * load_N + f_spline[0],
        f_s2=fs_h + f_sc - (1.0 - w) * load_N + f_spline[1],
        f_d=fn_d + p_face,
        f_h=fn_h + p_hold,
        f_t=f_stack - p_face,
        t_d=tq_d + t_face_d + tc_d,
        t_h=tq_h + t_face_h + tc_h,
        t_rd=tm_d - tc_d,
        t_rh=tm_h - tc_h,
    )
    return out, p_face


def compose(s: State, positions, velocities, b: Bristles, stack_load_N) -> State:
    """The state after a step: new positions and velocities (ordered like :data:`POSITIONS` and
    :data:`VELOCITIES`), the updated bristles and the stack load of the step."""
    return State(*positions, *velocities, *b.z, stack_load_N)


#: Loads (fractions of the blocked force) at which :func:`face_lag_gain` looks for its largest value.
_LAG_LOADS = tuple(i / 32 for i in range(33))


def face_lag_gain(m: Model):
    """The largest gain eps (-) of the stack force on the face load of the step before.

    :func:`forces` takes k_se at the stack-top load of the last step (the face contact's force P), so
    the stack's force f depends on that P: df/dP = k_se'(P) (f + k_t d0 u) / (k_se (1 + w k_se /
    k_section)) (with x eliminated through f). In the fastest mode, the stack top against the driving
    nut's face, P changes sign from step to step, and the lagged term then pushes the stack top like a
    spring of eps k_face in parallel with the face: the face is as stiff as (1 + eps) k_face. Bounded
    here with f = P (the stack top's inertia force is small beside both) and u = 1 over the fitted
    range 0..F_b (k_se is constant outside it); a softening k_se (eps < 0) only softens the mode, so
    the gain is at least 0."""
    loads = jnp.asarray(_LAG_LOADS) * m.blocked_force_N

    def kse(p):
        return stack.polynomial_stiffness(p, m.kse_coefficients, m.blocked_force_N)

    k = jax.vmap(kse)(loads)
    slope = jax.vmap(jax.grad(kse))(loads)
    gain = slope * (loads + m.springs_N_per_m * m.free_stroke_m) / (k * (1.0 + m.push * k / m.k_section))
    return jnp.maximum(jnp.max(gain), 0.0)


def stiffest_elements(m: Model, *, lag: bool = False) -> list[tuple]:
    """Every spring and damper of the model linearised at its stiffest branch: ``(k, c, g)`` with the
    stiffness (N/m or N m/rad), damping and the element's direction ``g`` over the 12 coordinates
    (:data:`POSITIONS`), so that it adds k g g^T to the stiffness matrix and c g g^T to the damping matrix.

    Contacts are closed and on their stiffest branch (the stack at the largest k_se(P) of its working
    range, the thread flanks at max(k1, k2)); the LuGre interfaces stick under the largest normal load
    the stack can put through them (its blocked force), where a bristle is a spring sigma0 N and a damper
    (sigma1 + sigma2) N along the slip (for a sticking bristle dz/dt = v); a motor's torque-speed curve is
    a damper of its steeper slope. With ``lag`` the stack face at (1 + eps) k_face
    (:func:`stiffness_matrices`). For :func:`stiffness_matrices` and
    :func:`jaxworm.engine.timestep.critical_time_step`.
    """
    w = m.push
    n = len(POSITIONS)
    idx = {name: i for i, name in enumerate(POSITIONS)}

    def g(**coef):
        out = [0.0] * n
        for name, v in coef.items():
            out[idx[name]] = v
        return jnp.stack([jnp.asarray(v, jnp.result_type(float)) for v in out])

    k_se = jnp.max(jnp.stack([stack.polynomial_stiffness(p, m.kse_coefficients, m.blocked_force_N)
                              for p in (0.0, 0.5 * m.blocked_force_N, m.blocked_force_N)]))
    k_stack = k_se / (1.0 + w * k_se / m.k_section)
    face = 1.0 + face_lag_gain(m) if lag else 1.0
    k_hold = 1.0 / (1.0 / m.k_hold + (1.0 - w) / m.k_section)
    k_thr = jnp.maximum(m.thread_k1, m.thread_k2)
    p = m.p_m_per_rad
    n_max = m.blocked_force_N
    normal_t = n_max / (m.cos_alpha * m.cos_beta)
    lt, lf = m.thread_lugre, m.face_lugre
    r, ca, sa, rf = m.pitch_radius_m, m.cos_alpha, m.sin_alpha, m.face_radius_m
    slope_stall = (m.stall_torque_Nm - m.rated_torque_Nm) / m.rated_speed_rad_per_s
    slope_free = m.rated_torque_Nm / (m.free_speed_rad_per_s - m.rated_speed_rad_per_s)
    c_motor = jnp.maximum(slope_stall, slope_free)
    c_spline = 0.5 * m.spline_friction_N / m.spline_speed_m_per_s
    # a coupler at its stiffer rate, in its stop
    k_cpl = jnp.maximum(m.k_coupler, m.k_coupler_opened) + m.k_coupler_stop
    c_cpl = m.c_coupler + m.c_coupler_stop
    return [
        (k_stack, m.c_stack, g(y_t=1.0, y_A=-w, y_B=-(1.0 - w))),
        (face * m.k_face, face * m.c_face, g(y_t=1.0, y_d=-1.0)),
        (k_hold, m.c_hold, g(y_A=w, y_B=1.0 - w, y_h=-1.0)),
        (k_thr, m.c_thread, g(y_d=1.0, y_s1=-1.0, th_d=p)),
        (k_thr, m.c_thread, g(y_h=1.0, y_s2=-1.0, th_h=p)),
        (lt.sigma0_per_m * normal_t, (lt.sigma1_s_per_m + lt.sigma2_s_per_m) * normal_t,
         g(th_d=r * ca, y_d=-sa, y_s1=sa)),
        (lt.sigma0_per_m * normal_t, (lt.sigma1_s_per_m + lt.sigma2_s_per_m) * normal_t,
         g(th_h=r * ca, y_h=-sa, y_s2=sa)),
        (lf.sigma0_per_m * n_max, (lf.sigma1_s_per_m + lf.sigma2_s_per_m) * n_max, g(th_d=rf)),
        (lf.sigma0_per_m * n_max, (lf.sigma1_s_per_m + lf.sigma2_s_per_m) * n_max, g(th_h=rf)),
        (k_cpl, c_cpl, g(ph_d=1.0, th_d=-1.0)),
        (k_cpl, c_cpl, g(ph_h=1.0, th_h=-1.0)),
        (0.0, c_motor, g(ph_d=1.0)),
        (0.0, c_motor, g(ph_h=1.0)),
        (m.k_screw, m.c_screw, g(y_s1=1.0, y_s2=-1.0)),
        (0.0, c_spline, g(y_s1=1.0)),
        (0.0, c_spline, g(y_s2=1.0)),
        (m.k_mount, m.c_mount, g(y_A=1.0)),
        (m.k_tube, m.c_tube, g(y_A=1.0, y_M=-1.0)),
        (m.k_tube, m.c_tube, g(y_M=1.0, y_B=-1.0)),
    ]


def stiffness_matrices(m: Model, *, lag: bool = False):
    """(K, C): the stiffness and damping matrices (12 x 12, over :data:`POSITIONS`) of the model at its
    stiffest (:func:`stiffest_elements`, each element adding k g g^T and c g g^T). Every element's
    stiffness and damping anywhere in a run is at most its value here, so the matrices of any state
    are below these in the order of positive semi-definite matrices. With ``lag`` the stack face is
    taken at (1 + eps) k_face (:func:`face_lag_gain`): not a stiffness of the actuator but what the
    one-step lag of k_se adds to the fastest mode of a run, for the critical step."""
    els = stiffest_elements(m, lag=lag)
    k = sum(ki * jnp.outer(g, g) for ki, _, g in els)
    c = sum(ci * jnp.outer(g, g) for _, ci, g in els)
    return k, c


def inertias(m: Model):
    """Mass or inertia of every degree of freedom, ordered like :class:`Forces`; a hung load's mass
    (:func:`hang_load`) rides on the load-side screw mass (driving side pushing, holding side pulling)."""
    return (m.m_A, m.m_M, m.m_B, m.m_s1 + m.push * m.hung_mass_kg, m.m_s2 + (1.0 - m.push) * m.hung_mass_kg,
            m.m_nut, m.m_nut, m.m_top, m.J_nut, m.J_nut, m.J_rotor, m.J_rotor)


def potential_energy(m: Model, s: State, *, drive=0.0, stroke_m=0.0):
    """Elastic energy (J) of every conservative spring and contact, with the stack at constant k_se(0)
    (the load's potential F y at the output, a hung mass's M g y, is the caller's).

    Used to check the force assembly: with damping, friction and load dependence switched off, the
    forces are minus the gradient of this energy.
    """
    w = m.push
    y_sup = w * s.y_A + (1.0 - w) * s.y_B
    k_se = stack.polynomial_stiffness(0.0, m.kse_coefficients, m.blocked_force_N)
    k_st = k_se / (1.0 + w * k_se * (1.0 / m.k_section))
    x0 = (k_se - m.springs_N_per_m) * stroke_m * drive / k_se
    pen_face = jnp.maximum(s.y_t - s.y_d, 0.0)
    k_hold = 1.0 / (1.0 / m.k_hold + (1.0 - w) / m.k_section)
    pen_hold = jnp.maximum(y_sup - s.y_h, 0.0)
    flank_d = clamp.flank_interference(s.y_d, s.y_s1, s.th_d, m.p_m_per_rad)
    flank_h = clamp.flank_interference(s.y_h, s.y_s2, s.th_h, m.p_m_per_rad)
    return (
        0.5 * k_st * (s.y_t - y_sup - x0) ** 2
        + 0.5 * m.k_face * pen_face**2
        + 0.5 * k_hold * pen_hold**2
        + contact.bilinear_energy(flank_d, m.thread_k1, m.thread_delta1, m.thread_k2)
        + contact.bilinear_energy(flank_h, m.thread_k1, m.thread_delta1, m.thread_k2)
        + sum(motor.coupler_energy(tw, **law) for tw, law in zip((s.ph_d - s.th_d, s.ph_h - s.th_h), coupler_laws(m)))
        + 0.5 * m.k_screw * (s.y_s1 - s.y_s2) ** 2
        + 0.5 * m.k_mount * s.y_A**2
        + 0.5 * m.k_tube * ((s.y_A - s.y_M) ** 2 + (s.y_M - s.y_B) ** 2)
    )


def kinetic_energy(m: Model, s: State):
    """Kinetic energy (J) of every mass and inertia."""
    vel = [getattr(s, name) for name in VELOCITIES]
    return sum(0.5 * mi * vi**2 for mi, vi in zip(inertias(m), vel))
