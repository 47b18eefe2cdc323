"""What makes a design buildable: every limit with its value, its allowed value and its margin.

One table (:data:`LIMITS`) and one evaluation (:func:`evaluate`) that :func:`jaxworm.physics.factors.feasible`,
``jaxworm check``, the sweeps' ``buildable``/``binding_limit``/``min_margin`` columns, the optimiser's
constraints and the API all use. Every limit compares a *value* with an *allowed* value (both in the
limit's unit): an upper limit holds while value <= allowed and its margin is (allowed - value) /
allowed; a lower limit holds while value >= allowed and its margin is (value - allowed) / allowed.
A design is buildable when every margin is > 0; its ``min_margin`` is the smallest and its binding
limit the one that has it. Each limit is a small pure-jnp function of a :class:`Design` (traceable,
vmappable, differentiable where the optimiser needs it), its formula and source in its docstring.

Three kinds:

* ``model``: where the model itself holds (a coil the torsion-spring law describes, a stator inside
  the range of the HUSM laws, a motor curve whose torque falls with speed, a self-locking thread, a
  thread with a core, nuts and casing ends that are rings). Outside them a design is ``infeasible``
  everywhere and never run.
* ``fit``: the parts go together -- the screw through the stack's bore and the coupler's coil, the
  nuts, the stack with its preload springs and the support plates in the tube, the stators in the
  casings, the nuts and supports in the tube's length. The growing envelope
  (:func:`jaxworm.physics.geometry.grow_envelope`) keeps the housing's fits by construction; the
  paper's fixed 49 mm envelope does not.
* ``strength``: no part yields, buckles, strips or is overloaded, each allowed value a material
  strength (:mod:`jaxworm.physics.materials`, with sources) divided by the one :data:`SAFETY_FACTOR`.

Which load each strength limit sees (written down once, here). The structure between the stack and
the load -- housing tube and casings, support plates, the screw-nut threads, the feed screw -- carries
at most the larger of the operating load and the largest force the stack can push,
F = max(F_load, F_eff), with F_eff = F_b k_e / (k_s + k_e) the stack's blocked force seen through its
bond layers and base contact, k_e in series (:func:`stack_push_force_N`: the stack pushes a clamped nut
with no more; it is the top of the contact law's range in :func:`jaxworm.physics.model.derive`, 1008 N
for the prototype). The
ceramic's own blocked force F_b (3300 N) is not transmitted: the bond layers in series lower it (see
:mod:`jaxworm.physics.stack`). The piezo stack carries its preload on top: P0 + F, against its
datasheet's compressive capacity (which counts preload and external load). The coupler is wound to
the motor's stall torque T_b while its nut is held (the largest torque the motor gives it). A motor
must turn a nut that carries the screw's ball-spline drag. ``load_N`` (None: 0 N, the design alone)
is the operating load; a batched sweep evaluates every design at its own load case (``load_N`` 0:
F = F_eff, the largest load it can push), ``jaxworm check --load N`` and the one-design commands at
their largest load.
"""

from __future__ import annotations

import dataclasses
import math

import jax
import jax.numpy as jnp
import numpy as np

from . import clamp, geometry, housing, motor
from .design import Design
from .materials import MUSIC_WIRE_A_MPA_MM, MUSIC_WIRE_EXPONENT, TORSION_SPRING_YIELD_FRACTION

#: The one safety factor on every strength: allowed stress = strength / SAFETY_FACTOR. 1.5 is the
#: factor for well-known materials whose loads and stresses are determined with certainty (Juvinall
#: and Marshek, Fundamentals of Machine Component Design, Sec. 6.12: 1.25..1.5 for reliable materials
#: under controlled conditions, 1.5..2 for well-known materials under reasonably constant conditions):
#: the loads here are bounded by the stack's own force, the strengths are the grades' minimum values.
SAFETY_FACTOR = 1.5
#: Smallest coil-to-wire diameter ratio of a torsion spring that can be wound (Shigley: C >= 4 is
#: usual, 3 is hard to coil).
MIN_SPRING_INDEX = 3.0
#: Pitch (m) of the fine thread that joins the housing tube to its casings [est.]: ISO 261's fine
#: pitch for tubes of ~50 mm (M48 x 1.5 .. M50 x 1); the paper says only that casings and tubes "are
#: screwed together" (section 3.4). The tube's wall carries the load under this thread's root.
HOUSING_JOINT_PITCH_M = 1.0e-3
#: ISO 724 depth factors of a metric thread of pitch P: external minor diameter d3 (geometry's factor),
#: internal minor D1 = d - 1.0825 P, pitch diameter d2 = d - 0.6495 P; basic overlap H1 = 0.5413 P.
_D3, _D1, _D2, _H1 = geometry.THREAD_MINOR_DIAMETER_FACTOR, 1.0825, 0.6495, 0.5413


@dataclasses.dataclass(frozen=True)
class Limit:
    """One limit: its name, kind, what it checks, the unit of its value and whether it is a lower bound."""

    name: str
    kind: str  # "model", "fit" or "strength"
    what: str
    unit: str
    lower: bool = False  # value must be >= allowed (else <=)
    scale: float = 1.0  # the unit's size in SI (for printing: mm = 1e-3)


LIMITS: tuple[Limit, ...] = (
    Limit("spring_index", "model", "coupler spring index D/d (the torsion-spring law's coil)", "-", lower=True),
    Limit("stator_range_low", "model", "stator diameter, at least the HUSM laws' 30 mm", "mm", lower=True),
    Limit("stator_range_high", "model", "stator diameter, at most the HUSM laws' 70 mm", "mm"),
    Limit("motor_speed_curve", "model", "HUSM rated speed, below its free speed (a torque falling with speed)",
          "r/min"),
    Limit("motor_torque_curve", "model", "HUSM rated torque, below its stall torque (a torque falling with speed)",
          "N m"),
    Limit("self_locking", "model", "thread pitch-angle tangent, below the flank friction's (self-locking)", "-"),
    Limit("thread_core", "model", "thread depth 2 x 0.613 P, less than the screw diameter", "mm", scale=1e-3),
    Limit("nut_ring", "model", "nut outer diameter, larger than the screw's bore", "mm", lower=True, scale=1e-3),
    Limit("casing_end_bore", "model", "casing bore, larger than the screw's bore", "mm", lower=True, scale=1e-3),
    Limit("screw_in_stack_bore", "fit", "screw with its bore clearance, inside the stack's bore", "mm", scale=1e-3),
    Limit("coupler_clears_screw", "fit", "screw with its bore clearance, inside the coupler coil's bore", "mm",
          scale=1e-3),
    Limit("nuts_in_tube", "fit", "nut outer diameter, inside the tube's bore", "mm", scale=1e-3),
    Limit("stack_in_tube", "fit", "stack with its preload springs, inside the tube's bore", "mm", scale=1e-3),
    Limit("supports_in_tube", "fit", "support plate outer diameter, inside the tube's bore", "mm", scale=1e-3),
    Limit("stator_in_casing", "fit", "HUSM stator diameter, inside the casing's bore", "mm", scale=1e-3),
    Limit("parts_in_tube_length", "fit", "nuts, supports and gaps beside the stack, inside the tube's length",
          "mm", scale=1e-3),
    Limit("tube_stress", "strength", "housing tube axial stress at its joint thread's root", "MPa", scale=1e6),
    Limit("tube_buckling", "strength", "housing tube axial stress, against thin-tube buckling", "MPa", scale=1e6),
    Limit("casing_stress", "strength", "casing axial stress", "MPa", scale=1e6),
    Limit("casing_buckling", "strength", "casing axial stress, against thin-tube buckling", "MPa", scale=1e6),
    Limit("support_plate_bending", "strength", "nut support plate bending stress", "MPa", scale=1e6),
    Limit("thread_shear", "strength", "screw-nut thread shear (stripping) stress", "MPa", scale=1e6),
    Limit("thread_bearing", "strength", "screw-nut thread flank pressure", "MPa", scale=1e6),
    Limit("screw_stress", "strength", "feed screw axial stress", "MPa", scale=1e6),
    Limit("screw_buckling", "strength", "feed screw axial load, against column buckling", "N"),
    Limit("stack_compression", "strength", "piezo stack compressive stress, preload and load", "MPa", scale=1e6),
    Limit("coupler_wire_stress", "strength", "coupler wire bending stress at the stall-torque wind-up", "MPa",
          scale=1e6),
    Limit("motor_torque", "strength", "torque to turn a nut carrying the ball-spline drag, against the stall "
          "torque", "N m"),
)
NAMES = tuple(lim.name for lim in LIMITS)
BY_NAME = {lim.name: lim for lim in LIMITS}
MODEL_LIMITS = tuple(lim.name for lim in LIMITS if lim.kind == "model")


# --- the load case ----------------------------------------------------------------------------------

def stack_push_force_N(d: Design):
    """F_eff (N): the largest force the stack pushes a clamped nut with, F_b k_e / (k_s + k_e).

    The ceramic (blocked force F_b = blocked stress x area, stiffness k_s = E A / L) in series with what
    the stack's own law puts in series with it (:func:`jaxworm.physics.stack.equivalent_stiffness`): the
    bond layers (k_i at the preload) and the base contact (compliance c_b), k_e = k_i / (1 + k_i c_b).
    The stack's blocked force seen through them is (k_se(0) - k_t) d0 of
    :func:`jaxworm.physics.stack.effective_blocked_force`, the model's top of the contact law. Where
    the fitted loop compliance sits between the bond layers and the base (the uncertainty study's
    placements) does not change it; k_e is k_i bit for bit where c_b is 0 (the prototype).
    """
    area = geometry.stack_area_m2(d)
    f_b = d.stack_blocked_stress_Pa * area
    k_s = housing.bar_stiffness(d.pzt_youngs_modulus_Pa, area, d.stack_length_m)
    k_i = d.bond_layer_stiffness_N_per_m + d.bond_layer_stiffening_per_m * d.stack_preload_N
    k_e = k_i / (1.0 + k_i * d.stack_base_compliance_m_per_N)
    return f_b * k_e / (k_s + k_e)


def structural_load_N(d: Design, load_N=0.0):
    """F (N) the structure between stack and load carries: max(operating load, :func:`stack_push_force_N`)."""
    return jnp.maximum(jnp.asarray(load_N, float), stack_push_force_N(d))


# --- strength formulas ----------------------------------------------------------------------------

def thin_tube_buckling_stress_Pa(youngs_modulus_Pa, poisson_ratio, mean_radius_m, wall_m):
    """Axial buckling stress (Pa) of a thin-walled tube: gamma E t / (R sqrt(3 (1 - nu^2))).

    The classical value of a cylinder under axial compression (Roark's Formulas for Stress and Strain,
    7th ed., Table 15.2 case 15) with the empirical knock-down of NASA SP-8007 (1968) for real
    imperfections, gamma = 1 - 0.901 (1 - exp(-sqrt(R / t) / 16)).
    """
    phi = jnp.sqrt(mean_radius_m / wall_m) / 16.0
    gamma = 1.0 - 0.901 * (1.0 - jnp.exp(-phi))
    return gamma * youngs_modulus_Pa * wall_m / (mean_radius_m * jnp.sqrt(3.0 * (1.0 - poisson_ratio**2)))


def annular_plate_stress_Pa(load_N, outer_radius_m, inner_radius_m, thickness_m, poisson_ratio):
    """Largest bending stress (Pa) of an annular plate, outer edge fixed, inner edge free, loaded by a
    total force W spread along the inner edge (Roark's Formulas for Stress and Strain, 7th ed., Table
    11.2 case 1b with r_o = b; the support plate a holding nut bears on, as in
    :func:`jaxworm.physics.housing.plate_stiffness`).

    Thin-plate theory: the slope theta = A r + B / r + c r (2 ln(r/a) - 1), c = W / (8 pi D), with
    theta(a) = 0 and M_r(b) = 0 gives, with rho = b / a,

        A = c [(1 - nu) / rho^2 - 2 (1 + nu) ln(rho) - (1 - nu)] / [(1 + nu) + (1 - nu) / rho^2],

    the radial moment at the fixed edge M_r(a) = -2 D A and the tangential moment at the free edge
    M_t(b) = -D (1 - nu^2) [A + (c - A) / rho^2 + c (2 ln(rho) - 1)]; the stress is 6 max|M| / t^2
    (D cancels: D c = W / (8 pi)).
    """
    rho = inner_radius_m / outer_radius_m
    nu = poisson_ratio
    dc = load_N / (8.0 * math.pi)  # D c
    a_over_c = ((1.0 - nu) / rho**2 - 2.0 * (1.0 + nu) * jnp.log(rho) - (1.0 - nu)) / ((1.0 + nu) + (1.0 - nu) / rho**2)
    m_outer = 2.0 * dc * a_over_c
    m_inner = dc * (1.0 - nu**2) * (a_over_c + (1.0 - a_over_c) / rho**2 + 2.0 * jnp.log(rho) - 1.0)
    return 6.0 * jnp.maximum(jnp.abs(m_outer), jnp.abs(m_inner)) / thickness_m**2


def thread_shear_area_m2(diameter_m, pitch_m, engaged_length_m):
    """Stripping shear area (m^2) of an ISO metric thread engaged over L: the smaller of the screw's and
    the nut's (FED-STD-H28/2B; Machinery's Handbook, "Length of engagement"):

    screw (external thread, sheared at the nut's minor diameter D1):
        A_s = pi L D1 [1/2 + tan(30 deg) (d2 - D1) / P] = 0.75 pi L D1;
    nut (internal thread, sheared at the screw's major diameter d):
        A_n = pi L d [1/2 + tan(30 deg) (d - d2) / P] = 0.875 pi L d;
    with ISO 724 D1 = d - 1.0825 P and d2 = d - 0.6495 P. Screw and nut are one steel here, so the
    screw's threads, on the smaller area, strip first.
    """
    d1 = diameter_m - _D1 * pitch_m
    d2 = diameter_m - _D2 * pitch_m
    t30 = math.tan(math.pi / 6.0)
    a_screw = math.pi * engaged_length_m * d1 * (0.5 + t30 * (d2 - d1) / pitch_m)
    a_nut = math.pi * engaged_length_m * diameter_m * (0.5 + t30 * (diameter_m - d2) / pitch_m)
    return jnp.minimum(a_screw, a_nut)


def thread_bearing_pressure_Pa(load_N, diameter_m, pitch_m, engaged_length_m):
    """Mean flank pressure (Pa) of a thread carrying W over L: W / (pi d2 H1 L / P) (the flank area
    projected on the axis, the engaged turns L / P times pi d2 H1; Shigley's Mechanical Engineering
    Design, 9th ed., Eq. 8-10 for power screws; VDI 2230 compares it with the limiting pressure p_G)."""
    d2 = diameter_m - _D2 * pitch_m
    return load_N / (math.pi * d2 * _H1 * engaged_length_m)


def column_buckling_load_N(youngs_modulus_Pa, yield_strength_Pa, area_m2, radius_of_gyration_m, length_m):
    """Critical axial load (N) of a pin-ended column: Euler pi^2 E A / (L/k)^2 above the slenderness
    (2 pi^2 E / S_y)^0.5, Johnson's parabola A [S_y - (S_y L / (2 pi k))^2 / E] below it (Shigley's
    Mechanical Engineering Design, 9th ed., Eqs. 4-43 and 4-48)."""
    slender = length_m / radius_of_gyration_m
    euler = math.pi**2 * youngs_modulus_Pa * area_m2 / slender**2
    johnson = area_m2 * (yield_strength_Pa - (yield_strength_Pa * slender / (2.0 * math.pi)) ** 2 / youngs_modulus_Pa)
    transition = jnp.sqrt(2.0 * math.pi**2 * youngs_modulus_Pa / yield_strength_Pa)
    return jnp.where(slender > transition, euler, johnson)


def torsion_spring_stress_Pa(torque_Nm, wire_diameter_m, coil_diameter_m):
    """Bending stress (Pa) in the wire of a helical torsion spring under a torque M: a torsion spring's
    wire bends, sigma = K_i 32 M / (pi d^3), with the inner-fibre factor K_i = (4C^2 - C - 1) /
    (4C (C - 1)), C = D / d (Shigley's Mechanical Engineering Design, 9th ed., Eqs. 10-43 and 10-44)."""
    c = coil_diameter_m / wire_diameter_m
    k_i = (4.0 * c**2 - c - 1.0) / (4.0 * c * (c - 1.0))
    return k_i * 32.0 * torque_Nm / (math.pi * wire_diameter_m**3)


def music_wire_bending_yield_Pa(wire_diameter_m):
    """Bending yield (Pa) of a music-wire torsion spring: 0.78 S_ut with S_ut = 2211 MPa / (d/mm)^0.145
    (Shigley's Mechanical Engineering Design, 9th ed., Table 10-4 and Eq. 10-57; :mod:`jaxworm.physics.materials`)."""
    s_ut = 1e6 * MUSIC_WIRE_A_MPA_MM / (1e3 * wire_diameter_m) ** MUSIC_WIRE_EXPONENT
    return TORSION_SPRING_YIELD_FRACTION * s_ut


def stall_torque_Nm(d: Design):
    """T_b (N m) of the design's motors: the prototype's curve carried to its stator
    (:func:`jaxworm.physics.motor.scaled_curve`)."""
    return motor.scaled_curve(d.husm_stall_torque_Nm, d.husm_rated_torque_Nm, d.husm_rated_speed_rpm,
                              d.husm_free_speed_rpm, d.stator_diameter_mm, d.husm_reference_stator_diameter_mm)[0]


def nut_turning_torque_Nm(d: Design, axial_load_N):
    """Torque (N m) that turns a clamping nut carrying an axial load W: W [r tan(alpha + rho') + mu_f r_f]
    with the static coefficients, the raising branch of :func:`jaxworm.physics.clamp.release_load`."""
    r_m = 0.5 * geometry.pitch_diameter_m(d)
    face_r = clamp.annulus_friction_radius(0.5 * d.nut_outer_diameter_m, 0.5 * d.screw_diameter_m)
    mu_s = d.static_to_coulomb_ratio
    alpha = clamp.pitch_angle(d.thread_lead_m, r_m)
    rho = clamp.flank_friction_angle(mu_s * d.thread_friction, d.thread_half_angle_rad)
    return axial_load_N * (r_m * jnp.tan(rho + alpha) + mu_s * d.face_friction * face_r)


# --- every limit -------------------------------------------------------------------------------------

def evaluate(d: Design, load_N=0.0) -> dict:
    """``{name: (value, allowed)}`` of every limit of :data:`LIMITS` (SI units; jnp, batch-shaped)."""
    sf = SAFETY_FACTOR
    f = structural_load_N(d, load_N)
    bore = geometry.screw_bore_m(d)
    r_m = 0.5 * geometry.pitch_diameter_m(d)
    tube_bore = geometry.tube_bore_m(d)
    casing_bore = geometry.casing_bore_m(d)
    od = d.housing_outer_diameter_m
    tiny = 1e-12  # m^2: an area that vanished reads as a huge stress, not a division by zero

    # housing tube: plain section and the section under its joint thread's root
    root = od - _D3 * HOUSING_JOINT_PITCH_M
    tube_root_area = jnp.maximum(0.25 * math.pi * (root**2 - tube_bore**2), tiny)
    tube_area = jnp.maximum(housing.tube_area_m2(od, d.tube_wall_m), tiny)
    casing_area = jnp.maximum(housing.tube_area_m2(od, d.casing_wall_m), tiny)
    tube_cr = thin_tube_buckling_stress_Pa(d.tube_youngs_modulus_Pa, d.tube_poisson_ratio,
                                           0.5 * (od - d.tube_wall_m), d.tube_wall_m)
    casing_cr = thin_tube_buckling_stress_Pa(d.casing_youngs_modulus_Pa, d.casing_poisson_ratio,
                                             0.5 * (od - d.casing_wall_m), d.casing_wall_m)
    # feed screw: stress area (ISO 898-1) in tension or compression, its core as a pin-ended column
    d3 = geometry.minor_diameter_m(d)
    core_area = 0.25 * math.pi * jnp.maximum(d3, 1e-6) ** 2
    buckling = column_buckling_load_N(d.screw_youngs_modulus_Pa, d.screw_yield_strength_Pa, core_area,
                                      0.25 * jnp.maximum(d3, 1e-6), geometry.screw_length_m(d))
    shear_area = jnp.maximum(thread_shear_area_m2(d.screw_diameter_m, d.thread_lead_m, d.nut_length_m), tiny)
    t_b = stall_torque_Nm(d)
    return {
        "spring_index": (d.coupler_coil_diameter_m / d.coupler_wire_diameter_m, MIN_SPRING_INDEX),
        "stator_range_low": (d.stator_diameter_mm, motor.STATOR_DIAMETER_RANGE_MM[0]),
        "stator_range_high": (d.stator_diameter_mm, motor.STATOR_DIAMETER_RANGE_MM[1]),
        # the bilinear curve of motor.torque_at_speed falls on both branches only where n_r < n_f and T_r < T_b
        # (the stator's scaling keeps both ratios)
        "motor_speed_curve": (d.husm_rated_speed_rpm, d.husm_free_speed_rpm),
        "motor_torque_curve": (d.husm_rated_torque_Nm, d.husm_stall_torque_Nm),
        "self_locking": (jnp.tan(clamp.pitch_angle(d.thread_lead_m, r_m)),
                         jnp.tan(clamp.flank_friction_angle(d.thread_friction, d.thread_half_angle_rad))),
        "thread_core": (_D3 * d.thread_lead_m, d.screw_diameter_m),
        "nut_ring": (d.nut_outer_diameter_m, bore),
        "casing_end_bore": (casing_bore, bore),
        "screw_in_stack_bore": (bore, geometry.stack_inner_diameter_m(d)),
        "coupler_clears_screw": (bore, d.coupler_coil_diameter_m - d.coupler_wire_diameter_m),
        "nuts_in_tube": (d.nut_outer_diameter_m, tube_bore),
        "stack_in_tube": (geometry.stack_envelope_diameter_m(d), tube_bore),
        "supports_in_tube": (2.0 * d.nut_support_outer_radius_m, tube_bore),
        "stator_in_casing": (1e-3 * d.stator_diameter_mm, casing_bore),
        "parts_in_tube_length": (geometry.tube_parts_length_m(d), d.tube_length_beyond_stack_m),
        "tube_stress": (f / tube_root_area, d.tube_yield_strength_Pa / sf),
        "tube_buckling": (f / tube_area, tube_cr / sf),
        "casing_stress": (f / casing_area, d.casing_yield_strength_Pa / sf),
        "casing_buckling": (f / casing_area, casing_cr / sf),
        "support_plate_bending": (annular_plate_stress_Pa(f, d.nut_support_outer_radius_m, 0.5 * bore,
                                                          d.nut_support_thickness_m, d.nut_support_poisson_ratio),
                                  d.nut_support_yield_strength_Pa / sf),
        "thread_shear": (f / shear_area, d.screw_yield_strength_Pa / (math.sqrt(3.0) * sf)),
        "thread_bearing": (thread_bearing_pressure_Pa(f, d.screw_diameter_m, d.thread_lead_m, d.nut_length_m),
                           d.thread_surface_pressure_limit_Pa / sf),
        "screw_stress": (f / jnp.maximum(geometry.screw_stress_area_m2(d), tiny), d.screw_yield_strength_Pa / sf),
        "screw_buckling": (f, buckling / sf),
        "stack_compression": ((d.stack_preload_N + f) / geometry.stack_area_m2(d), d.stack_compressive_limit_Pa / sf),
        "coupler_wire_stress": (torsion_spring_stress_Pa(t_b, d.coupler_wire_diameter_m, d.coupler_coil_diameter_m),
                                music_wire_bending_yield_Pa(d.coupler_wire_diameter_m) / sf),
        "motor_torque": (nut_turning_torque_Nm(d, d.spline_friction_N), t_b / sf),
    }


def margin(value, allowed, lower: bool):
    """(allowed - value) / allowed for an upper limit, (value - allowed) / allowed for a lower one."""
    return (value - allowed) / allowed if lower else (allowed - value) / allowed


def margins(d: Design, load_N=0.0, kinds=None) -> dict:
    """``{name: margin}`` of every limit (of ``kinds`` only, when given); jnp, batch-shaped."""
    out = {}
    for name, (value, allowed) in evaluate(d, load_N).items():
        lim = BY_NAME[name]
        if kinds is None or lim.kind in kinds:
            out[name] = margin(value, allowed, lim.lower)
    return out


def margin_array(d: Design, load_N=0.0, kinds=None):
    """The margins of :func:`margins` stacked along a last axis, in :data:`LIMITS` order (NaN -> -inf)."""
    m = margins(d, load_N, kinds)
    arr = jnp.stack(jnp.broadcast_arrays(*[jnp.asarray(v, float) for v in m.values()]), axis=-1)
    return jnp.where(jnp.isnan(arr), -jnp.inf, arr)


def positive_dimensions(d: Design) -> dict:
    """The dimensions (and motor-curve values) that must be > 0 for the model to describe anything
    (``{message: value}``)."""
    return {
        "coupler wire diameter must be > 0": d.coupler_wire_diameter_m,
        "housing tube wall must be > 0": d.tube_wall_m,
        "casing wall must be > 0": d.casing_wall_m,
        "nut support thickness must be > 0": d.nut_support_thickness_m,
        "screw diameter must be > 0": d.screw_diameter_m,
        "thread lead must be > 0": d.thread_lead_m,
        "stack diameter must be > 0": d.stack_outer_diameter_m,
        "stack length must be > 0": d.stack_length_m,
        "HUSM rated speed must be > 0": d.husm_rated_speed_rpm,
        "HUSM rated torque must be > 0": d.husm_rated_torque_Nm,
    }


def valid(d: Design):
    """True where the model holds for a design: every dimension > 0 and every ``model`` limit kept (jnp bool)."""
    ok = jnp.asarray(True)
    for v in positive_dimensions(d).values():
        ok = ok & (jnp.asarray(v) > 0.0)
    for m in margins(d, 0.0, kinds=("model",)).values():
        ok = ok & (m > 0.0)
    return ok


@jax.jit
def summary(d: Design, load_N=0.0) -> dict:
    """Per design: ``valid`` (the model holds), ``buildable`` (and every limit holds), ``min_margin`` and
    ``binding`` (the index into :data:`LIMITS` of the smallest margin). Compiled; batch-shaped."""
    arr = margin_array(d, load_N)
    ok = valid(d)
    low = jnp.min(arr, axis=-1)
    return {"valid": ok, "buildable": ok & (low > 0.0), "min_margin": low, "binding": jnp.argmin(arr, axis=-1)}


def table(d: Design, load_N=0.0) -> list[dict]:
    """Every limit of one design as plain rows (host side, for ``jaxworm check`` and reports): name,
    kind, what, unit, value and allowed in the unit, margin, holds; the binding one is the first of
    the smallest margin."""
    rows = []
    for name, (value, allowed) in evaluate(d, load_N).items():
        lim = BY_NAME[name]
        v, a = float(value), float(allowed)
        m = float(margin(v, a, lim.lower))
        rows.append({"name": name, "kind": lim.kind, "what": lim.what, "unit": lim.unit,
                     "value": v / lim.scale, "allowed": a / lim.scale, "bound": ">=" if lim.lower else "<=",
                     "margin": m, "holds": bool(m > 0.0)})
    return rows


_margin_array = jax.jit(margin_array)
_valid = jax.jit(valid)


def describe(d: Design, extra_margins=None, *, load_N=0.0) -> dict:
    """Per design, as numpy arrays (host side, for tables): ``valid`` (the model holds), ``buildable``,
    ``binding_limit`` (the name of the smallest margin, "" when buildable), ``min_margin``,
    ``violated_limits`` (every limit that fails, ";"-joined) and ``nearest_limit`` (the name of the
    smallest margin, buildable or not: the limit a buildable design is closest to). ``extra_margins``,
    one ``{name: margin}`` per design (a factor's model range, which includes its ends), count as limits where the model
    holds; they appear in the margins only where they fail."""
    arr = np.asarray(_margin_array(d, load_N), float)
    ok = np.asarray(_valid(d), bool)
    if arr.ndim == 1:
        arr, ok = arr[None, :], ok.reshape(1)
    else:
        ok = np.broadcast_to(ok, arr.shape[:1]).copy()
    names = list(NAMES)
    if extra_margins is not None:
        extra = sorted({k for m in extra_margins for k in m})
        if extra:
            ext = np.array([[float(m.get(k, np.inf)) for k in extra] for m in extra_margins], float)
            ext = ext.reshape(-1, len(extra))
            ok = ok & np.all(ext >= 0.0, axis=1)
            ext = np.where(ext >= 0.0, np.inf, ext)  # a range includes its ends: it binds only when left
            arr = np.concatenate([arr, ext], axis=1)
            names += extra
    low = arr.min(axis=1)
    buildable = ok & (low > 0.0)
    pick = np.asarray(names, dtype=object)[arr.argmin(axis=1)]
    binding = np.where(buildable, "", pick).astype(object)
    violated = np.array([";".join(n for n, m in zip(names, row) if not m > 0.0) for row in arr], dtype=object)
    return {"valid": ok, "buildable": buildable, "binding_limit": binding, "min_margin": low,
            "violated_limits": violated, "nearest_limit": pick.astype(object)}


def binding_names(index) -> np.ndarray:
    """The binding limits' names from :func:`summary`'s indices."""
    return np.asarray(NAMES, dtype=object)[np.asarray(index, int)]


__all__ = [
    "BY_NAME",
    "HOUSING_JOINT_PITCH_M",
    "LIMITS",
    "MIN_SPRING_INDEX",
    "MODEL_LIMITS",
    "NAMES",
    "SAFETY_FACTOR",
    "Limit",
    "annular_plate_stress_Pa",
    "binding_names",
    "column_buckling_load_N",
    "describe",
    "evaluate",
    "margin",
    "margin_array",
    "margins",
    "music_wire_bending_yield_Pa",
    "nut_turning_torque_Nm",
    "positive_dimensions",
    "stack_push_force_N",
    "structural_load_N",
    "summary",
    "table",
    "thin_tube_buckling_stress_Pa",
    "thread_bearing_pressure_Pa",
    "thread_shear_area_m2",
    "torsion_spring_stress_Pa",
    "valid",
]
